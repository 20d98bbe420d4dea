"""What reaches MuJoCo besides its own physics: rotor motors and the aerodynamic wrenches.

Written once, per drone, as kernels (:mod:`quadformation.jit`) that the closed loop and the
plant call:

* :func:`motor_speed_of` -- first-order rotor-speed lag with an optional rate limit, between
  the mixer's command and the rotors (``[motors]``; off: the rotors turn as commanded);
* :func:`aero_wrench_of` -- the paper's rotational friction -K_fa w|w| and rotor gyroscopic
  torque J_r Omega_r (-q, p, 0) (body frame), the quadratic body drag
  -1/2 rho (C_d A)_a |v_rel| v_rel,a per body axis, and the linear friction's wind part
  +K_ft v_wind (the free-joint damping applies -K_ft v), as one world-frame wrench;
* :func:`joint_force_of` -- the wrench path (``sim.actuation = "wrench"``; the site motors
  do the same for "rotors"): the rotors' total force and torque about the centre of mass
  plus the held aerodynamic wrench, as the free joint's generalized force (``qfrc_applied``:
  world-frame force, body-frame torque), so MuJoCo needs no Jacobian to apply it.

v_rel = v - v_wind is the air-relative velocity. ``dynamics.aero_body_torque`` and
``dynamics.rotor_body_wrench`` are the independent NumPy forms the tests hold these to.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.frames import rotate_unit, unit_quat
from quadformation.jit import kernel


class PlantConstants(NamedTuple):
    """The plant's own constants (its ``[plant]`` parameters, which may differ from the
    controller's model), compiled as a typed tuple."""

    thrust_coeff: float  #: b of the plant's rotors, N s^2/rad^2
    thrust_scale: float  #: b_plant / b_controller: exactly 1.0 without mismatch
    arm: float  #: l, m
    yaw_torque_per_thrust: float  #: d / b of the plant, m
    rotor_inertia: float  #: J_r, kg m^2
    Kfa: np.ndarray  #: (3,) N m s^2/rad^2, rotational friction
    Kft: np.ndarray  #: (3,) N s/m, linear translational friction (for its wind part)
    rot_friction: bool  #: apply -K_fa w|w|
    gyroscopic: bool  #: apply J_r Omega_r (-q, p, 0)
    trans_friction: bool  #: linear friction on (its wind part is applied here)
    body_drag: bool  #: apply the quadratic body drag
    half_rho_cda: np.ndarray  #: (3,) kg/m, 1/2 rho (C_d A) per body axis
    max_rotor_speed: float  #: rad/s, the plant's w_max


@kernel
def motor_speed_of(command, previous, speed, decay, max_step):
    """Rotor speeds (4,) rad/s after one control period of a first-order lag.

    ``speed = command + (previous - command) * decay`` with decay = exp(-dt / tau): the
    exact response to a command held over the period; the change is then limited to
    +-``max_step`` rad/s (rate limit times dt; inf: no limit). ``command`` is the previous
    period's command.
    """
    for m in range(4):
        s = command[m] + (previous[m] - command[m]) * decay
        change = s - previous[m]
        if change > max_step:
            s = previous[m] + max_step
        elif change < -max_step:
            s = previous[m] - max_step
        speed[m] = s


