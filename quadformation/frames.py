"""The one adapter between conventions: MuJoCo, rotation matrices and the paper's state.

Conventions
-----------
* World frame: z up, gravity along -z.
* MuJoCo free joint: ``qpos = (x, y, z, qw, qx, qy, qz)`` (quaternion scalar first),
  ``qvel = (vx, vy, vz, p, q, r)`` with the linear velocity in the world frame and the
  angular velocity in the *body* frame.
* Paper (Eq. 1): ZYX Euler angles, ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body to world.
* Paper state (Eq. 5), 12 entries: ``(phi, phi_dot, theta, theta_dot, psi, psi_dot,
  x, x_dot, y, y_dot, z, z_dot)``; the index constants below name them. Euler rates are
  ``W(phi, theta)^-1 omega_body``; they equal the body rates only at small angles.

All NumPy-facing functions are batched: leading axes are arbitrary, the last axis carries
the vector. The conversions the closed loop uses (wrap, quaternion to ZYX angles, body to
Euler rates, the paper state) are written once as per-drone kernels (:mod:`quadformation.jit`);
the batched functions run those same kernels over every row.
"""

from __future__ import annotations

import math

import numpy as np

from quadformation.jit import kernel

from quadformation.layout import (ANGLES, DPHI, DPSI, DTHETA, DX, DY, DZ,  # noqa: F401
                                  INPUT_NAMES, INPUT_UNITS, NU, NX, PHI, POS, PSI, RATES,
                                  STATE_NAMES, STATE_UNITS, THETA, VEL, X, Y, Z)


@kernel
def wrap(a):
    """Angle a (rad) wrapped to (-pi, pi]: pi - ((pi - a) mod 2 pi)."""
    d = math.pi - a
    if 0.0 <= d < 2.0 * math.pi:  # the remainder is d itself: the same bits, no fmod
        return math.pi - d
    return math.pi - (d % (2.0 * math.pi))


@kernel
def _wrap_rows(a, out):
    for i in range(a.shape[0]):
        out[i] = wrap(a[i])


def _rows(a: np.ndarray, width: int) -> np.ndarray:
    """a (..., width) as a C-contiguous float (M, width) array."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).reshape(-1, width))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi], rad (:func:`wrap` on every element)."""
    a = np.asarray(a, dtype=float)
    flat = np.ascontiguousarray(a.reshape(-1))
    out = np.empty_like(flat)
    _wrap_rows(flat, out)
    return out.reshape(a.shape) if a.ndim else float(out[0])


def quat_to_rotmat(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3), body to world, from unit quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def euler_to_rotmat(euler_zyx: np.ndarray) -> np.ndarray:
    """Paper Eq. (1), typo in R[1,1] corrected: R = Rz(psi) Ry(theta) Rx(phi).

    Parameters
    ----------
    euler_zyx : (..., 3) array, rad, ordered (phi, theta, psi).
    """
    e = np.asarray(euler_zyx, dtype=float)
    sf, st, ss = np.sin(e[..., 0]), np.sin(e[..., 1]), np.sin(e[..., 2])
    cf, ct, cs = np.cos(e[..., 0]), np.cos(e[..., 1]), np.cos(e[..., 2])
    R = np.empty(e.shape[:-1] + (3, 3))
    R[..., 0, 0] = cs * ct
    R[..., 0, 1] = sf * st * cs - ss * cf
    R[..., 0, 2] = cf * st * cs + ss * sf
    R[..., 1, 0] = ss * ct
    R[..., 1, 1] = sf * st * ss + cs * cf
    R[..., 1, 2] = cf * st * ss - sf * cs
    R[..., 2, 0] = -st
    R[..., 2, 1] = sf * ct
    R[..., 2, 2] = cf * ct
    return R


def rotmat_to_euler(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) = (phi, theta, psi), rad, from rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    phi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    theta = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    psi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([phi, theta, psi], axis=-1)


