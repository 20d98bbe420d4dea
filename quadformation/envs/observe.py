"""Observations and rewards of the followers, batched over worlds (W, ...).

Observation of follower i (float32, ``obs_size(n) = 12 (n + 1) + 5`` entries, n followers):

============================ ====== ==========================================================
entries                      size   what
============================ ====== ==========================================================
0 - 11                       12     its own measured state (Eq. 5 order; ``[sensors]``)
12 - 23                      12     the leader's state as its links deliver it (``[links]``
                                    delay and loss), minus its own measured state
24 - 24 + 12 (n - 1)         12 each the other followers' delivered states minus its own, in
                                    the order i + 1, ..., n, 1, ..., i - 1
then                         1      radius error r_0i - R, m, from the delivered leader state
then                         1      nearest-neighbour distance - d, m (0 with one follower)
then                         3      its formation reference minus its own position, m: where
                                    the scenario's formation layer asks it to go (Eq. 27/32)
============================ ====== ==========================================================

Reward of follower i at each step, from the *true* states after the step::

    r_i = -(w_radius |r_0i - R| + w_neighbour |min_j r_ij - d| + w_tilt tilt_i
            + w_effort mean(a_i^2)) - w_crash [the episode terminated]

tilt_i = arccos(cos phi cos theta), rad; a_i the follower's clipped action. The single-agent
env's reward is the mean over followers.

The observations and the radius and neighbour errors are compiled per follower
(:func:`observation_of`, :func:`formation_errors_of`; the batched vector env calls them over
its worlds' logs); they compute what the NumPy expressions ``np.linalg.norm`` and ``min`` of
the same differences give, in the same order, so the numbers are those bits. The tilt's
``arccos`` stays NumPy's (its SIMD ``arccos`` and libm's differ in the last bit).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from quadformation.jit import kernel
from quadformation.layout import NX, PHI, THETA, X, Y, Z


def finite_or_zero(obs: np.ndarray) -> np.ndarray:
    """obs with NaN entries (a diverged state) set to 0, in place."""
    nan = np.isnan(obs)
    if nan.any():
        obs[nan] = 0.0
    return obs


def obs_size(n_followers: int) -> int:
    """Entries of one follower's observation."""
    return NX * (n_followers + 1) + 5


@kernel
def _distance(a, b):
    """|a - b| of the positions of two states (12,), as ``np.linalg.norm`` sums it."""
    dx, dy, dz = a[X] - b[X], a[Y] - b[Y], a[Z] - b[Z]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@kernel
def _nan_min(best, v):
    """``np.minimum``: NaN wins."""
    return v if (v < best or math.isnan(v)) and not math.isnan(best) else best


@kernel
def observation_of(own, rec, ref, radius, d, others, out):
    """One follower's observation (module docstring) into ``out`` (obs_size,) float32.

    own (12,) its own measured state; rec (N, 12) what it has of every drone (leader first);
    ref (12,) its formation reference; radius, d m; others (n - 1,) the other followers'
    drone indices in its cyclic order (:attr:`Observer.others`).
    """
    for j in range(NX):
        out[j] = own[j]
        out[NX + j] = rec[0, j] - own[j]
    for m in range(others.shape[0]):
        s = others[m]
        for j in range(NX):
            out[2 * NX + NX * m + j] = rec[s, j] - own[j]
    c = NX * (rec.shape[0])
    out[c] = _distance(rec[0], own) - radius
    if others.shape[0] > 0:
        best = _distance(rec[others[0]], own)
        for m in range(1, others.shape[0]):
            best = _nan_min(best, _distance(rec[others[m]], own))
        out[c + 1] = best - d
    else:
        out[c + 1] = 0.0
    out[c + 2] = ref[X] - own[X]
    out[c + 3] = ref[Y] - own[Y]
    out[c + 4] = ref[Z] - own[Z]


@kernel
def formation_errors_of(x, radius, d, r_err, n_err):
    """Each follower's radius error r_err (n,) and neighbour error n_err (n,) (m, absolute)
    from the true states x (N, 12) of one world; ``n_err`` is 0 with one follower."""
    n = x.shape[0] - 1
    for i in range(n):
        r_err[i] = abs(_distance(x[1 + i], x[0]) - radius)
        if n == 1:
            n_err[i] = 0.0
            continue
        best = math.inf
        for j in range(n):
            if j != i:
                best = _nan_min(best, _distance(x[1 + i], x[1 + j]))
        n_err[i] = abs(best - d)


@kernel
def _observe_worlds(own, received, ref, radius, d, others, out):
    for w in range(own.shape[0]):
        for i in range(own.shape[1]):
            observation_of(own[w, i], received[w, i], ref[w, 1 + i], radius[w], d[w],
                           others[i], out[w, i])


