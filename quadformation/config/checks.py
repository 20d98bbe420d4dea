"""The scenario's rules across sections: start positions, the leader's path, the output
folder, the memory of the tables, and the warnings the CLI prints before a flight.

The rules within one section are declared beside it (its ``check`` method); these need
several sections, or derived quantities (the path, the rule base, the formation).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from quadformation.config.scenario import LOG_BUDGET_BYTES, Scenario, input_table_bytes
from quadformation.errors import ParameterError
from quadformation.files import has_control_character

#: Bounds of derived quantities, checked at load (see docs/reliability.md).
MAX_STEPS = 10_000          # waypoints of a steps path
MAX_SINE_ACCEL = 10 * 9.81  # m/s^2, peak A w^2 of a sine path per axis


def cross_checks(sc: Scenario, fail: Callable[[tuple[str, ...], str], None]) -> None:
    """Rules across sections and of derived quantities; each calls ``fail(keys, text)``
    (which raises) naming the dotted key(s) involved. The rules within one section are
    that section's own (:meth:`~quadformation.config.fields.Section.check`)."""
    f = sc.formation
    table_bytes = input_table_bytes(sc)
    if table_bytes > LOG_BUDGET_BYTES:
        fail(("sim.duration", "sim.control_rate", "formation.n_followers", "formation.followers"),
             f"[sim] duration, control_rate and the formation's size: the disturbance tables "
             f"([sensors], [links], [wind]) of {sc.sim.duration:g} s at "
             f"{sc.sim.control_rate:g} Hz for {1 + sc.n_followers} drones would take "
             f"{table_bytes / 2**30:.1f} GiB of memory (limit {LOG_BUDGET_BYTES / 2**30:.0f} "
             "GiB); shorten [sim] duration, lower control_rate, or switch a feature off")
    v = sc.video  # even sizes and every bound: VideoOptions checks them itself
    if v.fps > sc.sim.control_rate:
        fail(("video.fps", "sim.control_rate"), f"[video] fps = {v.fps:g} is above [sim] "
             f"control_rate = {sc.sim.control_rate:g} Hz, the control rate at which the motion is "
             "logged")
    if f.radius >= sc.sim.max_distance:
        fail(("formation.radius", "sim.max_distance"), f"[formation] radius = {f.radius:g} m "
             f"is beyond [sim] max_distance = {sc.sim.max_distance:g} m")
    _check_output_dir(sc.output.dir, fail)
    _check_start(sc, fail)
    _check_path(sc, fail)
    try:
        sc.rule_base()
        sc.formation_config()
        path = sc.leader_path()
    except ParameterError as exc:
        fail(("leader", "fuzzy", "formation"), str(exc))
    pos = sc.initial_positions
    jump = float(np.linalg.norm(np.asarray(path.at(0.0).pos) - pos[0]))
    if jump > 0.05:
        fail(("leader.start", "leader.sine"),
             f"[leader] the path starts at {np.round(path.at(0.0).pos, 3).tolist()} m, "
             f"{jump:.2f} m from leader.start = {list(sc.leader.start)}; make them meet (for a "
             "sine: centre + amplitude * sin(phase) = start, e.g. phase = -pi/2 and centre = "
             "start + amplitude)")


def _check_output_dir(text: str, fail) -> None:
    """[output] dir must be a usable path: no NUL or control characters, not too long."""
    if has_control_character(text):
        fail(("output.dir",), f"[output] dir = {text[:60]!r} holds a NUL or control "
             "character; give a plain folder path")
    if len(os.fsencode(text)) > 4000 or any(len(os.fsencode(part)) > 255
                                            for part in Path(text).parts):
        fail(("output.dir",), f"[output] dir = {text[:60]!r}...: the path or one of its "
             "names is too long (at most 4000 bytes, 255 per name)")


def _check_start(sc: Scenario, fail) -> None:
    """Initial positions: apart, above the floor, inside max_distance; name the keys."""
    f = sc.formation
    if f.followers:
        f_keys, f_txt = ("formation.followers",), "[formation] followers"
    else:
        f_keys = ("formation.radius", "formation.n_followers")
        f_txt = (f"[formation] radius = {f.radius:g} m with n_followers = {f.n_followers} "
                 "(the default polygon around leader.start)")
    pos = sc.initial_positions
    lim = sc.sim.max_distance
    if (np.abs(pos) >= lim).any():
        who = "[leader] start" if (np.abs(pos[0]) >= lim).any() else f_txt
        fail(("sim.max_distance", "leader.start") + f_keys,
             f"{who}: a drone starts beyond [sim] max_distance = {lim:g} m; move it or "
             "raise max_distance")
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(len(pos)) * 1e300
    if dist.min() < 0.5:
        i, j = sorted(np.unravel_index(np.argmin(dist), dist.shape))
        keys = (("leader.start",) if i == 0 else ()) + f_keys
        who = ("[leader] start and " if i == 0 else "") + f_txt
        fail(keys, f"{who}: drones {i} and {j} start {dist.min():.2f} m apart; keep at least "
             "0.5 m (two arm spans) between initial positions")
    if (pos[:, 2] < 0.3).any():
        who = "[leader] start" if pos[0, 2] < 0.3 else f_txt
        fail(("leader.start",) + f_keys,
             f"{who}: every drone must start at z >= 0.3 m (above the floor)")


