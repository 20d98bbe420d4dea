"""Analytical quadrotor models, pure and batched over drones.

* :func:`paper_f` -- the paper's nonlinear model, Eq. (2), with the corrections of
  docs/model.md's errata (1/m instead of l/m, u4/Iz, sign-preserving quadratic friction).
  It treats Euler rates as body rates (a small-angle model).
* :func:`newton_euler_deriv` -- the exact rigid-body model (quaternion attitude, body
  rates, Euler's equations) with the same thrust, friction and gyroscopic forces; the
  reference MuJoCo must match.
* :func:`aero_body_torque` / :func:`aero_world_force` -- the paper's friction and
  rotor-gyroscopic terms as a wrench; MuJoCo's plant applies the same functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.frames import (DPHI, DPSI, DTHETA, DX, DY, DZ, NX, PHI, PSI, THETA, X, Y,
                                  Z, quat_to_rotmat)
from quadformation.mixer import ROTOR_DIRECTIONS, ROTOR_YAW_SIGNS, Mixer, rotor_speed_sum
from quadformation.config.vehicle import AeroSwitches, QuadrotorParams  # noqa: F401


def rotor_speeds_of_inputs(u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Rotor speeds (..., 4), rad/s, that realise u; negative w^2 taken as 0 (no clipping above)."""
    f = Mixer(params).thrusts_unclipped(u)
    return np.sqrt(np.maximum(f, 0.0) / params.thrust_coeff)


def paper_f(x: np.ndarray, u: np.ndarray, params: QuadrotorParams, *,
            rotor_speed: np.ndarray | None = None) -> np.ndarray:
    """Paper Eq. (2), corrected: x_dot = f(x, u).

    Parameters
    ----------
    x : (..., 12) paper state (see :mod:`quadformation.frames`).
    u : (..., 4) inputs (u1 N, u2 N, u3 N, u4 N m).
    params : QuadrotorParams
    rotor_speed : (..., 4) rad/s, optional. Rotor speeds for Omega_r; by default those
        that realise u through Eq. (3).

    Returns
    -------
    (..., 12) state derivative.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    p = params
    if rotor_speed is None:
        rotor_speed = rotor_speeds_of_inputs(u, p)
    om_r = rotor_speed_sum(rotor_speed)
    phi, dphi = x[..., PHI], x[..., DPHI]
    theta, dtheta = x[..., THETA], x[..., DTHETA]
    psi, dpsi = x[..., PSI], x[..., DPSI]
    u1, u2, u3, u4 = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    ss, cs = np.sin(psi), np.cos(psi)
    l, m = p.arm_length, p.mass

    xdot = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (NX,)))
    xdot[..., PHI] = dphi
    xdot[..., DPHI] = (dtheta * dpsi * (p.Iy - p.Iz) / p.Ix
                       - p.rotor_inertia / p.Ix * om_r * dtheta
                       - p.Kfax / p.Ix * dphi * np.abs(dphi)
                       + l / p.Ix * u2)
    xdot[..., THETA] = dtheta
    xdot[..., DTHETA] = (dphi * dpsi * (p.Iz - p.Ix) / p.Iy
                         + p.rotor_inertia / p.Iy * om_r * dphi
                         - p.Kfay / p.Iy * dtheta * np.abs(dtheta)
                         + l / p.Iy * u3)
    xdot[..., PSI] = dpsi
    xdot[..., DPSI] = (dtheta * dphi * (p.Ix - p.Iy) / p.Iz
                       - p.Kfaz / p.Iz * dpsi * np.abs(dpsi)
                       + u4 / p.Iz)
    xdot[..., X] = x[..., DX]
    xdot[..., DX] = -p.Kftx / m * x[..., DX] + (cf * st * cs + sf * ss) * u1 / m
    xdot[..., Y] = x[..., DY]
    xdot[..., DY] = -p.Kfty / m * x[..., DY] + (cf * st * ss - sf * cs) * u1 / m
    xdot[..., Z] = x[..., DZ]
    xdot[..., DZ] = -p.Kftz / m * x[..., DZ] - p.gravity + cf * ct * u1 / m
    return xdot


# --- the exact rigid-body model ------------------------------------------------------

def aero_body_torque(omega_body: np.ndarray, rotor_speed: np.ndarray,
                     params: QuadrotorParams, switches: AeroSwitches = AeroSwitches()
                     ) -> np.ndarray:
    """Rotational friction plus rotor gyroscopic torque, (..., 3) N m, body frame.

    The paper writes both on Euler rates (Eq. 2); on a rigid body they act on the body
    rates, to which the Euler rates reduce at small angles. Friction is sign-preserving,
    -K w|w| (docs/model.md, Errata and readings).
    """
    w = np.asarray(omega_body, dtype=float)
    tau = np.zeros_like(w)
    if switches.rot_friction:
        tau -= np.asarray(params.rot_friction) * w * np.abs(w)
    if switches.gyroscopic:
        jo = params.rotor_inertia * rotor_speed_sum(rotor_speed)
        tau[..., 0] -= jo * w[..., 1]
        tau[..., 1] += jo * w[..., 0]
    return tau


def aero_world_force(vel_world: np.ndarray, params: QuadrotorParams,
                     switches: AeroSwitches = AeroSwitches()) -> np.ndarray:
    """Linear translational friction -K_ft v, (..., 3) N, world frame."""
    v = np.asarray(vel_world, dtype=float)
    if not switches.trans_friction:
        return np.zeros_like(v)
    return -np.asarray(params.trans_friction) * v


def rotor_body_wrench(thrust: np.ndarray, params: QuadrotorParams
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Total rotor force and torque on the body, body frame, from per-rotor thrusts (..., 4) N.

    Returns
    -------
    force_body : (..., 3) N, (0, 0, sum f).
    torque_body : (..., 3) N m, arm moments plus yaw reaction torques.
    """
    f = np.asarray(thrust, dtype=float)
    arms = params.arm_length * ROTOR_DIRECTIONS  # (4, 3)
    # r x (0, 0, f) = (r_y f, -r_x f, 0)
    tx = f @ arms[:, 1]
    ty = -(f @ arms[:, 0])
    tz = params.yaw_torque_per_thrust * (f @ ROTOR_YAW_SIGNS)
    zeros = np.zeros_like(tx)
    return (np.stack([zeros, zeros, f.sum(axis=-1)], axis=-1),
            np.stack([tx, ty, tz], axis=-1))