@kernel
def _errors_worlds(x, radius, d, r_err, n_err):
    for w in range(x.shape[0]):
        formation_errors_of(x[w], radius[w], d[w], r_err[w], n_err[w])


@kernel
def _rewards_worlds(r_err, n_err, tilt, action, terminated, w_radius, w_neighbour, w_tilt,
                    w_effort, w_crash, out):
    """out (W, n): the module docstring's reward, in NumPy's order of the same terms (the
    mean squared action summed entry by entry, then divided)."""
    dim = action.shape[2]
    for w in range(out.shape[0]):
        crash = w_crash * (1.0 if terminated[w] else 0.0)
        for i in range(out.shape[1]):
            sq = 0.0
            for m in range(dim):
                sq += action[w, i, m] * action[w, i, m]
            r = -(w_radius * r_err[w, i] + w_neighbour * n_err[w, i] + w_tilt * tilt[w, i]
                  + w_effort * (sq / dim))
            out[w, i] = r - crash


def tilt_of(x: np.ndarray) -> np.ndarray:
    """(W, n) the followers' tilt angles, rad, of the true states x (W, N, 12)."""
    c = np.clip(np.cos(x[:, 1:, PHI]) * np.cos(x[:, 1:, THETA]), -1.0, 1.0)
    return np.arccos(c)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (module docstring); each >= 0."""

    radius: float = 1.0  #: 1/m, on |r_0i - R|
    neighbour: float = 1.0  #: 1/m, on |nearest-neighbour distance - d|
    tilt: float = 0.1  #: 1/rad, on the tilt angle
    effort: float = 0.01  #: on the mean squared action entry
    crash: float = 10.0  #: once, when the episode terminates (a divergence check failed)

    @classmethod
    def of(cls, value) -> "RewardWeights":
        """From None, a RewardWeights or a mapping of some of its fields (others rejected)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            w = value
        else:
            names = [f.name for f in dataclasses.fields(cls)]
            unknown = sorted(set(value) - set(names))
            if unknown:
                raise ValueError(f"reward_weights: unknown term(s) {', '.join(unknown)}; "
                                 f"accepted: {', '.join(names)}")
            w = cls(**{k: float(v) for k, v in value.items()})
        for f in dataclasses.fields(cls):
            v = getattr(w, f.name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"reward_weights.{f.name} = {v!r}: expected a finite "
                                 "number >= 0")
        return w


class Observer:
    """Index tables of one formation of n followers (shared by every world)."""

    def __init__(self, n_followers: int):
        n = self.n = n_followers
        #: (n, n - 1) the other followers of follower i (row i - 1), in cyclic order
        self.others = np.array([[1 + (i - 1 + j) % n for j in range(1, n)]
                                for i in range(1, n + 1)], dtype=int).reshape(n, n - 1)
        self.size = obs_size(n)

    def received(self, measured: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """(W, n, N, 12) what each follower has of every drone: ``measured`` (W, T, N, 12)
        at the link table's ``rows`` (W, n, N) (None: links off, ``measured`` (W, N, 12)
        is the current row)."""
        if rows is None:
            return np.broadcast_to(measured[:, None], (measured.shape[0], self.n)
                                   + measured.shape[1:])
        W, N = rows.shape[0], rows.shape[2]
        return measured[np.arange(W)[:, None, None], rows, np.arange(N)[None, None, :]]

    def observe(self, own: np.ndarray, received: np.ndarray, ref: np.ndarray,
                radius: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(W, n, obs_size) observations from the followers' own measured states own
        (W, n, 12), their received states (W, n, N, 12), the loop's references (W, N, 12)
        and each world's R, d (W,) m."""
        out = np.empty((own.shape[0], self.n, self.size), dtype=np.float32)
        _observe_worlds(own, received, ref, radius, d, self.others, out)
        return out

    def terms(self, x: np.ndarray, radius: np.ndarray, d: np.ndarray) -> dict:
        """Per-follower error terms (W, n) of the true states x (W, N, 12): radius_error,
        neighbour_error (m, absolute) and tilt (rad)."""
        W = x.shape[0]
        r_err, n_err = np.empty((W, self.n)), np.empty((W, self.n))
        _errors_worlds(x, radius, d, r_err, n_err)
        return {"radius_error": r_err, "neighbour_error": n_err, "tilt": tilt_of(x)}

    def rewards(self, terms: dict, action: np.ndarray, terminated: np.ndarray,
                w: RewardWeights) -> np.ndarray:
        """(W, n) rewards from :meth:`terms`, the clipped actions (W, n, dim) and each
        world's termination (W,) bool."""
        out = np.empty(terms["radius_error"].shape)
        _rewards_worlds(terms["radius_error"], terms["neighbour_error"], terms["tilt"],
                        action, terminated, w.radius, w.neighbour, w.tilt, w.effort, w.crash,
                        out)
        return out