@kernel
def aero_wrench_of(qpos, qvel, rotor_speed, wind, c, out):
    """World-frame aerodynamic force (out[0:3], N) and torque (out[3:6], N m) on one drone.

    qpos (7,), qvel (6,) free joint; rotor_speed (4,) rad/s; wind (3,) m/s world frame.
    """
    w, qx, qy, qz = unit_quat(qpos[3], qpos[4], qpos[5], qpos[6])  # once, for every turn
    p, q, r = qvel[3], qvel[4], qvel[5]
    tx = ty = tz = 0.0
    if c.rot_friction:
        tx -= c.Kfa[0] * p * abs(p)
        ty -= c.Kfa[1] * q * abs(q)
        tz -= c.Kfa[2] * r * abs(r)
    if c.gyroscopic:
        jo = c.rotor_inertia * (rotor_speed[0] - rotor_speed[1] + rotor_speed[2]
                                - rotor_speed[3])
        tx -= jo * q
        ty += jo * p
    out[3], out[4], out[5] = rotate_unit(w, qx, qy, qz, tx, ty, tz)
    fx = fy = fz = 0.0
    if c.trans_friction:
        fx, fy, fz = c.Kft[0] * wind[0], c.Kft[1] * wind[1], c.Kft[2] * wind[2]
    if c.body_drag:
        vx, vy, vz = qvel[0] - wind[0], qvel[1] - wind[1], qvel[2] - wind[2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        bx, by, bz = rotate_unit(w, -qx, -qy, -qz, vx, vy, vz)  # world to body
        dx, dy, dz = rotate_unit(w, qx, qy, qz, -c.half_rho_cda[0] * speed * bx,
                                 -c.half_rho_cda[1] * speed * by,
                                 -c.half_rho_cda[2] * speed * bz)
        fx += dx
        fy += dy
        fz += dz
    out[0], out[1], out[2] = fx, fy, fz


@kernel
def joint_force_of(qpos, thrust, aero, c, out):
    """Generalized force out (6,) of one drone's free joint: the rotors' total force and
    torque about the centre of mass, thrust (4,) N per rotor, plus the aerodynamic wrench
    aero (6,) (world force, world torque: :func:`aero_wrench_of`).

    MuJoCo's free joint takes a world-frame force on its first three DOFs and a body-frame
    torque on the last three; with the centre of mass at the joint (``body_ipos = 0``,
    checked where the scene is built) this is exactly the wrench ``xfrc_applied`` would apply,
    without MuJoCo's per-body Jacobian (``mj_applyFT``; about a quarter of its step for free
    bodies).
    """
    f1, f2, f3, f4 = thrust[0], thrust[1], thrust[2], thrust[3]
    w, x, y, z = unit_quat(qpos[3], qpos[4], qpos[5], qpos[6])  # once, for both turns
    fx, fy, fz = rotate_unit(w, x, y, z, 0.0, 0.0, f1 + f2 + f3 + f4)
    ax, ay, az = rotate_unit(w, -x, -y, -z, aero[3], aero[4], aero[5])  # world to body
    l, db = c.arm, c.yaw_torque_per_thrust
    out[0] = aero[0] + fx
    out[1] = aero[1] + fy
    out[2] = aero[2] + fz
    out[3] = ax + l * (f4 - f2)
    out[4] = ay + l * (f3 - f1)
    out[5] = az + db * (f1 - f2 + f3 - f4)


@kernel
def aero_wrenches(qpos, qvel, rotor_speed, wind, c, out):
    """:func:`aero_wrench_of` for every drone: out (N, 6)."""
    for i in range(qpos.shape[0]):
        aero_wrench_of(qpos[i], qvel[i], rotor_speed[i], wind[i], c, out[i])


@kernel
def joint_forces(qpos, thrust, aero, c, out):
    """:func:`joint_force_of` for every drone: out (N, 6), the drones' rows of
    ``qfrc_applied``."""
    for i in range(qpos.shape[0]):
        joint_force_of(qpos[i], thrust[i], aero[i], c, out[i])


def plant_constants(params, *, aero, controller_thrust_coeff=None) -> PlantConstants:
    """:class:`PlantConstants` of a plant parameter set.

    Parameters
    ----------
    params : QuadrotorParams of the plant.
    aero : AeroSwitches (which terms act).
    controller_thrust_coeff : b of the controller's model (default: the plant's).
    """
    b_ctrl = params.thrust_coeff if controller_thrust_coeff is None else controller_thrust_coeff
    return PlantConstants(
        thrust_coeff=float(params.thrust_coeff),
        thrust_scale=float(params.thrust_coeff) / float(b_ctrl),
        arm=float(params.arm_length), yaw_torque_per_thrust=float(params.yaw_torque_per_thrust),
        rotor_inertia=float(params.rotor_inertia),
        Kfa=np.array(params.rot_friction, dtype=float),
        Kft=np.array(params.trans_friction, dtype=float),
        rot_friction=bool(aero.rot_friction), gyroscopic=bool(aero.gyroscopic),
        trans_friction=bool(aero.trans_friction),
        body_drag=bool(aero.body_drag),
        half_rho_cda=0.5 * float(params.air_density) * np.asarray(params.drag_area, dtype=float),
        max_rotor_speed=float(params.max_rotor_speed))
