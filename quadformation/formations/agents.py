"""Integrator agents flown by a formation strategy's kernel: the literature's own model,
for checking a strategy against its theory before (and beside) the physics.

Each follower is a point mass that tracks the reference its strategy writes, as an ideal
inner loop would::

    double:  a_i = k_p (p_ref - p_i) + k_v (v_ref - v_i)
    single:  v_i = k_p (p_ref - p_i) + v_ref

(defaults near the PDC's hover gains on x and y: k_p 2 1/s^2, k_v 2.4 1/s), stepped by
semi-implicit Euler. The leader follows a given path. The strategy's kernel is called as
the closed loop calls it (:data:`~quadformation.formations` seam), once per follower per
step, with the follower's neighbours' rows filled and every other row NaN (a strategy that
reads a row it was not given poisons its reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from quadformation.frames import NX


@dataclass(frozen=True)
class AgentFlight:
    """The agents' trajectories, time first.

    Attributes
    ----------
    t : (T,) s.
    pos, vel : (T, N, 3) m, m/s, leader first.
    ref : (T, N, 12) the references the strategy wrote (row 0: the leader's state).
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    ref: np.ndarray


def still_leader(p: Sequence[float]) -> Callable[[float], tuple]:
    """A leader at rest at p (3,) m, heading 0."""
    p = np.asarray(p, dtype=float)
    return lambda t: (p, np.zeros(3), 0.0, 0.0)


def complete_graph(n: int) -> list[np.ndarray]:
    """Neighbours of every follower 1..n (index i; entry 0 unused): everyone, leader included."""
    return [np.zeros(0, dtype=np.int64)] + [
        np.array([j for j in range(n + 1) if j != i], dtype=np.int64) for i in range(1, n + 1)]


def fly_agents(formation, start: np.ndarray, *, duration: float, leader: Callable[[float], tuple],
               neighbours: Sequence[np.ndarray] | None = None, dt: float = 0.02,
               model: str = "double", k_p: float = 2.0, k_v: float = 2.4,
               update: Callable | None = None) -> AgentFlight:
    """Fly followers at ``start`` (n, 3) m from rest under ``formation``.

    Parameters
    ----------
    formation : a CompiledFormation (its update kernel, params, state).
    start : (n, 3) m, the followers' initial positions.
    duration : s.  dt : s, step.
    leader : t -> (position (3,) m, velocity (3,) m/s, heading rad, heading rate rad/s).
    neighbours : per follower i (index i, 1..n) its neighbours, ascending (0: the leader);
        default: the complete graph.
    model : "double" or "single" integrators.
    update : the kernel to call (default ``formation.update``; e.g. its un-compiled twin).
    """
    if model not in ("double", "single"):
        raise ValueError(f"model must be 'double' or 'single', got {model!r}")
    start = np.asarray(start, dtype=float)
    n = len(start)
    nbr = complete_graph(n) if neighbours is None else [np.asarray(a, dtype=np.int64)
                                                         for a in neighbours]
    update = formation.update if update is None else update
    state = formation.new_state(n + 1)
    steps = int(round(duration / dt)) + 1
    pos, vel = np.zeros((steps, n + 1, 3)), np.zeros((steps, n + 1, 3))
    refs = np.zeros((steps, n + 1, NX))
    p, v = np.zeros((n + 1, 3)), np.zeros((n + 1, 3))
    p[1:] = start
    rows = [np.concatenate([[i], nbr[i]]).astype(np.int64) if i else None for i in range(n + 1)]
    x = np.full((n + 1, NX), np.nan)
    full = np.zeros((n + 1, NX))
    for k in range(steps):
        t = k * dt
        pl, vl, psi, rate = leader(t)
        p[0], v[0] = pl, vl
        pos[k], vel[k] = p, v
        full[:, 6::2], full[:, 7::2] = p, v
        full[0, 4], full[0, 5] = psi, rate
        full[1:, 4] = psi  # the followers fly the leader's heading
        refs[k, 0] = full[0]
        for i in range(1, n + 1):
            x[rows[i]] = full[rows[i]]
            update(formation.params, i, t, x, nbr[i], state[i], refs[k, i])
            x[rows[i]] = np.nan  # what follower i was not given stays unreadable
        if k == steps - 1:
            break
        p_ref, v_ref = refs[k, 1:, 6::2], refs[k, 1:, 7::2]
        if model == "double":
            v[1:] += dt * (k_p * (p_ref - p[1:]) + k_v * (v_ref - v[1:]))
        else:
            v[1:] = k_p * (p_ref - p[1:]) + v_ref
        p[1:] += dt * v[1:]
    return AgentFlight(t=dt * np.arange(steps), pos=pos, vel=vel, ref=refs)
