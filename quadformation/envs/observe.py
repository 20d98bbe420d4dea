"""Observations and rewards of the followers, batched over worlds (W, ...).

Two observation layouts (``observation=``), float32, a row per follower i of n.

``relative`` (the default; ``relative_size(n, dim) = 14 + 3 (n - 1) + dim`` entries, dim the
action's), every entry over a fixed scale (this module's constants), from what follower i
has: its own measured state and the states its links deliver (``[links]`` delay and loss):

============================ ====== ==========================================================
entries                      size   what (scale)
============================ ====== ==========================================================
0 - 2                        3      its position minus its slot in the target shape
                                    (:func:`slots_of`; POSITION_SCALE 0.5 m)
3 - 5                        3      its velocity minus the leader's (VELOCITY_SCALE 1 m/s)
6 - 8                        3      its roll, pitch, yaw (ANGLE_SCALE 0.5 rad)
9 - 11                       3      the leader's velocity (1 m/s)
12 - 12 + 3 (n - 1)          3 each the other followers' positions minus its own, in the
                                    order i + 1, ..., n, 1, ..., i - 1 (NEIGHBOUR_SCALE 2 m)
then                         1      radius error r_0i - R (0.5 m)
then                         1      nearest-neighbour distance - d (0.5 m; 0 with one follower)
then                         dim    its last action (the one held over the step just flown;
                                    0 after a reset)
then, ``absolute=True`` only 6      its position (ABSOLUTE_SCALE 5 m) and velocity (1 m/s)
============================ ====== ==========================================================

The slots: vertex ``match[i]`` of the target shape (the regular polygon of radius R around
the leader, or the offsets in offsets mode, as the metrics' shape residual has it), turned
about the vertical through the leader to the yaw that fits the followers best; the matching
of followers to vertices is fixed per episode, the best at the scenario's start
(:class:`Task`). A follower below the leader's plane is off its slot, though its radius and
neighbour errors may be zero.

``full`` (``obs_size(n) = 12 (n + 1) + 5`` entries, unscaled; the layout of earlier releases):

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

Reward of follower i at each control update, from the *true* states after it, with
:class:`RewardWeights` w (each positive term at most its weight)::

    r_i = w.slot exp(-e_i / w.slot_scale) + w.radius exp(-|r_0i - R| / w.radius_scale)
          + w.neighbour exp(-|min_j r_ij - d| / w.neighbour_scale)
          - w.effort tilt_i - w.residual mean(a_i^2)

e_i the distance to its slot (m), tilt_i = arccos(cos phi cos theta) (rad: the thrust's
departure from hover), a_i its clipped action (in ``reference`` mode the residual on top of
the scenario's law). An env step's reward is the mean of r_i over the control updates it
flies (``policy_rate``), minus w.crash once if the episode terminated in it. The
single-agent env's reward is the mean over followers.

The observations and the errors are compiled per follower (:func:`observation_of`,
:func:`relative_observation_of`, :func:`task_terms_of`); the batched vector env calls them
over its worlds' logs, so its worlds' numbers are the single env's bits.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from quadformation.jit import kernel
from quadformation.layout import NX, PHI, PSI, THETA, X, Y, Z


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


# --- the learnable task: slots in the target shape, relative observations, bounded reward

#: m, the scale of a follower's error to its slot, of the radius and neighbour errors in the
#: relative observation (assumed: a third of the paper's R = 1.5 m, the reference mode's
#: largest correction).
POSITION_SCALE = 0.5
#: m, the scale of the neighbours' relative positions (assumed: about the paper's side
#: d = R sqrt(3) = 2.6 m of the three-follower triangle).
NEIGHBOUR_SCALE = 2.0
#: m/s, the scale of velocities (the slot velocity error, the leader's velocity; assumed:
#: the leader's steps of 1 m in 2.5 s peak near 0.6 m/s).
VELOCITY_SCALE = 1.0
#: rad, the scale of the attitude angles (assumed: about 30 deg, beyond any flight here).
ANGLE_SCALE = 0.5
#: m, the scale of the absolute positions (``absolute=True`` only; assumed: the bundled
#: paths span 0 - 7 m).
ABSOLUTE_SCALE = 5.0
#: Observation layouts (``observation=``): ``relative`` (the default, module docstring
#: of :mod:`quadformation.envs.observe`, the second table) and ``full`` (the first table:
#: states, absolute and relative, unscaled).
OBSERVATIONS = ("relative", "full")


def relative_size(n_followers: int, action_dim: int, absolute: bool = False) -> int:
    """Entries of one follower's relative observation."""
    return 14 + 3 * (n_followers - 1) + action_dim + (6 if absolute else 0)


