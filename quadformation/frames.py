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

All functions are batched: leading axes are arbitrary, the last axis carries the vector.
"""

from __future__ import annotations

import numpy as np

# Paper state indices (Eq. 5).
PHI, DPHI, THETA, DTHETA, PSI, DPSI, X, DX, Y, DY, Z, DZ = range(12)
NX = 12  #: paper state dimension
NU = 4  #: paper input dimension (u1 thrust N, u2 roll force difference N,
#          u3 pitch force difference N, u4 yaw torque N m)
ANGLES = np.array([PHI, THETA, PSI])  #: indices of (phi, theta, psi)
RATES = np.array([DPHI, DTHETA, DPSI])  #: indices of the Euler rates
POS = np.array([X, Y, Z])  #: indices of the world position
VEL = np.array([DX, DY, DZ])  #: indices of the world velocity
STATE_NAMES = ("phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot",
               "x", "x_dot", "y", "y_dot", "z", "z_dot")
STATE_UNITS = ("rad", "rad/s", "rad", "rad/s", "rad", "rad/s",
               "m", "m/s", "m", "m/s", "m", "m/s")
INPUT_NAMES = ("u1", "u2", "u3", "u4")
INPUT_UNITS = ("N", "N", "N", "N m")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi], rad."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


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


def quat_to_euler(quat_wxyz: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) = (phi, theta, psi), rad, of quaternions (w, x, y, z)."""
    q = np.asarray(quat_wxyz, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    n2 = w * w + x * x + y * y + z * z
    phi = np.arctan2(2 * (y * z + w * x), n2 - 2 * (x * x + y * y))
    theta = -np.arcsin(np.clip(2 * (x * z - w * y) / n2, -1.0, 1.0))
    psi = np.arctan2(2 * (x * y + w * z), n2 - 2 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


def body_rates_to_euler_rates(euler_zyx: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """Euler rates (phi_dot, theta_dot, psi_dot) = W^-1 omega_body, rad/s.

    Singular at theta = +-90 deg (gimbal lock), far outside the T-S envelope.
    """
    e = np.asarray(euler_zyx, dtype=float)
    w = np.asarray(omega_body, dtype=float)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    ct, tt = np.cos(e[..., 1]), np.tan(e[..., 1])
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    s = q * sf + r * cf
    return np.stack([p + s * tt, q * cf - r * sf, s / ct], axis=-1)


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
    qvel = np.asarray(qvel, dtype=float)
    euler = quat_to_euler(qpos[..., 3:7])
    rates = body_rates_to_euler_rates(euler, qvel[..., 3:6])
    x = np.empty(qpos.shape[:-1] + (NX,))
    x[..., ANGLES] = euler
    x[..., RATES] = rates
    x[..., POS] = qpos[..., 0:3]
    x[..., VEL] = qvel[..., 0:3]
    return x


def paper_to_mujoco(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free-joint ``(qpos (..., 7), qvel (..., 6))`` from paper states (..., 12)."""
    x = np.asarray(x, dtype=float)
    euler = x[..., ANGLES]
    qpos = np.concatenate([x[..., POS], euler_to_quat(euler)], axis=-1)
    qvel = np.concatenate(
        [x[..., VEL], euler_rates_to_body_rates(euler, x[..., RATES])], axis=-1)
    return qpos, qvel
