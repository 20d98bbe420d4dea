"""The cascaded PID baseline: position -> attitude -> body rate, of the kind drone simulators ship.

Three nested loops, each a few times faster than the one it serves (docs/control.md,
"Baselines"); steps 1 and 2 are the position loop and its output:

1. **Position** (world frame, per axis): a PID on the position error with the velocity
   error as its D term, plus the reference's own acceleration as feedforward::

       a = a_ref + K_p (p_ref - p) + K_d (v_ref - v) + K_i int (p_ref - p) dt

   The integrator is clamped so its share of ``a`` stays within ``integral_limit``
   (anti-windup). a_ref is read back from the reference: its vertical part from
   ``thrust_ff`` (m z_ddot_ref), its horizontal part from the reference's roll and pitch
   (the exact inverse of :func:`quadformation.references.attitude_for_acceleration`, so
   a drone on its reference asks for exactly the reference's attitude); off with
   ``attitude_feedforward = false``.
2. **Thrust and tilt**: the thrust direction must be parallel to t = a + g e_z. In the
   frame turned by the drone's yaw, roll and pitch follow from t as in the reference
   (theta_d = atan2(t_x, t_z), phi_d = atan2(-t_y, hypot(t_x, t_z))); the horizontal part
   of t is scaled down so the tilt stays within ``max_tilt_deg``, and t_z is kept at least
   ``min_thrust_ratio`` g. u1 = m t_z / (cos phi cos theta) with the *measured* angles,
   as the PDC's attitude trim; m and g are the controller's model.
3. **Attitude**: Euler-angle errors (yaw wrapped) times ``att_p`` / ``yaw_p`` give desired
   Euler rates, plus the reference's own rates as feedforward.
4. **Body rate**: desired and measured Euler rates mapped to body rates
   (omega = W(phi, theta) eta_dot); a PID on the body-rate error (D on the measured rate,
   no kick on reference jumps) gives angular accelerations alpha, and torques
   tau = I alpha with the model's inertia: u2 = tau_x / l, u3 = tau_y / l (N, rotor force
   differences, :mod:`quadformation.mixer`), u4 = tau_z (N m). The small gyroscopic
   term omega x I omega is left to the feedback.

Gains are model-free (accelerations per error); the model enters only through m, g,
I and l. The law is one per-drone kernel (:func:`pid_update`) behind the controller seam
(:mod:`quadformation.laws.base`), compiled for the loop and run un-compiled as the reference.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.errors import ParameterError
from quadformation.frames import wrap
from quadformation.jit import kernel
from quadformation.config.vehicle import QuadrotorParams
from quadformation.laws.base import CompiledLaw, ControlOutput, command
from quadformation.laws.pid.gains import LOG_FIELDS, STATE_FIELDS, PIDGains  # noqa: F401



class PIDParams(NamedTuple):
    """Constants of the cascaded PID (compiled as a typed tuple); per-axis arrays (x, y, z)
    for the position loop, (roll, pitch, yaw) for the attitude and rate loops."""

    pos_p: np.ndarray  #: (3,) 1/s^2
    pos_d: np.ndarray  #: (3,) 1/s
    pos_i: np.ndarray  #: (3,) 1/s^3
    pos_int_max: np.ndarray  #: (3,) m s, clamp of the position integral (0 where pos_i = 0)
    att_p: np.ndarray  #: (3,) 1/s
    rate_p: np.ndarray  #: (3,) 1/s
    rate_i: np.ndarray  #: (3,) 1/s^2
    rate_d: np.ndarray  #: (3,) -
    rate_int_max: np.ndarray  #: (3,) rad, clamp of the rate-error integral (0 where rate_i = 0)
    inertia: np.ndarray  #: (3,) kg m^2, the model's (Ix, Iy, Iz)
    mass: float  #: kg, the model's
    gravity: float  #: m/s^2
    arm_length: float  #: m
    tan_max_tilt: float  #: tan(max_tilt_deg)
    min_vertical: float  #: m/s^2, lowest t_z = min_thrust_ratio g
    attitude_ff: bool  #: use the reference's attitude and rates as feedforward
    dt: float  #: s, control period (the integrators' and the rate D term's step)


@kernel
def _clamp(v, lim):
    """v clipped to [-lim, lim]; NaN passes through (explicit compares, same compiled or not)."""
    if v > lim:
        return lim
    if v < -lim:
        return -lim
    return v


@kernel
def _position_axis(p, state, a, e, de, a_ref):
    """Desired acceleration (m/s^2) along world axis a from position error e (m), velocity
    error de (m/s) and the reference's acceleration a_ref; updates integrator state[a]."""
    state[a] = _clamp(state[a] + e * p.dt, p.pos_int_max[a])
    return a_ref + p.pos_p[a] * e + p.pos_d[a] * de + p.pos_i[a] * state[a]


