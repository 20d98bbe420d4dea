"""``formation.shapes``: a schedule of target shapes, each from a time on.

Each entry is an inline table::

    shapes = [{from = 0.0, shape = "polygon"},
              {from = 30.0, shape = "line", spacing = 1.5, behind = 0.0},
              {from = 45.0, shape = "v", spacing = 1.2, angle_deg = 40.0},
              {from = 60.0, shape = "offsets", offsets = [[1.5, 0, 0], [0, 1.5, 0], ...]}]

========== ===========================================================================
from       s, when the shape starts (ascending; before the first, the default polygon)
shape      polygon: the regular polygon of radius ``radius`` (default formation.radius);
           line: a line abreast (along y), followers ``spacing`` m apart: through the
           leader at +s, -s, +2 s, ... (its place left free), or, with ``behind`` m,
           that far behind it (along -x), centred on its track; v: a V opening
           backwards from the leader, its arms ``angle_deg`` from the track, followers
           ``spacing`` m apart along them;
           offsets: the listed ``offsets`` (n rows [x, y, z] m from the leader)
========== ===========================================================================

Shapes are in the world frame at heading 0 (the virtual structure turns them with the
leader's heading). Which follower takes which place of a new shape: the matching nearest to
the places they held in the previous one (least total squared distance), so that a change
of shape moves every follower as little as it can.

Validation is pure Python (read with every scenario); :func:`shape_schedule` builds the
slot table with NumPy.
"""

from __future__ import annotations

import math

SHAPES = ("polygon", "line", "v", "offsets")
#: Keys an entry may hold, by shape (besides ``from`` and ``shape``).
OPTIONS = {"polygon": ("radius",), "line": ("spacing", "behind"),
           "v": ("spacing", "angle_deg"), "offsets": ("offsets",)}


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_shapes(entries: list, n_followers: int, fail) -> None:
    """Check the schedule ``entries`` (a list of dicts) for ``n_followers``; ``fail(keys,
    text)`` raises the section's error."""
    keys = ("shapes",)
    last = -math.inf
    for k, e in enumerate(entries):
        where = f"[formation] shapes[{k}]"
        if not _number(e.get("from")) or e["from"] < 0:
            fail(keys, f"{where}: needs from = a time >= 0 s, got {e.get('from')!r}")
        if e["from"] <= last:
            fail(keys, f"{where}: from = {e['from']:g} s is not after the previous entry's "
                 f"{last:g} s; list the shapes in time order")
        last = e["from"]
        shape = e.get("shape")
        if shape not in SHAPES:
            fail(keys, f"{where}: shape = {shape!r}; accepted values are "
                 + ", ".join(map(repr, SHAPES)))
        extra = set(e) - {"from", "shape", *OPTIONS[shape]}
        if extra:
            fail(keys, f"{where}: {', '.join(sorted(extra))} is not a key of a {shape!r} "
                 f"shape (accepted: from, shape, {', '.join(OPTIONS[shape])})")
        for name in ("radius", "spacing"):
            if name in e and not (_number(e[name]) and e[name] > 0):
                fail(keys, f"{where}: {name} = {e[name]!r} must be a length > 0 m")
        if "behind" in e and not (_number(e["behind"]) and e["behind"] >= 0):
            fail(keys, f"{where}: behind = {e['behind']!r} must be a distance >= 0 m")
        if "angle_deg" in e and not (_number(e["angle_deg"]) and 0 < e["angle_deg"] < 90):
            fail(keys, f"{where}: angle_deg = {e['angle_deg']!r} must lie in (0, 90) deg")
        if shape == "offsets":
            rows = e.get("offsets")
            if not (isinstance(rows, list) and len(rows) == n_followers and all(
                    isinstance(r, list) and len(r) == 3 and all(map(_number, r))
                    for r in rows)):
                fail(keys, f"{where}: an 'offsets' shape needs offsets = {n_followers} rows "
                     "[x, y, z] m (one per follower)")


def refuse_shapes(sc, why: str) -> None:
    """Raise for a scenario with ``formation.shapes`` whose strategy has no slots to move."""
    if sc.formation.shapes:
        from quadformation.errors import ParameterError

        raise ParameterError(
            f"{sc.source or 'the scenario'}: formation.shapes is read by the strategies with "
            f"slots (consensus, distance, bearing, virtual); formation.mode = "
            f"{sc.formation.mode!r} {why}. Drop formation.shapes, or choose one of them "
            "(virtual with virtual.turn = false flies scheduled offsets)")