@kernel
def slots_of(lead, pos, shape, match, out):
    """The followers' slots out (n, 3) m in the target shape: vertex match[i] of ``shape``
    (n, 3, offsets from the leader) for follower i, the shape turned about the vertical
    through the leader ``lead`` (3,) to the yaw that fits the followers' positions ``pos``
    (n, 3) best in the least-squares sense (the closed form of the 2-D Procrustes
    problem: atan2 of the summed cross and dot products)."""
    cross, dot = 0.0, 0.0
    for i in range(pos.shape[0]):
        s = shape[match[i]]
        hx, hy = pos[i, 0] - lead[0], pos[i, 1] - lead[1]
        cross += s[0] * hy - s[1] * hx
        dot += s[0] * hx + s[1] * hy
    yaw = math.atan2(cross, dot) if (cross == cross and dot == dot) else 0.0
    c, sn = math.cos(yaw), math.sin(yaw)
    for i in range(pos.shape[0]):
        s = shape[match[i]]
        out[i, 0] = lead[0] + c * s[0] - sn * s[1]
        out[i, 1] = lead[1] + sn * s[0] + c * s[1]
        out[i, 2] = lead[2] + s[2]


@kernel
def relative_observation_of(i, own, rec, shape, match, last, radius, d, others, absolute,
                            pos, lead, slots, out):
    """Follower i's (0-based) relative observation into ``out`` float32 (the module
    docstring's second table). own (12,) its measured state; rec (N, 12) what it has of
    every drone (leader first); last (dim,) its last action; pos (n, 3), lead (3,),
    slots (n, 3) scratch."""
    n = pos.shape[0]
    for m in range(n):
        for q in range(3):
            pos[m, q] = rec[1 + m, X + 2 * q]
    for q in range(3):
        pos[i, q] = own[X + 2 * q]
        lead[q] = rec[0, X + 2 * q]
    slots_of(lead, pos, shape, match, slots)
    for q in range(3):
        out[q] = (own[X + 2 * q] - slots[i, q]) / POSITION_SCALE
        out[3 + q] = (own[X + 2 * q + 1] - rec[0, X + 2 * q + 1]) / VELOCITY_SCALE
        out[9 + q] = rec[0, X + 2 * q + 1] / VELOCITY_SCALE
    out[6] = own[PHI] / ANGLE_SCALE
    out[7] = own[THETA] / ANGLE_SCALE
    out[8] = own[PSI] / ANGLE_SCALE
    c = 12
    for m in range(others.shape[0]):
        s = others[m]
        for q in range(3):
            out[c + q] = (rec[s, X + 2 * q] - own[X + 2 * q]) / NEIGHBOUR_SCALE
        c += 3
    out[c] = (_distance(rec[0], own) - radius) / POSITION_SCALE
    if others.shape[0] > 0:
        best = _distance(rec[others[0]], own)
        for m in range(1, others.shape[0]):
            best = _nan_min(best, _distance(rec[others[m]], own))
        out[c + 1] = (best - d) / POSITION_SCALE
    else:
        out[c + 1] = 0.0
    c += 2
    for q in range(last.shape[0]):
        out[c + q] = last[q]
    c += last.shape[0]
    if absolute:
        for q in range(3):
            out[c + q] = own[X + 2 * q] / ABSOLUTE_SCALE
            out[c + 3 + q] = own[X + 2 * q + 1] / VELOCITY_SCALE


@kernel
def task_terms_of(x, shape, match, radius, d, pos, lead, slots, slot_err, r_err, n_err, tilt):
    """The reward's error terms of one world's true states x (N, 12), per follower (n,):
    the distance to its slot (:func:`slots_of`, m), the radius and neighbour errors
    (:func:`formation_errors_of`, m) and the tilt arccos(cos phi cos theta), rad; pos
    (n, 3), lead (3,), slots (n, 3) scratch."""
    n = x.shape[0] - 1
    for q in range(3):
        lead[q] = x[0, X + 2 * q]
        for i in range(n):
            pos[i, q] = x[1 + i, X + 2 * q]
    slots_of(lead, pos, shape, match, slots)
    for i in range(n):
        dx, dy, dz = pos[i, 0] - slots[i, 0], pos[i, 1] - slots[i, 1], pos[i, 2] - slots[i, 2]
        slot_err[i] = math.sqrt(dx * dx + dy * dy + dz * dz)
        cs = math.cos(x[1 + i, PHI]) * math.cos(x[1 + i, THETA])
        tilt[i] = math.acos(min(1.0, max(-1.0, cs)))
    formation_errors_of(x, radius, d, r_err, n_err)