def euler_to_quat(euler_zyx: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z) of ZYX Euler angles (phi, theta, psi), rad."""
    e = np.asarray(euler_zyx, dtype=float) * 0.5
    cf, sf = np.cos(e[..., 0]), np.sin(e[..., 0])
    ct, st = np.cos(e[..., 1]), np.sin(e[..., 1])
    cs, ss = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack([
        cf * ct * cs + sf * st * ss,
        sf * ct * cs - cf * st * ss,
        cf * st * cs + sf * ct * ss,
        cf * ct * ss - sf * st * cs,
    ], axis=-1)


@kernel
def euler_of_quat(w, x, y, z):
    """ZYX angles (phi, theta, psi), rad, of a quaternion (w, x, y, z) (need not be unit)."""
    n2 = w * w + x * x + y * y + z * z
    phi = math.atan2(2.0 * (y * z + w * x), n2 - 2.0 * (x * x + y * y))
    s = min(1.0, max(-1.0, 2.0 * (x * z - w * y) / n2))
    theta = -math.asin(s)
    psi = math.atan2(2.0 * (x * y + w * z), n2 - 2.0 * (y * y + z * z))
    return phi, theta, psi


@kernel
def euler_rates_of(phi, theta, p, q, r):
    """Euler rates (phi_dot, theta_dot, psi_dot) = W(phi, theta)^-1 (p, q, r), rad/s."""
    sf, cf = math.sin(phi), math.cos(phi)
    s = q * sf + r * cf
    return p + s * math.tan(theta), q * cf - r * sf, s / math.cos(theta)


@kernel
def paper_state_of(qpos, qvel, x):
    """Paper state x (12,) (Eq. 5) of one drone's free joint qpos (7,) and qvel (6,)."""
    phi, theta, psi = euler_of_quat(qpos[3], qpos[4], qpos[5], qpos[6])
    dphi, dtheta, dpsi = euler_rates_of(phi, theta, qvel[3], qvel[4], qvel[5])
    x[0], x[1], x[2], x[3], x[4], x[5] = phi, dphi, theta, dtheta, psi, dpsi
    x[6], x[7], x[8], x[9], x[10], x[11] = qpos[0], qvel[0], qpos[1], qvel[1], qpos[2], qvel[2]


@kernel
def unit_quat(w, x, y, z):
    """The quaternion (w, x, y, z) divided by its norm, for :func:`rotate_unit`. The entries
    of (w, -x, -y, -z) so divided are those of (w, x, y, z) negated, bit for bit (the same
    squares, the same norm), so one call serves a turn and its inverse."""
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    return w / nrm, x / nrm, y / nrm, z / nrm


@kernel
def rotate_unit(w, x, y, z, vx, vy, vz):
    """R(q) v: vector (vx, vy, vz) from the body to the world frame, quaternion (w, x, y, z)
    of unit norm (:func:`unit_quat`, once per attitude however many vectors it turns).
    ``rotate_unit(w, -x, -y, -z, ...)`` is the inverse, world to body."""
    return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
            2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
            2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz)


@kernel
def _euler_rows(q, out):
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = euler_of_quat(q[i, 0], q[i, 1], q[i, 2], q[i, 3])


@kernel
def _euler_rate_rows(e, w, out):
    for i in range(e.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = euler_rates_of(e[i, 0], e[i, 1], w[i, 0], w[i, 1],
                                                         w[i, 2])


@kernel
def _paper_rows(qpos, qvel, out):
    for i in range(qpos.shape[0]):
        paper_state_of(qpos[i], qvel[i], out[i])


def quat_to_euler(quat_wxyz: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) = (phi, theta, psi), rad, of quaternions (w, x, y, z)."""
    q = np.asarray(quat_wxyz, dtype=float)
    out = np.empty((int(np.prod(q.shape[:-1])), 3))
    _euler_rows(_rows(q, 4), out)
    return out.reshape(q.shape[:-1] + (3,))


def body_rates_to_euler_rates(euler_zyx: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """Euler rates (phi_dot, theta_dot, psi_dot) = W^-1 omega_body, rad/s.

    Singular at theta = +-90 deg (gimbal lock), far outside the T-S envelope.
    """
    e, w = np.broadcast_arrays(np.asarray(euler_zyx, dtype=float),
                               np.asarray(omega_body, dtype=float))
    out = np.empty((int(np.prod(e.shape[:-1])), 3))
    _euler_rate_rows(_rows(e, 3), _rows(w, 3), out)
    return out.reshape(e.shape[:-1] + (3,))


def euler_rates_to_body_rates(euler_zyx: np.ndarray, euler_rates: np.ndarray) -> np.ndarray:
    """omega_body = W(phi, theta) (phi_dot, theta_dot, psi_dot), rad/s."""
    e = np.asarray(euler_zyx, dtype=float)
    d = np.asarray(euler_rates, dtype=float)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    return np.stack([
        d[..., 0] - st * d[..., 2],
        cf * d[..., 1] + sf * ct * d[..., 2],
        -sf * d[..., 1] + cf * ct * d[..., 2],
    ], axis=-1)


def mujoco_to_paper(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Paper state (..., 12) from free-joint ``qpos`` (..., 7) and ``qvel`` (..., 6)."""
    qpos = np.asarray(qpos, dtype=float)
    lead = qpos.shape[:-1]
    out = np.empty((int(np.prod(lead)), NX))
    _paper_rows(_rows(qpos, 7), _rows(qvel, 6), out)
    return out.reshape(lead + (NX,))


def paper_to_mujoco(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free-joint ``(qpos (..., 7), qvel (..., 6))`` from paper states (..., 12)."""
    x = np.asarray(x, dtype=float)
    euler = x[..., ANGLES]
    qpos = np.concatenate([x[..., POS], euler_to_quat(euler)], axis=-1)
    qvel = np.concatenate(
        [x[..., VEL], euler_rates_to_body_rates(euler, x[..., RATES])], axis=-1)
    return qpos, qvel
