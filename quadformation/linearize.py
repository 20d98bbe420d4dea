"""Taylor linearization of the corrected Eq. (2) around operating points (Eq. 6-10).

x_dot ~= A_i x + B_i u + d_i,   d_i = f(x_i, u_i) - A_i x_i - B_i u_i   (Eq. 7-8)

A_i and B_i are the true Jacobians of :func:`quadformation.dynamics.paper_f` (checked
against finite differences in the tests); where they differ from the printed Eq. (9)-(10)
docs/model.md says why (quadratic friction: -2 K |rate| / I; b3 = 1/I_z; b4-b6 use 1/m;
the gyroscopic term's dependence on u through Omega_r).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.dynamics import paper_f, rotor_speeds_of_inputs
from quadformation.frames import (DPHI, DPSI, DTHETA, DX, DY, DZ, NU, NX, PHI, PSI, THETA, X,
                                  Y, Z)
from quadformation.mixer import ROTOR_YAW_SIGNS, Mixer
from quadformation.config.vehicle import QuadrotorParams


def trim_input(euler: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Operating input u_i (..., 4): thrust m g / (cos phi cos theta) holding altitude, no torque.

    Parameters
    ----------
    euler : (..., 3) rad, (phi, theta, psi) of the operating points.
    """
    e = np.asarray(euler, dtype=float)
    u = np.zeros(e.shape[:-1] + (NU,))
    u[..., 0] = params.hover_thrust / (np.cos(e[..., 0]) * np.cos(e[..., 1]))
    return u


def operating_state(euler: np.ndarray) -> np.ndarray:
    """Operating states x_i (..., 12): the given angles, zero rates, position and velocity."""
    e = np.asarray(euler, dtype=float)
    x = np.zeros(e.shape[:-1] + (NX,))
    x[..., PHI], x[..., THETA], x[..., PSI] = e[..., 0], e[..., 1], e[..., 2]
    return x


def jacobians(x: np.ndarray, u: np.ndarray, params: QuadrotorParams
              ) -> tuple[np.ndarray, np.ndarray]:
    """Analytic A = df/dx (..., 12, 12) and B = df/du (..., 12, 4) of the corrected Eq. (2)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    p = params
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    A = np.zeros(lead + (NX, NX))
    B = np.zeros(lead + (NX, NU))
    f, t, s = x[..., PHI], x[..., THETA], x[..., PSI]
    df, dt, ds = x[..., DPHI], x[..., DTHETA], x[..., DPSI]
    sf, cf, st, ct, ss, cs = np.sin(f), np.cos(f), np.sin(t), np.cos(t), np.sin(s), np.cos(s)
    u1 = u[..., 0]
    m, l = p.mass, p.arm_length
    w = rotor_speeds_of_inputs(u, p)
    om_r = w[..., 0] - w[..., 1] + w[..., 2] - w[..., 3]
    # dOmega_r/du = sum_i s_i / (2 b w_i) * d f_i / du   (f = M^-1 u)
    with np.errstate(divide="ignore"):
        dw_df = np.where(w > 0, 1.0 / (2.0 * p.thrust_coeff * np.where(w > 0, w, 1.0)), 0.0)
    dom_du = np.einsum("...i,ij->...j", ROTOR_YAW_SIGNS * dw_df, Mixer(p).input_to_thrust)

    a2 = (p.Iy - p.Iz) / p.Ix
    a4 = (p.Iz - p.Ix) / p.Iy
    a7 = (p.Ix - p.Iy) / p.Iz
    for i, j in ((PHI, DPHI), (THETA, DTHETA), (PSI, DPSI), (X, DX), (Y, DY), (Z, DZ)):
        A[..., i, j] = 1.0
    # roll
    A[..., DPHI, DPHI] = -2.0 * p.Kfax * np.abs(df) / p.Ix
    A[..., DPHI, DTHETA] = a2 * ds - p.rotor_inertia / p.Ix * om_r
    A[..., DPHI, DPSI] = a2 * dt
    B[..., DPHI, :] = -p.rotor_inertia / p.Ix * dt[..., None] * dom_du
    B[..., DPHI, 1] += l / p.Ix
    # pitch
    A[..., DTHETA, DPHI] = a4 * ds + p.rotor_inertia / p.Iy * om_r
    A[..., DTHETA, DTHETA] = -2.0 * p.Kfay * np.abs(dt) / p.Iy
    A[..., DTHETA, DPSI] = a4 * df
    B[..., DTHETA, :] = p.rotor_inertia / p.Iy * df[..., None] * dom_du
    B[..., DTHETA, 2] += l / p.Iy
    # yaw
    A[..., DPSI, DPHI] = a7 * dt
    A[..., DPSI, DTHETA] = a7 * df
    A[..., DPSI, DPSI] = -2.0 * p.Kfaz * np.abs(ds) / p.Iz
    B[..., DPSI, 3] = 1.0 / p.Iz
    # translation (a9..a19, b4..b6 with 1/m)
    A[..., DX, PHI] = (-sf * st * cs + cf * ss) * u1 / m
    A[..., DX, THETA] = (cf * ct * cs) * u1 / m
    A[..., DX, PSI] = (-cf * st * ss + sf * cs) * u1 / m
    A[..., DX, DX] = -p.Kftx / m
    A[..., DY, PHI] = (-sf * st * ss - cf * cs) * u1 / m
    A[..., DY, THETA] = (cf * ct * ss) * u1 / m
    A[..., DY, PSI] = (cf * st * cs + sf * ss) * u1 / m
    A[..., DY, DY] = -p.Kfty / m
    A[..., DZ, PHI] = (-sf * ct) * u1 / m
    A[..., DZ, THETA] = (-cf * st) * u1 / m
    A[..., DZ, DZ] = -p.Kftz / m
    B[..., DX, 0] = (cf * st * cs + sf * ss) / m
    B[..., DY, 0] = (cf * st * ss - sf * cs) / m
    B[..., DZ, 0] = (cf * ct) / m
    return A, B


@dataclass(frozen=True)
class LocalModels:
    """The r local affine models x_dot = A_i x + B_i u + d_i (Eq. 7).

    Attributes
    ----------
    x_op : (r, 12) operating states x_i.
    u_op : (r, 4) operating inputs u_i.
    A : (r, 12, 12), B : (r, 12, 4), d : (r, 12), f_op : (r, 12) = f(x_i, u_i).
    """

    x_op: np.ndarray
    u_op: np.ndarray
    A: np.ndarray
    B: np.ndarray
    d: np.ndarray
    f_op: np.ndarray


def linearize(euler_op: np.ndarray, params: QuadrotorParams) -> LocalModels:
    """Local models at operating attitudes (r, 3) rad (phi, theta, psi), with the trim input."""
    x_op = operating_state(euler_op)
    u_op = trim_input(euler_op, params)
    A, B = jacobians(x_op, u_op, params)
    f_op = paper_f(x_op, u_op, params)
    d = f_op - np.einsum("rij,rj->ri", A, x_op) - np.einsum("rij,rj->ri", B, u_op)
    return LocalModels(x_op=x_op, u_op=u_op, A=A, B=B, d=d, f_op=f_op)
