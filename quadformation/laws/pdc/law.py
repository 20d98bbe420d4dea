"""Parallel distributed compensation with one LQR gain per local model (Eq. 17-24).

Reading of Eq. (18) taken here (docs/model.md, errata): the printed u = r - sum mu_i K_i x
adds a 12-state reference to a 4-input command. Each rule instead regulates the tracking
error around its own trim::

    u = sum_i mu_i(xi) [u_i - K_i (x - x_ref)]          (trim="rules", the paper's form)
    u = u_att(phi, theta) - sum_i mu_i(xi) K_i (x - x_ref)   (trim="attitude")

with u_att = (m g / (cos phi cos theta), 0, 0, 0) the exact altitude-holding thrust at the
drone's current attitude. x_ref is a full state (position *and* velocity), so a moving
reference is tracked without lag; the yaw error is wrapped to (-pi, pi].

The law is written once, per drone (:func:`pdc_update`), compiled for the closed loop and
run un-compiled as the reference (:mod:`quadformation.jit`). ``control.law = "lqr"`` is
the same law with a single rule at hover: one LQR with the same Q and R, the baseline the
multi-model design is meant to beat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quadformation import riccati
from quadformation.errors import ParameterError
from quadformation.frames import wrap
from quadformation.fuzzy import RuleBase, TSModel, membership_of
from quadformation.jit import kernel
from quadformation.config.sections import TRIMS
from quadformation.laws.base import CompiledLaw, ControlOutput, command
from quadformation.laws.pdc.weights import WEIGHT_MAX, LqrWeights  # noqa: F401



@dataclass(frozen=True)
class Gains:
    """One LQR design per rule (Eq. 24).

    Attributes
    ----------
    K : (r, 4, 12) state-feedback gains.
    P : (r, 12, 12) Riccati solutions.
    closed_loop_eigs : (r, 12) eigenvalues of A_i - B_i K_i.
    Q : (12, 12), R : (4, 4) the weights used.
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_eigs: np.ndarray
    Q: np.ndarray
    R: np.ndarray

    @property
    def max_real_eig(self) -> float:
        return float(self.closed_loop_eigs.real.max())


def design_lqr(model: TSModel, weights: LqrWeights = LqrWeights()) -> Gains:
    """K_i = R^-1 B_i^T P_i with P_i from the Riccati equation of (A_i, B_i).

    Each rule's design is :func:`quadformation.riccati.lqr`: Laub's Schur method, checked,
    falling back to python-control's solver where the check fails; memoized within the
    process by the exact A_i, B_i, Q, R, so samples that share the controller's model
    share its gains. The returned arrays are the caller's own.
    """
    Q, R = weights.Q, weights.R
    Ks, Ps, eigs = [], [], []
    for i, (A, B) in enumerate(zip(model.local.A, model.local.B)):
        try:
            sol = riccati.lqr(A, B, Q, R)
            K, P, E = sol.K, sol.P, sol.closed_loop_eigs
        except Exception as exc:  # noqa: BLE001 - python-control raises several kinds
            raise ParameterError(f"LQR design failed for rule {i} (operating point "
                                 f"{np.rad2deg(model.rules.centres[i]).round(1).tolist()} deg): "
                                 f"{exc}; check the [lqr] weights") from None
        E = np.asarray(E)
        if E.real.max() > -1e-6:
            raise ParameterError(
                f"the [lqr] weights leave rule {i} (operating point "
                f"{np.rad2deg(model.rules.centres[i]).round(1).tolist()} deg) without a "
                f"stable closed loop (max Re eig {E.real.max():.2e} 1/s): every position, "
                "velocity and angle weight must be > 0 for LQR to regulate that state")
        Ks.append(np.asarray(K)); Ps.append(np.asarray(P)); eigs.append(E)
    return Gains(K=np.array(Ks), P=np.array(Ps), closed_loop_eigs=np.array(eigs), Q=Q, R=R)


def blended_hover_max_eig(model: TSModel, gains: Gains, yaw: float) -> float:
    """Largest real part (1/s) of the PDC loop linearized at level hover with heading ``yaw``.

    A and B are the Jacobians at (0, 0, yaw); the gain is the memberships' blend
    sum mu_i(0, 0, yaw) K_i that the PDC applies there. Negative: the blended loop is
    locally stable at that heading. The paper's rule base has yaw rules at 0 and +-60 deg
    only; beyond about +-100 deg the +-60 deg rules' gains, which assume their own heading,
    dominate and the blend goes unstable (docs/control.md).
    """
    from quadformation.linearize import jacobians, operating_state, trim_input

    e = np.array([0.0, 0.0, yaw])
    A, B = jacobians(operating_state(e), trim_input(e, model.params), model.params)
    mu = model.weights(operating_state(e))
    K = np.einsum("r,rij->ij", mu, gains.K)
    return float(np.linalg.eigvals(A - B @ K).real.max())


