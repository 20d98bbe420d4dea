"""The closed loop's hot path, compiled with numba: one call per control update.

This module is the fast twin of the readable NumPy reference in ``frames``, ``fuzzy``,
``control``, ``formation``, ``mixer`` and ``dynamics``: it computes exactly the same
quantities, fused into one pass over the drones with no temporary arrays, and writes
straight into MuJoCo's ``ctrl`` / ``xfrc_applied`` and the preallocated log.
``tests/test_kernels.py`` holds it to the reference (same trajectories to ~1e-12) and
``sim.engine = "reference"`` runs the NumPy path instead.

Packed constants (``pack_constants``) keep the compiled signatures short; their layout is
defined once here.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Layout of the packed constants ---------------------------------------------------------
C_MASS, C_ARM, C_IX, C_IY, C_IZ, C_B, C_DB, C_JR = range(8)
C_KFAX, C_KFAY, C_KFAZ, C_G, C_FMAX = range(8, 13)
C_ROT_FRICTION, C_GYRO, C_TRIM_ATTITUDE = range(13, 16)
C_FMODE, C_RADIUS, C_D, C_KATT, C_KREP, C_KDAMP = range(16, 22)
C_MAX_COS_TILT, C_MAX_DIST = range(22, 24)
N_CONST = 24

# Status codes returned by control_step.
OK, NONFINITE, TILTED, RUNAWAY = 0, 1, 2, 3

_JIT = dict(cache=True, fastmath=False, nogil=True)


def pack_constants(params, *, aero, trim: str = "attitude", formation=None,
                   max_tilt_deg: float = 80.0, max_distance: float = 1000.0) -> np.ndarray:
    """Constants of a run as one float64 vector (layout: the ``C_*`` indices above).

    Without ``formation`` the formation entries stay 0 (enough for the force kernels).
    """
    c = np.zeros(N_CONST)
    c[C_MASS], c[C_ARM] = params.mass, params.arm_length
    c[C_IX], c[C_IY], c[C_IZ] = params.inertia
    c[C_B], c[C_DB] = params.thrust_coeff, params.yaw_torque_per_thrust
    c[C_JR] = params.rotor_inertia
    c[C_KFAX], c[C_KFAY], c[C_KFAZ] = params.rot_friction
    c[C_G], c[C_FMAX] = params.gravity, params.max_rotor_thrust
    c[C_ROT_FRICTION] = float(aero.rot_friction)
    c[C_GYRO] = float(aero.gyroscopic)
    c[C_TRIM_ATTITUDE] = float(trim == "attitude")
    if formation is not None:
        c[C_FMODE] = 0.0 if formation.mode == "potential" else 1.0
        c[C_RADIUS], c[C_D] = formation.radius, formation.neighbour_distance
        c[C_KATT], c[C_KREP], c[C_KDAMP] = formation.k_att, formation.k_rep, formation.k_damp
    c[C_MAX_COS_TILT] = math.cos(math.radians(max_tilt_deg))
    c[C_MAX_DIST] = max_distance
    return c


@numba.njit(**_JIT)
def _wrap(a):
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@numba.njit(**_JIT)
def paper_state(qpos, qvel, x):
    """frames.mujoco_to_paper for all drones, into x (N, 12)."""
    for i in range(qpos.shape[0]):
        w, qx, qy, qz = qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6]
        n2 = w * w + qx * qx + qy * qy + qz * qz
        phi = math.atan2(2 * (qy * qz + w * qx), n2 - 2 * (qx * qx + qy * qy))
        s = 2 * (qx * qz - w * qy) / n2
        s = min(1.0, max(-1.0, s))
        theta = -math.asin(s)
        psi = math.atan2(2 * (qx * qy + w * qz), n2 - 2 * (qy * qy + qz * qz))
        p, q, r = qvel[i, 3], qvel[i, 4], qvel[i, 5]
        sf, cf = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        tt = math.tan(theta)
        sw = q * sf + r * cf
        x[i, 0] = phi
        x[i, 1] = p + sw * tt
        x[i, 2] = theta
        x[i, 3] = q * cf - r * sf
        x[i, 4] = psi
        x[i, 5] = sw / ct
        x[i, 6] = qpos[i, 0]
        x[i, 7] = qvel[i, 0]
        x[i, 8] = qpos[i, 1]
        x[i, 9] = qvel[i, 1]
        x[i, 10] = qpos[i, 2]
        x[i, 11] = qvel[i, 2]


@numba.njit(**_JIT)
def follower_refs(x, ref, offsets, c):
    """formation.FollowerReferences: refs of drones 1.. into ref[1:], leader's state copied."""
    n = x.shape[0]
    for i in range(1, n):
        for j in range(12):
            ref[i, j] = x[0, j]
    if c[C_FMODE] == 1.0:
        for i in range(1, n):
            for a in range(3):
                ref[i, 6 + 2 * a] = x[0, 6 + 2 * a] + offsets[i - 1, a]
        return
    R, d, katt, krep, kdamp = c[C_RADIUS], c[C_D], c[C_KATT], c[C_KREP], c[C_KDAMP]
    for i in range(1, n):
        fx = fy = fz = 0.0
        dx = x[i, 6] - x[0, 6]
        dy = x[i, 8] - x[0, 8]
        dz = x[i, 10] - x[0, 10]
        r0 = math.sqrt(dx * dx + dy * dy + dz * dz)
        if r0 > 0:
            k = -katt * (r0 - R) / r0
            fx += k * dx
            fy += k * dy
            fz += k * dz
        for j in range(1, n):
            if j == i:
                continue
            ex = x[i, 6] - x[j, 6]
            ey = x[i, 8] - x[j, 8]
            ez = x[i, 10] - x[j, 10]
            rij = math.sqrt(ex * ex + ey * ey + ez * ez)
            if rij < d and rij > 0:
                k = -krep * (rij - d) / rij
                fx += k * ex
                fy += k * ey
                fz += k * ez
        if kdamp != 0.0:
            fx += kdamp * (x[0, 7] - x[i, 7])
            fy += kdamp * (x[0, 9] - x[i, 9])
            fz += kdamp * (x[0, 11] - x[i, 11])
        ref[i, 6] = x[i, 6] + fx
        ref[i, 8] = x[i, 8] + fy
        ref[i, 10] = x[i, 10] + fz