@kernel
def _task_worlds(x, shape, match, radius, d, active, pos, lead, slots, slot_err, r_err,
                 n_err, tilt):
    for w in range(x.shape[0]):
        if active[w]:
            task_terms_of(x[w], shape[w], match[w], radius[w], d[w], pos, lead, slots,
                          slot_err[w], r_err[w], n_err[w], tilt[w])


@kernel
def _bounded_rewards(slot_err, r_err, n_err, tilt, action, active, w_slot, s_slot, w_radius,
                     s_radius, w_neighbour, s_neighbour, w_effort, w_residual, acc):
    """acc (W, n) += the reward of one control update (module docstring) of every active
    world; a NaN error (a diverged state) counts as infinitely far (its term 0)."""
    dim = action.shape[2]
    for w in range(acc.shape[0]):
        if not active[w]:
            continue
        for i in range(acc.shape[1]):
            sq = 0.0
            for m in range(dim):
                sq += action[w, i, m] * action[w, i, m]
            r = (w_slot * _closeness(slot_err[w, i], s_slot)
                 + w_radius * _closeness(r_err[w, i], s_radius)
                 + w_neighbour * _closeness(n_err[w, i], s_neighbour)
                 - w_effort * (tilt[w, i] if tilt[w, i] == tilt[w, i] else math.pi)
                 - w_residual * (sq / dim))
            acc[w, i] += r


@kernel
def _closeness(e, sigma):
    """exp(-e / sigma) in (0, 1]; 0 for a NaN error."""
    return math.exp(-e / sigma) if e == e else 0.0


def target_shape_of(sc) -> np.ndarray:
    """(n, 3) m the target shape around the leader, as the metrics' shape residual has it
    (:func:`quadformation.metrics.target_shape`): the strategy's own (the offsets in
    offsets mode), else the regular polygon of radius R; with ``formation.shapes`` or a
    ``formation.dropout``, the shape in force at the start."""
    from quadformation.geometry import polygon_offsets

    if sc.formation.shapes or sc.formation.dropout:
        from quadformation.config.shapes import scenario_schedule

        return np.asarray(scenario_schedule(sc)[1][0], dtype=float)
    target = sc.strategy.target
    if target is not None:
        return np.asarray(target(sc), dtype=float).reshape(-1, 3)
    return polygon_offsets(sc.formation.radius, sc.n_followers)