@kernel
def _rate_axis(p, state, a, err, rate, primed):
    """Torque (N m) about body axis a from body-rate error err and measured rate (rad/s);
    updates the rate integrator state[3 + a] and the previous rate state[6 + a]."""
    state[3 + a] = _clamp(state[3 + a] + err * p.dt, p.rate_int_max[a])
    alpha = p.rate_p[a] * err + p.rate_i[a] * state[3 + a]
    if primed:
        alpha -= p.rate_d[a] * (rate - state[6 + a]) / p.dt
    state[6 + a] = rate
    return p.inertia[a] * alpha


@kernel
def body_rate_loop(p, state, x, rd_phi, rd_theta, rd_psi, u):
    """Step 4 for one drone: desired Euler rates (rad/s) to torques u[1:4] through the
    body-rate PID, with omega = W(phi, theta) eta_dot for the error and the measurement;
    updates the rate integrators and the D term's memory in ``state``. Also the attitude
    mode of :mod:`quadformation.envs`."""
    phi, theta = x[0], x[2]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    e_phi, e_theta, e_psi = rd_phi - x[1], rd_theta - x[3], rd_psi - x[5]
    primed = state[9] > 0.5
    tau_x = _rate_axis(p, state, 0, e_phi - st * e_psi, x[1] - st * x[5], primed)
    tau_y = _rate_axis(p, state, 1, cf * e_theta + sf * ct * e_psi,
                       cf * x[3] + sf * ct * x[5], primed)
    tau_z = _rate_axis(p, state, 2, -sf * e_theta + cf * ct * e_psi,
                       -sf * x[3] + cf * ct * x[5], primed)
    state[9] = 1.0
    u[1] = tau_x / p.arm_length
    u[2] = tau_y / p.arm_length
    u[3] = tau_z


@kernel
def pid_update(p, state, x, ref, thrust_ff, u, log):
    """The cascaded PID for one drone: commands u (4,), log (3,) and its state (10,)
    updated in place (signature and units in :mod:`quadformation.laws.base`).

    Any non-finite input (state, reference, feedforward or law state) gives NaN commands
    and log and leaves the state untouched: the same in compiled and un-compiled form.
    """
    finite = math.isfinite(thrust_ff)
    for j in range(12):
        finite = finite and math.isfinite(x[j]) and math.isfinite(ref[j])
    for j in range(state.shape[0]):
        finite = finite and math.isfinite(state[j])
    if not finite:
        for a in range(4):
            u[a] = math.nan
        for a in range(log.shape[0]):
            log[a] = math.nan
        return
    g, m = p.gravity, p.mass
    phi, theta, psi = x[0], x[2], x[4]
    # 1. position loop (world frame); the reference's acceleration as feedforward
    ff_x = 0.0
    ff_y = 0.0
    ff_z = thrust_ff / m
    if p.attitude_ff:
        # horizontal part from the reference's roll and pitch (its own yaw frame)
        tz_ref = g + ff_z
        ax_r = tz_ref * math.tan(ref[2])
        ay_r = -tz_ref * math.tan(ref[0]) / math.cos(ref[2])
        cr, sr = math.cos(ref[4]), math.sin(ref[4])
        ff_x = cr * ax_r - sr * ay_r
        ff_y = sr * ax_r + cr * ay_r
    acc_x = _position_axis(p, state, 0, ref[6] - x[6], ref[7] - x[7], ff_x)
    acc_y = _position_axis(p, state, 1, ref[8] - x[8], ref[9] - x[9], ff_y)
    acc_z = _position_axis(p, state, 2, ref[10] - x[10], ref[11] - x[11], ff_z)
    # 2. thrust direction t = a + g e_z in the drone's yaw frame; tilt and thrust limits
    cy, sy = math.cos(psi), math.sin(psi)
    tx = cy * acc_x + sy * acc_y
    ty = -sy * acc_x + cy * acc_y
    tz = g + acc_z
    if tz < p.min_vertical:
        tz = p.min_vertical
    horizontal = math.hypot(tx, ty)
    limit = tz * p.tan_max_tilt
    if horizontal > limit:
        tx *= limit / horizontal
        ty *= limit / horizontal
    theta_d = math.atan2(tx, tz)
    phi_d = math.atan2(-ty, math.hypot(tx, tz))
    u[0] = m * tz / (math.cos(phi) * math.cos(theta))
    # 3. attitude loop: desired Euler rates
    rd_phi = p.att_p[0] * (phi_d - phi)
    rd_theta = p.att_p[1] * (theta_d - theta)
    rd_psi = p.att_p[2] * wrap(ref[4] - psi)
    if p.attitude_ff:
        rd_phi += ref[1]
        rd_theta += ref[3]
        rd_psi += ref[5]
    # 4. body-rate loop
    body_rate_loop(p, state, x, rd_phi, rd_theta, rd_psi, u)
    log[0] = phi_d
    log[1] = theta_d
    log[2] = u[0]