@numba.njit(**_JIT)
def aero_world_torque(qpos, qvel, rotor_speed, c, xfrc):
    """dynamics.aero_body_torque rotated to the world frame, into xfrc[:, 3:6]."""
    for i in range(qpos.shape[0]):
        p, q, r = qvel[i, 3], qvel[i, 4], qvel[i, 5]
        tx = ty = tz = 0.0
        if c[C_ROT_FRICTION] != 0.0:
            tx -= c[C_KFAX] * p * abs(p)
            ty -= c[C_KFAY] * q * abs(q)
            tz -= c[C_KFAZ] * r * abs(r)
        if c[C_GYRO] != 0.0:
            jo = c[C_JR] * (rotor_speed[i, 0] - rotor_speed[i, 1] + rotor_speed[i, 2]
                            - rotor_speed[i, 3])
            tx -= jo * q
            ty += jo * p
        xfrc[i, 3], xfrc[i, 4], xfrc[i, 5] = _rotate(qpos, i, tx, ty, tz)


@numba.njit(**_JIT)
def _rotate(qpos, i, vx, vy, vz):
    """R(q_i) (vx, vy, vz), with R from the (normalized) quaternion in qpos[i, 3:7]."""
    w, x, y, z = qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6]
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
    return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
            2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
            2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz)


@numba.njit(**_JIT)
def rotor_world_wrench(qpos, thrust, c, xfrc):
    """dynamics.rotor_body_wrench rotated to the world frame, *added* to xfrc (N, 6)."""
    l, db = c[C_ARM], c[C_DB]
    for i in range(qpos.shape[0]):
        f1, f2, f3, f4 = thrust[i, 0], thrust[i, 1], thrust[i, 2], thrust[i, 3]
        fx, fy, fz = _rotate(qpos, i, 0.0, 0.0, f1 + f2 + f3 + f4)
        tx, ty, tz = _rotate(qpos, i, l * (f4 - f2), l * (f3 - f1), db * (f1 - f2 + f3 - f4))
        xfrc[i, 0] += fx
        xfrc[i, 1] += fy
        xfrc[i, 2] += fz
        xfrc[i, 3] += tx
        xfrc[i, 4] += ty
        xfrc[i, 5] += tz


@numba.njit(**_JIT)
def memberships(x, centres, inv_sigma, mu):
    """fuzzy.memberships for all drones: mu (N, r) from states x (N, 12), log-space softmax.
    Works in place in ``mu`` (no allocation)."""
    n, r = x.shape[0], centres.shape[0]
    for i in range(n):
        w = mu[i]
        top = -1e300
        for m in range(r):
            e0 = (x[i, 0] - centres[m, 0]) * inv_sigma[0]
            e1 = (x[i, 2] - centres[m, 1]) * inv_sigma[1]
            e2 = _wrap(x[i, 4] - centres[m, 2]) * inv_sigma[2]
            w[m] = -0.5 * (e0 * e0 + e1 * e1 + e2 * e2)
            if w[m] > top:
                top = w[m]
        total = 0.0
        for m in range(r):
            w[m] = math.exp(w[m] - top)
            total += w[m]
        for m in range(r):
            w[m] /= total