def slot_matching(shape: np.ndarray, lead: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """(n,) int the vertex of ``shape`` (n, 3) each follower holds: the matching whose
    yaw-fitted slots (:func:`slots_of`) are nearest to the followers' positions ``pos``
    (n, 3) around the leader ``lead`` (3,) in the least-squares sense, searched over all
    matchings up to 6 followers; beyond, the followers and vertices in order of azimuth."""
    n = len(pos)
    if n > 6:
        az = np.arctan2(pos[:, 1] - lead[1], pos[:, 0] - lead[0])
        vz = np.arctan2(shape[:, 1], shape[:, 0])
        out = np.empty(n, dtype=np.int64)
        out[np.argsort(az)] = np.argsort(vz)
        return out
    best, best_cost = None, math.inf
    slots = np.empty((n, 3))
    lead, pos = np.asarray(lead, dtype=float), np.asarray(pos, dtype=float)
    for perm in itertools.permutations(range(n)):
        match = np.array(perm, dtype=np.int64)
        slots_of(lead, pos, shape, match, slots)
        cost = float(np.sum((pos - slots) ** 2))
        if cost < best_cost - 1e-12:
            best, best_cost = match, cost
    return best


@dataclass(frozen=True)
class Tasks:
    """What the relative observation and the bounded reward of W worlds' episodes read: the
    target shapes (W, n, 3) m and each follower's vertex (W, n) int (:func:`slot_matching`
    at the scenario's start)."""

    shape: np.ndarray
    match: np.ndarray

    @classmethod
    def of(cls, scenarios) -> "Tasks":
        shapes, matches = [], []
        for sc in scenarios:
            shape = target_shape_of(sc)
            p = np.asarray(sc.initial_positions, dtype=float)
            shapes.append(shape)
            matches.append(slot_matching(shape, p[0], p[1:]))
        return cls(shape=np.ascontiguousarray(np.stack(shapes)),
                   match=np.ascontiguousarray(np.stack(matches)))


@kernel
def _observe_worlds(own, received, ref, radius, d, others, out):
    for w in range(own.shape[0]):
        for i in range(own.shape[1]):
            observation_of(own[w, i], received[w, i], ref[w, 1 + i], radius[w], d[w],
                           others[i], out[w, i])


@dataclass(frozen=True)
class RewardWeights:
    """Weights and scales of the reward's terms (module docstring); each finite, weights
    >= 0, scales > 0. The defaults make the shape term the largest: a follower on its slot
    earns 1 a control update from it, 0.37 at 0.2 m, 0.1 at 0.46 m."""

    slot: float = 1.0  #: on exp(-e / slot_scale), e the distance to the slot
    slot_scale: float = 0.2  #: m
    radius: float = 0.5  #: on exp(-|r_0i - R| / radius_scale)
    radius_scale: float = 0.05  #: m
    neighbour: float = 0.5  #: on exp(-|nearest-neighbour distance - d| / neighbour_scale)
    neighbour_scale: float = 0.05  #: m
    effort: float = 0.1  #: 1/rad, on the tilt angle
    residual: float = 0.05  #: on the mean squared action entry (the residual's size)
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
            scale = f.name.endswith("_scale")
            if not (np.isfinite(v) and (v > 0 if scale else v >= 0)):
                raise ValueError(f"reward_weights.{f.name} = {v!r}: expected a finite "
                                 f"number {'> 0' if scale else '>= 0'}")
        return w


class Observer:
    """Index tables of one formation of n followers (shared by every world)."""

    def __init__(self, n_followers: int):
        n = self.n = n_followers
        #: (n, n - 1) the other followers of follower i (row i - 1), in cyclic order
        self.others = np.array([[1 + (i - 1 + j) % n for j in range(1, n)]
                                for i in range(1, n + 1)], dtype=int).reshape(n, n - 1)
        self.size = obs_size(n)
        self._pos, self._lead, self._slots = np.empty((n, 3)), np.empty(3), np.empty((n, 3))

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

    def relative(self, own: np.ndarray, received: np.ndarray, task: "Tasks",
                 last: np.ndarray, radius: np.ndarray, d: np.ndarray, absolute: bool
                 ) -> np.ndarray:
        """(W, n, relative_size) relative observations (module docstring) from the
        followers' own measured states own (W, n, 12), their received states
        (W, n, N, 12), each world's task, their last actions (W, n, dim) and R, d (W,)
        m."""
        W, dim = own.shape[0], last.shape[2]
        out = np.empty((W, self.n, relative_size(self.n, dim, absolute)), dtype=np.float32)
        _relative_worlds(own, received, task.shape, task.match, last, radius, d, self.others,
                         absolute, self._pos, self._lead, self._slots, out)
        return out


    def task_terms(self, x: np.ndarray, task: "Tasks", radius: np.ndarray, d: np.ndarray,
                   active: np.ndarray | None = None, out: dict | None = None) -> dict:
        """Per-follower error terms (W, n) of the true states x (W, N, 12) of the
        ``active`` worlds (W,) bool (None: all): slot_error, radius_error,
        neighbour_error (m) and tilt (rad), written into ``out`` when given."""
        W = x.shape[0]
        if out is None:
            out = {name: np.zeros((W, self.n)) for name in TERMS}
        if active is None:
            active = np.ones(W, dtype=bool)
        _task_worlds(x, task.shape, task.match, radius, d, active, self._pos, self._lead,
                     self._slots, out["slot_error"], out["radius_error"],
                     out["neighbour_error"], out["tilt"])
        return out

    def accumulate(self, terms: dict, action: np.ndarray, active: np.ndarray,
                   w: RewardWeights, acc: np.ndarray) -> None:
        """acc (W, n) += each active world's rewards of one control update (module
        docstring) from :meth:`task_terms` and the clipped actions (W, n, dim)."""
        _bounded_rewards(terms["slot_error"], terms["radius_error"], terms["neighbour_error"],
                         terms["tilt"], action, active, w.slot, w.slot_scale, w.radius,
                         w.radius_scale, w.neighbour, w.neighbour_scale, w.effort,
                         w.residual, acc)


#: The reward's error terms, per follower (:meth:`Observer.task_terms`; info of a step).
TERMS = ("slot_error", "radius_error", "neighbour_error", "tilt")


def step_rewards(acc: np.ndarray, updates: np.ndarray, terminated: np.ndarray,
                 w: RewardWeights) -> np.ndarray:
    """(W, n) a step's rewards: the summed rewards of its updates ``acc`` (W, n) over their
    number ``updates`` (W,), minus the crash penalty where ``terminated`` (W,)."""
    return acc / np.maximum(updates, 1)[:, None] - w.crash * terminated[:, None]


@kernel
def _relative_worlds(own, received, shape, match, last, radius, d, others, absolute, pos,
                     lead, slots, out):
    for w in range(own.shape[0]):
        for i in range(own.shape[1]):
            relative_observation_of(i, own[w, i], received[w, i], shape[w], match[w],
                                    last[w, i], radius[w], d[w], others[i], absolute, pos,
                                    lead, slots, out[w, i])