class PDCParams(NamedTuple):
    """Constants of the PDC law (compiled as a typed tuple)."""

    K: np.ndarray  #: (r, 4, 12) LQR gain of each rule
    u_op: np.ndarray  #: (r, 4) each rule's trim input (u1 N, u2 N, u3 N, u4 N m)
    centres: np.ndarray  #: (r, 3) rad, rule operating points (phi, theta, psi)
    inv_sigma: np.ndarray  #: (3,) 1/rad, inverse membership widths
    hover_thrust: float  #: N, m g of the controller's model
    attitude_trim: bool  #: True: trim "attitude"; False: the rules' blended trims


@kernel
def pdc_update(p, state, x, ref, thrust_ff, u, mu):
    """The PDC law (Eq. 18 as read above) for one drone: commands u (4,) and activations
    mu (r,), written in place.

    Parameters
    ----------
    p : PDCParams.
    state : (0,) the law keeps no state between updates.
    x : (12,) the (measured) paper state.  ref : (12,) full-state reference.
    thrust_ff : N, m times the reference's vertical acceleration: added to u1 and divided,
        like the trim, by cos phi cos theta.
    """
    membership_of(x[0], x[2], x[4], p.centres, p.inv_sigma, mu)
    K, r = p.K, p.K.shape[0]
    yaw_err = wrap(x[4] - ref[4])
    u0 = u1 = u2 = u3 = 0.0
    for m in range(r):
        # rule m's feedback K_m (x - ref) for the four commands at once: four independent
        # sums (each in the order of the state), so the processor overlaps them
        f0, f1, f2, f3 = (K[m, 0, 4] * yaw_err, K[m, 1, 4] * yaw_err, K[m, 2, 4] * yaw_err,
                          K[m, 3, 4] * yaw_err)
        for j in range(12):
            if j != 4:
                e = x[j] - ref[j]
                f0 += K[m, 0, j] * e
                f1 += K[m, 1, j] * e
                f2 += K[m, 2, j] * e
                f3 += K[m, 3, j] * e
        if p.attitude_trim:
            u0 -= mu[m] * f0
            u1 -= mu[m] * f1
            u2 -= mu[m] * f2
            u3 -= mu[m] * f3
        else:
            u0 += mu[m] * (p.u_op[m, 0] - f0)
            u1 += mu[m] * (p.u_op[m, 1] - f1)
            u2 += mu[m] * (p.u_op[m, 2] - f2)
            u3 += mu[m] * (p.u_op[m, 3] - f3)
    u[0], u[1], u[2], u[3] = u0, u1, u2, u3
    tilt = math.cos(x[0]) * math.cos(x[2])
    if p.attitude_trim:
        u[0] += p.hover_thrust / tilt
    u[0] += thrust_ff / tilt


class PDCController:
    """The PDC law for a batch of drones, all gains precomputed (a :class:`Controller`).

    Parameters
    ----------
    model : TSModel (rule base, local models, parameters).
    gains : Gains from :func:`design_lqr`.
    trim : "rules" (blend the rules' trims u_i, the paper's form) or "attitude" (exact
        altitude-holding thrust at the current attitude; removes the ~1 cm altitude bias).
    name : what the law is called in logs ("pdc"; "lqr" for the one-rule baseline).
    """

    def __init__(self, model: TSModel, gains: Gains, *, trim: str = "attitude",
                 name: str = "pdc"):
        if trim not in TRIMS:
            raise ParameterError(f"control.trim must be one of {TRIMS}, got {trim!r}")
        self.model = model
        self.gains = gains
        self.trim = trim
        self.name = name
        rules = model.rules
        self._law = CompiledLaw(
            name=name, update=pdc_update,
            params=PDCParams(K=np.ascontiguousarray(gains.K, dtype=float),
                             u_op=np.ascontiguousarray(model.local.u_op, dtype=float),
                             centres=np.ascontiguousarray(rules.centres, dtype=float),
                             inv_sigma=rules.inv_sigma,
                             hover_thrust=float(model.params.hover_thrust),
                             attitude_trim=trim == "attitude"),
            state_size=0, log_name="mu", log_size=rules.size)

    def law(self) -> CompiledLaw:
        return self._law

    def command(self, x: np.ndarray, x_ref: np.ndarray, *, thrust_ff: float = 0.0
                ) -> ControlOutput:
        """PDC commands for states x (N, 12) tracking full-state references x_ref (N, 12).

        ``thrust_ff`` (N) is m times the reference's vertical acceleration: added to u1,
        divided by cos phi cos theta, so a climbing reference is tracked without lag.
        The output's ``log`` (also ``mu``) holds the rule activations (N, r).
        """
        return command(self, x, x_ref, thrust_ff=thrust_ff)


def hover_rule_base(rules: RuleBase) -> RuleBase:
    """One rule at level hover, heading 0 (the single-LQR baseline), same widths."""
    return RuleBase(centres=np.zeros((1, 3)), sigmas=rules.sigmas, name="hover")
