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
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from quadformation.layout import NX, PHI, POS, THETA


def finite_or_zero(obs: np.ndarray) -> np.ndarray:
    """obs with NaN entries (a diverged state) set to 0, in place."""
    nan = np.isnan(obs)
    if nan.any():
        obs[nan] = 0.0
    return obs


def obs_size(n_followers: int) -> int:
    """Entries of one follower's observation."""
    return NX * (n_followers + 1) + 5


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
        W, n = own.shape[0], self.n
        out = np.empty((W, n, self.size))
        out[:, :, :NX] = own
        lead = received[:, :, 0] - own
        out[:, :, NX:2 * NX] = lead
        idx = np.arange(n)
        others = received[:, idx[:, None], self.others] - own[:, :, None]  # (W, n, n-1, 12)
        out[:, :, 2 * NX:NX * (n + 1)] = others.reshape(W, n, -1)
        c = NX * (n + 1)
        out[:, :, c] = np.linalg.norm(lead[..., POS], axis=-1) - radius[:, None]
        if n > 1:
            out[:, :, c + 1] = (np.linalg.norm(others[..., POS], axis=-1).min(axis=-1)
                                - d[:, None])
        else:
            out[:, :, c + 1] = 0.0
        out[:, :, c + 2:] = ref[:, 1:][..., POS] - own[..., POS]
        return out.astype(np.float32)

    def terms(self, x: np.ndarray, radius: np.ndarray, d: np.ndarray) -> dict:
        """Per-follower error terms (W, n) of the true states x (W, N, 12): radius_error,
        neighbour_error (m, absolute) and tilt (rad)."""
        p = x[..., POS]
        rel = p[:, 1:] - p[:, :1]
        r_err = np.abs(np.linalg.norm(rel, axis=-1) - radius[:, None])
        if self.n > 1:
            diff = p[:, 1:, None] - p[:, None, 1:]
            dist = np.linalg.norm(diff, axis=-1)
            idx = np.arange(self.n)
            dist[:, idx, idx] = np.inf
            n_err = np.abs(dist.min(axis=-1) - d[:, None])
        else:
            n_err = np.zeros_like(r_err)
        c = np.clip(np.cos(x[:, 1:, PHI]) * np.cos(x[:, 1:, THETA]), -1.0, 1.0)
        return {"radius_error": r_err, "neighbour_error": n_err, "tilt": np.arccos(c)}

    def rewards(self, terms: dict, action: np.ndarray, terminated: np.ndarray,
                w: RewardWeights) -> np.ndarray:
        """(W, n) rewards from :meth:`terms`, the clipped actions (W, n, dim) and each
        world's termination (W,) bool."""
        r = -(w.radius * terms["radius_error"] + w.neighbour * terms["neighbour_error"]
              + w.tilt * terms["tilt"] + w.effort * np.mean(np.square(action), axis=-1))
        return r - w.crash * terminated[:, None]
