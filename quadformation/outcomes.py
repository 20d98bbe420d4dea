"""How a flight ended, in words: the status and message of a flight that stopped at a row
with a loop status code (:mod:`quadformation.loop`), MuJoCo's fatal warnings, and what
touched what in a collision."""

from __future__ import annotations

import mujoco
import numpy as np

from quadformation import loop as loop_kernel
from quadformation.scenario import Scenario

_WHY = {loop_kernel.NONFINITE: "has a non-finite state",
        loop_kernel.TILTED: "tilted beyond sim.max_tilt_deg",
        loop_kernel.RUNAWAY: "went beyond sim.max_distance",
        loop_kernel.BADCOMMAND: "got a non-finite command from its control law",
        loop_kernel.GROUNDED: "fell below sim.min_altitude (hit the ground)",
        loop_kernel.COLLIDED: "collided"}

#: MuJoCo's warnings that mean its state can no longer be trusted (it may have reset it).
FATAL_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")


def mujoco_warnings(data: mujoco.MjData) -> list[str]:
    """Names and counts of the fatal MuJoCo warnings raised so far (MuJoCo's own counters)."""
    out = []
    for name in FATAL_WARNINGS:
        stat = data.warning[int(getattr(mujoco.mjtWarning, name))]
        if stat.number > 0:
            out.append(f"{name} x{stat.number} (info {stat.lastinfo})")
    return out


#: What to look at, by the check that stopped a flight (the rest: an unstable flight).
_ADVICE = {loop_kernel.BADCOMMAND: "Check the control law's commands.",
           loop_kernel.GROUNDED: "Check the thrust the control law commands (sim.min_altitude "
                                 "= -1 lets drones rest on the floor instead)."}


def _divergence_message(names, drone: int, t: float, why: str, code: int = -1) -> str:
    who = f"drone {drone} ({names[drone]}) " if drone >= 0 else ""
    advice = _ADVICE.get(code, "Lower the formation gains, slow the leader, or check the "
                               "parameters.")
    return f"{who}{why} at t = {t:.3f} s; the log up to there is kept. {advice}"


def collision_of_row(sc: Scenario, log, row: int, code: int, names) -> str:
    """What touched what at row ``row`` of a flight that stopped with ``code``, when that
    is a collision (COLLIDED, or GROUNDED with the collision checks on); else ""."""
    from quadformation.obstacles import collision_checked
    from quadformation.obstacles.collisions import describe_collision

    if code not in (loop_kernel.COLLIDED, loop_kernel.GROUNDED) or not collision_checked(sc):
        return ""
    if code == loop_kernel.COLLIDED:
        row -= 1  # the flight stopped after the row of the collision
    return describe_collision(sc, log.state[min(row, len(log.state) - 1)], names)


def outcome(names, t: np.ndarray, keep: int, code: int, drone: int, problem: str, *,
            collision: str = "") -> tuple[int, str, str]:
    """(rows kept, status, message) of a flight that stopped at row ``keep`` with status
    ``code`` (and MuJoCo's ``problem``, if any); ``collision`` (:func:`collision_of_row`)
    makes it ``"collided"``."""
    if code == loop_kernel.OK:
        return keep, "completed", ""
    if collision:  # the row of the collision is the last one kept
        return max(keep, 1), "collided", (f"{collision} at t = {t[max(keep - 1, 0)]:.3f} s; "
                                          "the log up to there is kept")
    why = problem or _WHY[code]
    return max(keep, 1), "diverged", _divergence_message(names, drone, t[min(keep, len(t) - 1)],
                                                         why, code)