class PIDController:
    """The cascaded PID for a batch of drones (a :class:`~quadformation.laws.base.Controller`).

    Parameters
    ----------
    params : the controller's model of the quadrotor (mass, gravity, inertia, arm length).
    gains : PIDGains.
    dt : s, control period (1 / sim.control_rate).
    """

    name = "pid"

    def __init__(self, params: QuadrotorParams, gains: PIDGains = PIDGains(), *,
                 dt: float):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"the PID's control period must be > 0 s, got {dt!r}")
        self.params = params
        self.gains = gains
        self.dt = float(dt)
        k = gains

        def vec(*v):
            return np.array(v, dtype=float)

        def int_max(limit, ki):
            return limit / ki if ki > 0 else 0.0

        self._law = CompiledLaw(
            name=self.name, update=pid_update,
            params=PIDParams(
                pos_p=vec(k.pos_p_xy, k.pos_p_xy, k.pos_p_z),
                pos_d=vec(k.pos_d_xy, k.pos_d_xy, k.pos_d_z),
                pos_i=vec(k.pos_i_xy, k.pos_i_xy, k.pos_i_z),
                pos_int_max=vec(*(int_max(k.integral_limit, ki)
                                  for ki in (k.pos_i_xy, k.pos_i_xy, k.pos_i_z))),
                att_p=vec(k.att_p, k.att_p, k.yaw_p),
                rate_p=vec(k.rate_p, k.rate_p, k.yaw_rate_p),
                rate_i=vec(k.rate_i, k.rate_i, k.yaw_rate_i),
                rate_d=vec(k.rate_d, k.rate_d, k.yaw_rate_d),
                rate_int_max=vec(*(int_max(k.rate_integral_limit, ki)
                                   for ki in (k.rate_i, k.rate_i, k.yaw_rate_i))),
                inertia=vec(*params.inertia), mass=float(params.mass),
                gravity=float(params.gravity), arm_length=float(params.arm_length),
                tan_max_tilt=math.tan(math.radians(k.max_tilt_deg)),
                min_vertical=float(k.min_thrust_ratio * params.gravity),
                attitude_ff=bool(k.attitude_feedforward), dt=self.dt),
            state_size=len(STATE_FIELDS), log_name="pid", log_size=len(LOG_FIELDS))

    @classmethod
    def from_scenario(cls, sc) -> "PIDController":
        """The scenario's PID: gains ``[pid]``, model ``[quadrotor]``, period 1 / control_rate."""
        return cls(sc.quadrotor, sc.pid, dt=1.0 / sc.sim.control_rate)

    def law(self) -> CompiledLaw:
        return self._law

    def command(self, x: np.ndarray, x_ref: np.ndarray, *, thrust_ff: float = 0.0,
                state: np.ndarray | None = None) -> ControlOutput:
        """PID commands for states x (N, 12) tracking full-state references x_ref (N, 12).

        ``state`` (N, 10) holds the integrators between calls and is updated in place
        (fresh zeros if None: a first update). The output's ``log`` holds, per drone,
        the desired roll and pitch (rad) and thrust (N) (:data:`LOG_FIELDS`).
        """
        return command(self, x, x_ref, thrust_ff=thrust_ff, state=state)