@dataclass(frozen=True)
class RigidState:
    """Rigid-body state of a batch of drones.

    Attributes
    ----------
    pos : (N, 3) m, world frame, z up.
    quat : (N, 4) unit quaternion (w, x, y, z), body to world.
    vel : (N, 3) m/s, world frame.
    omega : (N, 3) rad/s, body frame.
    """

    pos: np.ndarray
    quat: np.ndarray
    vel: np.ndarray
    omega: np.ndarray


def _quat_mul_omega(quat: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """q_dot = 0.5 q (x) (0, omega_body)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    p, q, r = np.moveaxis(omega, -1, 0)
    return 0.5 * np.stack([
        -x * p - y * q - z * r,
        w * p + y * r - z * q,
        w * q + z * p - x * r,
        w * r + x * q - y * p,
    ], axis=-1)


def newton_euler_deriv(s: RigidState, thrust: np.ndarray, params: QuadrotorParams,
                       switches: AeroSwitches = AeroSwitches()) -> RigidState:
    """Time derivative of the exact rigid-body model under per-rotor thrusts (N, 4), N.

    m v_dot = R (0, 0, sum f) - m g e_z - K_ft v
    I w_dot = tau_rotors + tau_aero - w x (I w)
    """
    p = params
    R = quat_to_rotmat(s.quat)
    f_body, tau_body = rotor_body_wrench(thrust, p)
    rotor_speed = np.sqrt(np.maximum(thrust, 0.0) / p.thrust_coeff)
    acc = (np.einsum("...ij,...j->...i", R, f_body) + aero_world_force(s.vel, p, switches)) / p.mass
    acc[..., 2] -= p.gravity
    inertia = np.asarray(p.inertia)
    tau = tau_body + aero_body_torque(s.omega, rotor_speed, p, switches)
    tau = tau - np.cross(s.omega, inertia * s.omega)
    return RigidState(pos=s.vel, quat=_quat_mul_omega(s.quat, s.omega), vel=acc,
                      omega=tau / inertia)


def rk4_step(s: RigidState, thrust: np.ndarray, dt: float, params: QuadrotorParams,
             switches: AeroSwitches = AeroSwitches()) -> RigidState:
    """One classical Runge-Kutta step of :func:`newton_euler_deriv`, thrust held, dt in s."""
    def add(a: RigidState, k: RigidState, h: float) -> RigidState:
        return RigidState(a.pos + h * k.pos, a.quat + h * k.quat, a.vel + h * k.vel,
                          a.omega + h * k.omega)

    k1 = newton_euler_deriv(s, thrust, params, switches)
    k2 = newton_euler_deriv(add(s, k1, dt / 2), thrust, params, switches)
    k3 = newton_euler_deriv(add(s, k2, dt / 2), thrust, params, switches)
    k4 = newton_euler_deriv(add(s, k3, dt), thrust, params, switches)
    out = RigidState(
        s.pos + dt / 6 * (k1.pos + 2 * k2.pos + 2 * k3.pos + k4.pos),
        s.quat + dt / 6 * (k1.quat + 2 * k2.quat + 2 * k3.quat + k4.quat),
        s.vel + dt / 6 * (k1.vel + 2 * k2.vel + 2 * k3.vel + k4.vel),
        s.omega + dt / 6 * (k1.omega + 2 * k2.omega + 2 * k3.omega + k4.omega),
    )
    return RigidState(out.pos, out.quat / np.linalg.norm(out.quat, axis=-1, keepdims=True),
                      out.vel, out.omega)


def rk4_paper_step(x: np.ndarray, u: np.ndarray, dt: float, params: QuadrotorParams,
                   *, model=None) -> np.ndarray:
    """One RK4 step of a model x_dot = model(x, u) (default :func:`paper_f`), u held."""
    fn = model if model is not None else (lambda xx, uu: paper_f(xx, uu, params))
    k1 = fn(x, u)
    k2 = fn(x + dt / 2 * k1, u)
    k3 = fn(x + dt / 2 * k2, u)
    k4 = fn(x + dt * k3, u)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
