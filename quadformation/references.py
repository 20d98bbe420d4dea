"""Leader reference trajectories: waypoint paths "in steps of 1" and per-axis sinusoids.

Every reference gives position *and* velocity, so the full-state PDC tracks it without lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.errors import ParameterError
from quadformation.layout import DPHI, DTHETA, NX, PHI, POS, PSI, THETA, VEL


@dataclass(frozen=True)
class ReferenceSample:
    """Reference at one time.

    Attributes
    ----------
    pos : (3,) m, world frame.  vel : (3,) m/s.  acc : (3,) m/s^2.
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic minimum-jerk profile on s in [0, 1]: value, d/ds, d2/ds2."""
    s = np.clip(s, 0.0, 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5,
            30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3)


def step_waypoints(start: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    """Waypoints from start to goal in steps of at most ``step`` m per axis, (K + 1, 3).

    The paper's "(1, 0, 2) to (7, 6, 8) in steps of 1" gives six equal steps of (1, 1, 1).
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if not step > 0:
        raise ParameterError(f"leader.step must be > 0 m, got {step!r}")
    k = int(np.ceil(np.abs(goal - start).max() / step - 1e-9))
    k = max(k, 1)
    return start + np.linspace(0.0, 1.0, k + 1)[:, None] * (goal - start)


@dataclass(frozen=True)
class WaypointPath:
    """Hold, then move from waypoint to waypoint, each move a minimum-jerk transition.

    Attributes
    ----------
    waypoints : (K, 3) m; the first is the start.
    move_time : s per move between consecutive waypoints.
    dwell : s of hover at each reached waypoint before the next move.
    hold : s of hover at the start before the first move.
    """

    waypoints: np.ndarray
    move_time: float
    dwell: float
    hold: float = 0.0

    def __post_init__(self) -> None:
        if self.move_time <= 0 or self.dwell < 0 or self.hold < 0:
            raise ParameterError("leader move_time must be > 0 s, dwell and hold >= 0 s")

    @property
    def end_time(self) -> float:
        """Time at which the last waypoint is reached, s."""
        return self.hold + (len(self.waypoints) - 1) * (self.move_time + self.dwell) - self.dwell

    @property
    def final_position(self) -> np.ndarray:
        return np.asarray(self.waypoints[-1], dtype=float)

    def at(self, t) -> ReferenceSample:
        """Reference at time(s) t (scalar or (T,) s); fields (3,) or (T, 3)."""
        wp = np.asarray(self.waypoints, dtype=float)
        t = np.asarray(t, dtype=float)
        n_moves = len(wp) - 1
        if n_moves == 0:
            shape = t.shape + (3,)
            return ReferenceSample(np.broadcast_to(wp[0], shape).copy(), np.zeros(shape),
                                   np.zeros(shape))
        period = self.move_time + self.dwell
        tau = np.maximum(t - self.hold, 0.0)
        k = np.minimum((tau // period).astype(int), n_moves - 1)
        s = np.clip((tau - k * period) / self.move_time, 0.0, 1.0)
        h, dh, ddh = _min_jerk(s)
        delta = wp[k + 1] - wp[k]
        return ReferenceSample(wp[k] + h[..., None] * delta,
                               (dh / self.move_time)[..., None] * delta,
                               (ddh / self.move_time**2)[..., None] * delta)


@dataclass(frozen=True)
class SinePath:
    """r(t) = centre + amplitude * sin(omega (t - hold) + phase), per axis, after a hold.

    Attributes
    ----------
    centre, amplitude : (3,) m.  omega : (3,) rad/s.  phase : (3,) rad.
    hold : s held at r(hold) before the motion starts.
    """

    centre: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    hold: float = 0.0

    @property
    def end_time(self) -> float:
        return self.hold

    def at(self, t) -> ReferenceSample:
        """Reference at time(s) t (scalar or (T,) s); fields (3,) or (T, 3)."""
        t = np.asarray(t, dtype=float)[..., None]
        tau = np.maximum(t - self.hold, 0.0)
        a = np.asarray(self.amplitude, dtype=float)
        w = np.asarray(self.omega, dtype=float)
        arg = w * tau + np.asarray(self.phase, dtype=float)
        moving = (t > self.hold).astype(float)
        return ReferenceSample(np.asarray(self.centre) + a * np.sin(arg),
                               moving * a * w * np.cos(arg),
                               -moving * a * w**2 * np.sin(arg))

    @property
    def final_position(self) -> np.ndarray | None:
        return None


def attitude_for_acceleration(acc: np.ndarray, yaw, gravity: float):
    """Roll and pitch (rad) at which thrust alone gives world acceleration ``acc`` (..., 3) m/s^2.

    Inverts the translational rows of Eq. (2) (friction neglected): the thrust direction
    R e_z must be parallel to acc + g e_z. Used as the attitude part of the leader's
    reference so the PDC does not fight the tilt a moving reference needs.
    """
    t = np.asarray(acc, dtype=float) + np.array([0.0, 0.0, gravity])
    c, s = np.cos(yaw), np.sin(yaw)
    tx = c * t[..., 0] + s * t[..., 1]  # thrust direction in the yaw-rotated frame
    ty = -s * t[..., 0] + c * t[..., 1]
    theta = np.arctan2(tx, t[..., 2])
    phi = np.arctan2(-ty, np.hypot(tx, t[..., 2]))
    return phi, theta


def leader_reference_table(path, t: np.ndarray, *, yaw: float, gravity: float, mass: float,
                           feedforward: bool, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The leader's 12-state reference and thrust feedforward at every control time t (T,),
    computed once before the loop.

    Position and velocity come from the path; with ``feedforward`` the roll and pitch
    whose thrust makes the path's acceleration, and their rates (forward difference over
    the control period ``dt``), and the vertical thrust feedforward m z_ddot_ref; yaw held
    at ``yaw``, rad.

    Returns
    -------
    ref : (T, 12) paper-state references (Eq. 5 order).
    thrust_ff : (T,) N, m z_ddot_ref (zeros without feedforward).
    """
    t = np.asarray(t, dtype=float)
    ref = np.zeros(t.shape + (NX,))
    now = path.at(t)
    ref[..., POS] = now.pos
    ref[..., VEL] = now.vel
    ref[..., PSI] = yaw
    if not feedforward:
        return ref, np.zeros(t.shape)
    phi, theta = attitude_for_acceleration(now.acc, yaw, gravity)
    phi_n, theta_n = attitude_for_acceleration(path.at(t + dt).acc, yaw, gravity)
    ref[..., PHI], ref[..., THETA] = phi, theta
    ref[..., DPHI] = (phi_n - phi) / dt
    ref[..., DTHETA] = (theta_n - theta) / dt
    return ref, mass * now.acc[..., 2]
