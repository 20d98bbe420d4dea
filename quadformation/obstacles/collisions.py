"""Collisions and clearances of a flight, from its logged states.

A drone is held by a sphere (its envelope, ``sim.collision_radius``) around its centre; it
collides when the envelope touches an obstacle's surface or another drone's envelope, or
when its centre falls below ``sim.min_altitude`` (the ground). The same kernel
(:func:`~quadformation.obstacles.distance.collision_of`) stops a flight in the loop
(``sim.on_collision = "stop"``) and describes the collision afterwards; with ``"record"``
the collisions are counted here from the log, at the control rate.
"""

from __future__ import annotations

import math

import numpy as np

from quadformation.layout import POS
from quadformation.obstacles.distance import clearance_rows, collision_of
from quadformation.obstacles.field import collision_radius, scenario_obstacles


def describe_collision(sc, x: np.ndarray, names) -> str:
    """What touched what in one row of paper states x (N, 12): e.g. ``"drone 2
    (follower2) touched obstacle 'tree3' (cylinder, [obstacles_forest]), its centre at
    [4.1, 0.3, 2.0] m,"``; "" when nothing does."""
    obstacles = scenario_obstacles(sc)
    x = np.ascontiguousarray(x, dtype=float)
    i, other = collision_of(x, obstacles.table(), collision_radius(sc), sc.sim.min_altitude)
    if i < 0:
        return ""
    where = np.round(x[i, POS], 3).tolist()
    who = f"drone {i} ({names[i]})"
    if other >= 0:
        o = obstacles.items[other]
        what = f"obstacle {o.name!r} ({o.kind}, [{o.key}])"
    elif other == -1:
        what = "the ground"
    else:
        j = -2 - other
        what = f"drone {j} ({names[j]})"
    return f"{who} touched {what}, its centre at {where} m,"


def _touching(sc, pos: np.ndarray) -> np.ndarray:
    """(T, P) bool: which contact pairs touch at each row of positions (T, N, 3); the pairs
    are (drone, obstacle) for every obstacle, (drone, ground) and (drone, drone)."""
    obstacles = scenario_obstacles(sc)
    r = collision_radius(sc)
    T, N = pos.shape[:2]
    cols = []
    if len(obstacles):
        table = obstacles.table()
        for o in range(table.count):
            one = type(table)(kind=table.kind[o:o + 1], pos=table.pos[o:o + 1],
                              size=table.size[o:o + 1], rot=table.rot[o:o + 1], count=1)
            d = np.empty(T * N)
            which = np.empty(T * N, dtype=np.int64)
            clearance_rows(np.ascontiguousarray(pos.reshape(-1, 3)), one, d, which)
            cols.append(d.reshape(T, N) < r)
    cols.append(pos[:, :, 2] < sc.sim.min_altitude)
    for i in range(N - 1):
        gap = np.linalg.norm(pos[:, i + 1:] - pos[:, i:i + 1], axis=-1)
        cols.append(gap < 2 * r)
    return np.concatenate(cols, axis=1) if cols else np.zeros((T, 0), dtype=bool)


def collision_metrics(sc, t: np.ndarray, state: np.ndarray) -> dict:
    """The collision metrics of a flown log: ``collisions`` (contacts begun: a pair that
    starts touching, counted once until it parts), ``first_collision_s`` (NaN without one)
    and ``min_clearance_m`` (least distance from a drone's envelope to an obstacle's surface
    over the flight; NaN without obstacles; negative: it went in).

    Parameters
    ----------
    t : (T,) s.  state : (T, N, 12) paper states.
    """
    pos = np.ascontiguousarray(np.asarray(state, dtype=float)[:, :, POS])
    if len(pos) == 0:
        return {"collisions": 0, "first_collision_s": math.nan, "min_clearance_m": math.nan}
    touching = _touching(sc, pos)
    starts = np.concatenate([touching[:1], touching[1:] & ~touching[:-1]], axis=0)
    count = int(starts.sum())
    rows = np.flatnonzero(touching.any(axis=1))
    first = float(t[rows[0]]) if len(rows) else math.nan
    obstacles = scenario_obstacles(sc)
    clearance = math.nan
    if len(obstacles):
        d, _ = obstacles.clearance(pos)
        clearance = float(d.min() - collision_radius(sc))
    return {"collisions": count, "first_collision_s": first, "min_clearance_m": clearance}