def shape_offsets(entry: dict, n: int, *, radius: float, phase: float = 0.0):
    """(n, 3) m: the places of one schedule entry relative to the leader, in its own
    order (the matching to followers is :func:`shape_schedule`'s); a polygon's first vertex
    at bearing ``phase`` rad."""
    import numpy as np

    from quadformation.geometry import line_offsets, polygon_offsets, v_offsets

    shape = entry["shape"]
    if shape == "polygon":
        return polygon_offsets(float(entry.get("radius", radius)), n, phase=phase)
    if shape == "line":
        return line_offsets(float(entry.get("spacing", radius)), n,
                            behind=float(entry.get("behind", 0.0)))
    if shape == "v":
        return v_offsets(float(entry.get("spacing", radius)), n,
                         angle=math.radians(float(entry.get("angle_deg", 45.0))))
    return np.asarray(entry["offsets"], dtype=float)


def shape_schedule(entries: list, start_slots, *, radius: float, phase: float = 0.0,
                   dropout: int = 0, dropout_time: float = 0.0):
    """(slot_times (S,) s, slots (S, n, 3) m) of a schedule: the first row the formation's
    own slots ``start_slots`` (n, 3) m, from 0 s (replaced by an entry from 0 s), then each
    entry's places, matched to the followers by least total squared distance from the
    places they held before. Polygons turn as the formation's own (first vertex at bearing
    ``phase`` rad), so a polygon from 0 s is the formation's own.

    ``dropout`` (a follower, 1..n; 0: none): from ``dropout_time`` on, every shape is made
    for the n - 1 others (the shape in force then re-made at that time); the follower that
    dropped out keeps the slot it had (no one reads it)."""
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    current = np.asarray(start_slots, dtype=float)
    n = len(current)
    first = {"from": 0.0, "shape": "polygon"} if dropout else None
    steps = sorted(entries, key=lambda e: e["from"])
    if dropout:  # the shape in force at the drop-out, re-made for the n - 1 others
        before = [e for e in steps if e["from"] <= dropout_time]
        again = dict(before[-1]) if before else dict(first)
        again["from"] = float(dropout_time)
        if again["shape"] == "offsets" and len(again["offsets"]) == n:
            again["offsets"] = [r for k, r in enumerate(again["offsets"]) if k != dropout - 1]
        steps = [e for e in steps if e["from"] < dropout_time] + [again] + [
            e for e in steps if e["from"] > dropout_time]
    times, rows = [0.0], [current]
    for e in steps:
        gone = dropout if dropout and e["from"] >= dropout_time else 0
        keep = [k for k in range(n) if k != gone - 1]
        if e["shape"] == "offsets":
            offsets = np.asarray(e["offsets"], dtype=float)
            places = offsets[keep] if len(offsets) == n else offsets
        else:
            places = shape_offsets(e, len(keep), radius=radius, phase=phase)
            cost = ((current[keep][:, None] - places[None]) ** 2).sum(axis=-1)
            places = places[linear_sum_assignment(cost)[1]]
        row = current.copy()
        row[keep] = places
        if float(e["from"]) == 0.0:
            times, rows = [], []
        times.append(float(e["from"]))
        rows.append(row)
        current = row
    return np.array(times), np.ascontiguousarray(np.stack(rows))


def scenario_schedule(sc):
    """(slot_times (S,) s, slots (S, n, 3) m) of a scenario: its formation's offsets (the
    leader-centred polygon of radius R by default, :meth:`Scenario.formation_config`), then
    each shape of ``formation.shapes`` from its time on, and the n - 1 others' shapes after
    a ``formation.dropout`` (:func:`shape_schedule`)."""
    import numpy as np

    f = sc.formation
    offsets = np.ascontiguousarray(sc.formation_config().offsets, dtype=float)
    if not f.shapes and not f.dropout:
        return np.zeros(1), offsets.reshape(1, -1, 3).copy()
    rel = sc.follower_start - np.asarray(sc.leader.start, dtype=float)
    phase = float(np.arctan2(rel[:, 1], rel[:, 0]).min())  # the formation's own polygon's
    return shape_schedule(f.shapes, offsets, radius=float(f.radius), phase=phase,
                          dropout=int(f.dropout), dropout_time=float(f.dropout_time))