@numba.njit(**_JIT)
def pdc(x, ref, mu, K, u_op, c, u, thrust_ff):
    """control.PDCController.command for all drones: u (N, 4) (no allocation).
    ``thrust_ff`` (N) is m times the reference's vertical acceleration."""
    n, r = x.shape[0], K.shape[0]
    attitude_trim = c[C_TRIM_ATTITUDE] != 0.0
    for i in range(n):
        yaw_err = _wrap(x[i, 4] - ref[i, 4])
        for a in range(4):
            acc = 0.0
            for m in range(r):
                fb = K[m, a, 4] * yaw_err
                for j in range(12):
                    if j != 4:
                        fb += K[m, a, j] * (x[i, j] - ref[i, j])
                if attitude_trim:
                    acc -= mu[i, m] * fb
                else:
                    acc += mu[i, m] * (u_op[m, a] - fb)
            u[i, a] = acc
        tilt = math.cos(x[i, 0]) * math.cos(x[i, 2])
        if attitude_trim:
            u[i, 0] += c[C_MASS] * c[C_G] / tilt
        u[i, 0] += thrust_ff / tilt


@numba.njit(**_JIT)
def mix(u, input_to_thrust, c, thrust, ctrl, rotor_speed, saturated):
    """mixer.Mixer.mix for all drones: exact inverse of Eq. (3), then reported saturation."""
    fmax, b = c[C_FMAX], c[C_B]
    for i in range(u.shape[0]):
        for m in range(4):
            f = 0.0
            for a in range(4):
                f += input_to_thrust[m, a] * u[i, a]
            saturated[i, m] = f < 0.0 or f > fmax
            if f < 0.0:
                f = 0.0
            elif f > fmax:
                f = fmax
            thrust[i, m] = f
            ctrl[i, m] = f
            rotor_speed[i, m] = math.sqrt(f / b)


@numba.njit(**_JIT)
def check_state(x, c):
    """(status, drone) of the divergence checks on states x (N, 12)."""
    for i in range(x.shape[0]):
        for j in range(12):
            if not math.isfinite(x[i, j]):
                return NONFINITE, i
        if math.cos(x[i, 0]) * math.cos(x[i, 2]) < c[C_MAX_COS_TILT]:
            return TILTED, i
        if (abs(x[i, 6]) > c[C_MAX_DIST] or abs(x[i, 8]) > c[C_MAX_DIST]
                or abs(x[i, 10]) > c[C_MAX_DIST]):
            return RUNAWAY, i
    return OK, -1


@numba.njit(**_JIT)
def control_step(k, qpos, qvel, leader_refs, thrust_ff, K, u_op, centres, inv_sigma, offsets,
                 input_to_thrust, c, ctrl, xfrc, x_log, q_log, ref_log, u_log, f_log, w_log,
                 sat_log, mu_log):
    """Control update ``k`` for all drones, logged in row k; outputs written in place.

    Parameters
    ----------
    k : int, control update index (row of every log, and of ``leader_refs``).
    qpos (N, 7), qvel (N, 6) : MuJoCo free-joint state (views into MjData).
    leader_refs (T, 12) : the leader's reference at every control update.
    thrust_ff (T,) N : m times the leader reference's vertical acceleration (0 when off).
    K (r, 4, 12), u_op (r, 4) : PDC gains and rule trims.
    centres (r, 3) rad, inv_sigma (3,) 1/rad : the rule base.
    offsets (n, 3) m : offsets-mode follower offsets.
    input_to_thrust (4, 4) : inverse of Eq. (3) in thrust form.
    c : packed constants.
    ctrl (N, 4) : receives the rotor thrusts, N (a view of ``data.ctrl``, or scratch).
    xfrc (N, 6) : receives the aero torques in its last three columns (world frame): the
        plant's ``aero_buffer``.
    x_log, ref_log (T, N, 12), q_log (T, N, 7), u_log, f_log, w_log (T, N, 4),
    sat_log (T, N, 4) bool, mu_log (T, N, r) : the run's log.

    Returns
    -------
    (status, drone): OK, NONFINITE, TILTED or RUNAWAY, and the offending drone (-1 if OK).
    On a status other than OK only ``x_log[k]`` and ``q_log[k]`` are written.
    """
    n = qpos.shape[0]
    x = x_log[k]
    for i in range(n):
        for j in range(7):
            q_log[k, i, j] = qpos[i, j]
    paper_state(qpos, qvel, x)
    status, drone = check_state(x, c)
    if status != OK:
        return status, drone
    ref = ref_log[k]
    for j in range(12):
        ref[0, j] = leader_refs[k, j]
    follower_refs(x, ref, offsets, c)
    memberships(x, centres, inv_sigma, mu_log[k])
    pdc(x, ref, mu_log[k], K, u_op, c, u_log[k], thrust_ff[k])
    mix(u_log[k], input_to_thrust, c, f_log[k], ctrl, w_log[k], sat_log[k])
    aero_world_torque(qpos, qvel, w_log[k], c, xfrc)
    return OK, -1
