"""A scenario's obstacles: its ``[[obstacles]]`` entries and the fields generated from its
seed (``[obstacles_forest]``, ``[obstacles_wall]``), as one list of primitives.

The forest draws from its own random stream (``feature_generators(seed)["obstacles"]``), so
the same seed places the same trunks and no other feature's draws move. The checks before a
flight (:func:`check_obstacles`) refuse an obstacle over a drone's start, a window a drone
cannot pass and a forest that cannot be placed, naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadformation.config.obstacles import (KINDS, MAX_OBSTACLES,  # noqa: F401 - re-exported
                                            collision_checked, collision_radius,
                                            has_obstacles)
from quadformation.errors import ParameterError
from quadformation.obstacles.distance import ObstacleTable, clearance_rows, empty_table

#: Candidate draws per trunk before a forest counts as one that cannot be placed.
FOREST_TRIES = 200
#: Samples of the leader's path the forest's corridor is measured against.
PATH_SAMPLES = 2000


class PlacementError(ParameterError):
    """An obstacle set that cannot be flown; ``keys`` are the dotted keys to change."""

    def __init__(self, message: str, *, keys: tuple[str, ...]):
        super().__init__(message)
        self.keys = tuple(keys)


@dataclass(frozen=True)
class Obstacle:
    """One static primitive (MuJoCo half-sizes, vertical axis)."""

    kind: str  #: box | cylinder | sphere | capsule
    pos: tuple  #: (3,) m, centre, world frame
    size: tuple  #: m, MuJoCo half-sizes (1 to 3 entries)
    yaw: float  #: rad
    name: str  #: geom name in the scene, unique
    key: str  #: the scenario key it comes from (``obstacles``, ``obstacles_forest``, ...)


@dataclass(frozen=True)
class Obstacles:
    """A scenario's obstacles, in scene order."""

    items: tuple[Obstacle, ...] = ()

    def __len__(self) -> int:
        return len(self.items)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.items)

    def table(self) -> ObstacleTable:
        """The compiled code's :class:`ObstacleTable`."""
        if not self.items:
            return empty_table()
        m = len(self.items)
        size = np.zeros((m, 3))
        for i, o in enumerate(self.items):
            size[i, :len(o.size)] = o.size
        yaw = np.array([o.yaw for o in self.items])
        return ObstacleTable(kind=np.array([KINDS.index(o.kind) for o in self.items],
                                           dtype=np.int64),
                             pos=np.array([o.pos for o in self.items], dtype=float),
                             size=size, rot=np.stack([np.cos(yaw), np.sin(yaw)], axis=1),
                             count=m)

    def clearance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Least signed distance (m) of each point (..., 3) to a surface, and the obstacle's
        index (-1 without obstacles), of the points' shape without the last axis."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        out, which = np.empty(len(pts)), np.empty(len(pts), dtype=np.int64)
        clearance_rows(pts, self.table(), out, which)
        shape = np.shape(points)[:-1]
        return out.reshape(shape), which.reshape(shape)


def _declared(sc) -> list[Obstacle]:
    out = []
    for i, e in enumerate(sc.obstacles):
        out.append(Obstacle(kind=e.kind, pos=tuple(e.pos), size=tuple(e.size),
                            yaw=math.radians(e.yaw), name=e.name or f"obstacle{i + 1}",
                            key="obstacles"))
    return out


def _wall(sc) -> list[Obstacle]:
    w = sc.obstacles_wall
    if not w.active:
        return []
    yaw = math.radians(w.yaw)
    along = np.array([-math.sin(yaw), math.cos(yaw)])  # the wall's face direction
    base = np.asarray(w.centre, dtype=float)
    (u, zc), (gw, gh) = w.gap_centre, w.gap_size
    half_t = w.thickness / 2
    pieces = {  # name: (u from, u to, z from, z to)
        "left": (-w.width / 2, u - gw / 2, 0.0, w.height),
        "right": (u + gw / 2, w.width / 2, 0.0, w.height),
        "below": (u - gw / 2, u + gw / 2, 0.0, zc - gh / 2),
        "above": (u - gw / 2, u + gw / 2, zc + gh / 2, w.height),
    }
    out = []
    for name, (u0, u1, z0, z1) in pieces.items():
        centre = base + along * (u0 + u1) / 2
        out.append(Obstacle(kind="box", pos=(float(centre[0]), float(centre[1]), (z0 + z1) / 2),
                            size=(half_t, (u1 - u0) / 2, (z1 - z0) / 2), yaw=yaw,
                            name=f"wall_{name}", key="obstacles_wall"))
    return out


def _path_xy(sc) -> np.ndarray:
    """(K, 2) m, the leader's path sampled over the flight, horizontal."""
    path = sc.leader_path()
    t = np.linspace(0.0, sc.sim.duration, PATH_SAMPLES)
    return np.array([np.asarray(path.at(float(tk)).pos)[:2] for tk in t])


