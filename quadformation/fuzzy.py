"""The Takagi-Sugeno multi-model (Section 3.2): rule base, Gaussian memberships, T-S model.

Memberships (Eq. 13-14), decision variables xi = (phi, theta, psi) (Eq. 15)::

    w_i(xi) = prod_j exp(-(xi_j - c_ij)^2 / (2 sigma_ij^2)),   mu_i = w_i / sum_k w_k

computed in log space (a softmax), so they stay normalized and finite however far xi is
from every centre; the yaw difference is wrapped to (-pi, pi]. The per-drone kernel
:func:`membership_of` is the one implementation; :func:`memberships` runs it over a batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadformation.frames import ANGLES, PSI, wrap, wrap_angle
from quadformation.jit import kernel
from quadformation.linearize import LocalModels, linearize
from quadformation.config.vehicle import QuadrotorParams

from quadformation.config.rules import (HALF_CROSSING, RuleBase, grid_centres,  # noqa: F401
                                        paper_centres)


@kernel
def membership_of(phi, theta, psi, centres, inv_sigma, mu):
    """Normalized activations mu (r,) of one drone's (phi, theta, psi), rad (Eq. 12-14).

    centres (r, 3) rad, inv_sigma (3,) 1/rad. Log-space softmax, written in place (no
    allocation): the largest log-weight is subtracted before exponentiating.
    """
    r = centres.shape[0]
    top = -math.inf
    for m in range(r):
        e0 = (phi - centres[m, 0]) * inv_sigma[0]
        e1 = (theta - centres[m, 1]) * inv_sigma[1]
        e2 = wrap(psi - centres[m, 2]) * inv_sigma[2]
        mu[m] = -0.5 * (e0 * e0 + e1 * e1 + e2 * e2)
        if mu[m] > top:
            top = mu[m]
    total = 0.0
    for m in range(r):
        mu[m] = math.exp(mu[m] - top)
        total += mu[m]
    for m in range(r):
        mu[m] /= total


@kernel
def _membership_rows(xi, centres, inv_sigma, mu):
    for i in range(xi.shape[0]):
        membership_of(xi[i, 0], xi[i, 1], xi[i, 2], centres, inv_sigma, mu[i])


def memberships(xi: np.ndarray, rules: RuleBase) -> np.ndarray:
    """Normalized activations mu (..., r) of decision variables xi (..., 3) rad (Eq. 12-14)."""
    xi = np.asarray(xi, dtype=float)
    rows = np.ascontiguousarray(xi.reshape(-1, 3))
    mu = np.empty((len(rows), rules.size))
    _membership_rows(rows, np.ascontiguousarray(rules.centres, dtype=float),
                     rules.inv_sigma, mu)
    return mu.reshape(xi.shape[:-1] + (rules.size,))


@dataclass(frozen=True)
class TSModel:
    """The T-S fuzzy model (Eq. 11): x_dot = sum_i mu_i(xi) (A_i x + B_i u + d_i).

    Each local model is evaluated as f(x_i, u_i) + A_i (x - x_i) + B_i (u - u_i), which is
    A_i x + B_i u + d_i exactly, with the yaw difference wrapped so that a yaw of
    179 deg and -181 deg give the same derivative.
    """

    rules: RuleBase
    local: LocalModels
    params: QuadrotorParams

    @classmethod
    def build(cls, rules: RuleBase, params: QuadrotorParams) -> "TSModel":
        return cls(rules=rules, local=linearize(rules.centres, params), params=params)

    def weights(self, x: np.ndarray) -> np.ndarray:
        """mu (..., r) of states x (..., 12)."""
        return memberships(np.asarray(x)[..., ANGLES], self.rules)

    def local_derivatives(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(..., r, 12): every local model's x_dot."""
        lm = self.local
        dx = np.asarray(x, dtype=float)[..., None, :] - lm.x_op
        dx[..., PSI] = wrap_angle(dx[..., PSI])
        du = np.asarray(u, dtype=float)[..., None, :] - lm.u_op
        return (lm.f_op + np.einsum("rij,...rj->...ri", lm.A, dx)
                + np.einsum("rij,...rj->...ri", lm.B, du))

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot (..., 12) of the T-S model."""
        return np.einsum("...r,...ri->...i", self.weights(x), self.local_derivatives(x, u))