def _check_path(sc: Scenario, fail) -> None:
    """The leader's path: a bounded number of steps, inside max_distance, finite accelerations."""
    ld, lim = sc.leader, sc.sim.max_distance
    start = np.asarray(ld.start)
    if ld.path == "steps":
        if (np.abs(ld.goal) >= lim).any():
            fail(("leader.goal", "sim.max_distance"), f"[leader] goal = {ld.goal} lies beyond "
                 f"[sim] max_distance = {lim:g} m")
        k = float(np.abs(np.asarray(ld.goal) - start).max() / ld.step)
        if k > MAX_STEPS:
            fail(("leader.goal", "leader.step", "leader.start"),
                 f"[leader] goal, start and step give {k:.3g} steps (at most {MAX_STEPS}); "
                 "raise step")
    elif ld.path == "waypoints":
        wp = np.asarray(ld.waypoints)
        if len(wp) > MAX_STEPS:
            fail(("leader.waypoints",), f"[leader] waypoints lists {len(wp)} points (at most "
                 f"{MAX_STEPS})")
        if (np.abs(wp) >= lim).any():
            fail(("leader.waypoints", "sim.max_distance"), "[leader] waypoints: a waypoint "
                 f"lies beyond [sim] max_distance = {lim:g} m")
    else:
        s = ld.sine
        c, a, w = np.asarray(s.centre), np.abs(s.amplitude), np.abs(s.omega)
        if (np.abs(c) + a >= lim).any():
            fail(("leader.sine.centre", "leader.sine.amplitude", "sim.max_distance"),
                 "[leader.sine] centre and amplitude: the path leaves [sim] max_distance = "
                 f"{lim:g} m")
        if (a * w**2 > MAX_SINE_ACCEL).any():
            fail(("leader.sine.amplitude", "leader.sine.omega"),
                 f"[leader.sine] amplitude and omega: peak acceleration A w^2 = "
                 f"{float((a * w**2).max()):.3g} m/s^2 (at most {MAX_SINE_ACCEL:.3g} m/s^2, "
                 "10 g)")
        if (np.abs(s.phase) > 1e6).any():
            fail(("leader.sine.phase",), "[leader.sine] phase: keep each within +-1e6 rad")




#: A follower farther than this from the plane through the leader that best fits the
#: followers' start counts as off-plane (preflight_warnings).
PLANE_TOLERANCE = 0.01


def preflight_warnings(sc: Scenario) -> list[str]:
    """Legal scenarios whose flight may not do what the user expects; the CLI prints them.

    Today: with n >= 4 followers in potential mode, followers that do not start in a plane
    through the leader may settle into a non-regular shape where the potential is already
    zero (docs/formation.md), so the formation is not the polygon; and a law's table
    (``[pid]``) set away from its defaults while another law flies, which reads none of it.
    """
    out = unread_law_tables(sc) + unread_strategy_tables(sc)
    n = sc.n_followers
    if sc.formation.mode == "potential" and n >= 4:
        rel = sc.follower_start - np.asarray(sc.leader.start, dtype=float)
        normal = np.linalg.svd(rel)[2][-1]  # of the best plane through the leader
        off = float(np.abs(rel @ normal).max())
        if off > PLANE_TOLERANCE:
            out.append(f"{sc.source}: [formation] followers: the {n} followers do not start in "
                       f"a plane through the leader (one is {off:.2f} m off the best such "
                       "plane); with 4 or more followers the potential fields may then settle "
                       "into a shape that is not the regular polygon (docs/formation.md). Start "
                       "them in a plane through the leader, or use formation.mode = 'offsets'; "
                       "metrics.json's shape_residual_max_m tells how far the result is")
    return out


def unread_strategy_tables(sc: Scenario) -> list[str]:
    """A warning for each formation strategy's table that holds values other than its
    defaults while ``formation.mode`` is a strategy that does not read it."""
    from quadformation.config.strategies import formations

    registered = formations()
    flown = registered.get(sc.formation.mode)
    read = set(flown.sections) if flown is not None else set()
    out = []
    for table in {t for s in registered.values() for t in s.sections} - read:
        cls = next(s.sections[table] for s in registered.values() if table in s.sections)
        try:
            default = table not in sc.tables or bool(sc.tables[table] == cls())
        except Exception:  # noqa: BLE001 - a section whose fields do not compare
            continue
        if not default:
            readers = " or ".join(repr(n) for n, s in registered.items() if table in s.sections)
            out.append(f"{sc.source}: [{table}] is set, but only formation.mode = {readers} "
                       f"reads it; this flight's strategy is {sc.formation.mode!r}, which does "
                       "not use those values")
    return sorted(out)


def unread_law_tables(sc: Scenario) -> list[str]:
    """A warning for each law table (a registered law's section) that holds values other
    than its defaults while ``control.law`` is a law that does not read it."""
    from quadformation.config.registry import laws

    registered = laws()
    flown = registered.get(sc.control.law)
    read = set(flown.sections) if flown is not None else set()
    out, seen = [], set(read)
    for law in registered.values():
        for table, cls in law.sections.items():
            if table in seen or table not in sc.tables:
                continue
            seen.add(table)
            try:
                default = bool(sc.tables[table] == cls())
            except Exception:  # noqa: BLE001 - a section whose fields do not compare
                continue
            if not default:
                readers = " or ".join(repr(n) for n, other in registered.items()
                                      if table in other.sections)
                out.append(f"{sc.source}: [{table}] is set, but only control.law = {readers} "
                           f"reads it; this flight's law is {sc.control.law!r}, which does "
                           "not use those values")
    return out