def _forest(sc, rng: np.random.Generator) -> list[Obstacle]:
    f = sc.obstacles_forest
    if not f.active:
        return []
    starts = sc.initial_positions[:, :2]
    keep_off = collision_radius(sc) + 0.1  # from a start, beyond the drone's envelope
    half = f.corridor / 2
    path = _path_xy(sc) if half > 0 else np.zeros((0, 2))
    x0, x1, y0, y1 = f.area
    trunks: list[tuple[float, float, float]] = []
    tries = 0
    while len(trunks) < f.count:
        tries += 1
        if tries > FOREST_TRIES * f.count:
            raise PlacementError(
                f"[obstacles_forest] only {len(trunks)} of obstacles_forest.count = {f.count} "
                f"trunks could be placed in obstacles_forest.area = {f.area} m (radius up to "
                f"{f.radius_max:g} m, obstacles_forest.corridor = {f.corridor:g} m around the "
                f"leader's path, obstacles_forest.spacing = {f.spacing:g} m, clear of the "
                f"drones' starts) after {FOREST_TRIES * f.count} draws; lower the count, "
                "widen the area, or narrow the corridor or the spacing",
                keys=("obstacles_forest.count", "obstacles_forest.area",
                      "obstacles_forest.corridor", "obstacles_forest.spacing",
                      "obstacles_forest.radius_max"))
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        r = rng.uniform(f.radius_min, f.radius_max)
        p = np.array([x, y])
        if np.min(np.linalg.norm(starts - p, axis=1)) < r + keep_off:
            continue
        if len(path) and np.min(np.linalg.norm(path - p, axis=1)) < r + half:
            continue
        if any(math.hypot(x - a, y - b) < r + c + f.spacing for a, b, c in trunks):
            continue
        trunks.append((x, y, r))
    return [Obstacle(kind="cylinder", pos=(x, y, f.height / 2), size=(r, f.height / 2),
                     yaw=0.0, name=f"tree{i + 1}", key="obstacles_forest")
            for i, (x, y, r) in enumerate(trunks)]


#: The last few scenarios' obstacles, by what they are made from (a flight asks for them
#: several times: the checks, the scene, the loop's tables, the metrics).
_MADE: dict[tuple, Obstacles] = {}


def scenario_obstacles(sc) -> Obstacles:
    """Every obstacle of a scenario: its entries, its wall's boxes, its forest's trunks.

    Raises
    ------
    PlacementError
        a forest that cannot be placed, or more than the allowed number of obstacles.
    """
    if not has_obstacles(sc):
        return Obstacles()
    key = (sc.seed, repr(sc.obstacles), repr(sc.obstacles_wall), repr(sc.obstacles_forest),
           repr(sc.leader), sc.sim.duration, collision_radius(sc),
           sc.initial_positions.tobytes())
    made = _MADE.get(key)
    if made is None:
        made = _make(sc)
        if len(_MADE) >= 8:
            _MADE.pop(next(iter(_MADE)))
        _MADE[key] = made
    return made


def _make(sc) -> Obstacles:
    from quadformation.disturbances import feature_generators

    items = _declared(sc) + _wall(sc) + _forest(sc, feature_generators(sc.seed)["obstacles"])
    if len(items) > MAX_OBSTACLES:
        raise PlacementError(f"{len(items)} obstacles (at most {MAX_OBSTACLES})",
                             keys=("obstacles", "obstacles_forest.count"))
    names = [o.name for o in items]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})[0]
        raise PlacementError(f"[[obstacles]] name {twice!r} is also the name of a generated "
                             "obstacle (wall_*, tree*); choose another", keys=("obstacles",))
    return Obstacles(tuple(items))


def check_obstacles(sc) -> None:
    """The obstacles can be flown: placed, clear of every drone's start by its collision
    radius, and a window a drone fits through.

    Raises
    ------
    PlacementError
        naming the key to change.
    """
    if not has_obstacles(sc):
        return
    radius = collision_radius(sc)
    w = sc.obstacles_wall
    if w.active and min(w.gap_size) <= 2 * radius:
        raise PlacementError(
            f"[obstacles_wall] gap_size = {w.gap_size} m: a drone (collision radius "
            f"{radius:g} m, sim.collision_radius) needs a window wider and higher than "
            f"{2 * radius:g} m", keys=("obstacles_wall.gap_size",))
    obstacles = scenario_obstacles(sc)
    d, which = obstacles.clearance(sc.initial_positions)
    bad = np.flatnonzero(d < radius)
    if len(bad):
        i, o = int(bad[0]), obstacles.items[int(which[bad[0]])]
        who = "the leader" if i == 0 else f"follower {i}"
        start = "[leader] start" if i == 0 else "[formation] followers"
        raise PlacementError(
            f"[{o.key}] obstacle {o.name!r} ({o.kind} at {list(np.round(o.pos, 3))} m) is "
            f"{d[i]:.3f} m from {who}'s start, closer than its collision radius {radius:g} m "
            f"(sim.collision_radius); move the obstacle or {start}",
            keys=(o.key, "leader.start" if i == 0 else "formation.followers",
                  "sim.collision_radius"))
