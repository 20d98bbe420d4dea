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
    K : (r, 4, n) state-feedback gains; n = 12, or 15 for the LQI (the last three columns
        on the integrals of x, y, z).
    P : (r, n, n) Riccati solutions.
    closed_loop_eigs : (r, n) eigenvalues of A_i - B_i K_i (of the augmented model for n = 15).
    Q : (n, n), R : (4, 4) the weights used.
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_eigs: np.ndarray
    Q: np.ndarray
    R: np.ndarray

    @property
    def max_real_eig(self) -> float:
        return float(self.closed_loop_eigs.real.max())


#: Position entries (x, y, z) of the paper state: what the LQI integrates.
POS_ENTRIES = (6, 8, 10)
#: States of the LQI's augmented model: the 12 of Eq. (5), then the integrals of x, y, z.
N_AUG = 15


def augment(A: np.ndarray, B: np.ndarray, C: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """The model with position-error integrators, s_dot = C (x - x_ref).

    Parameters
    ----------
    A : (..., 12, 12), B : (..., 12, 4).
    C : (3, 12) what is integrated; default the positions x, y, z.

    Returns
    -------
    A_aug (..., 15, 15) = [[A, 0], [C, 0]], B_aug (..., 15, 4) = [[B], [0]].
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if C is None:
        C = np.zeros((3, 12))
        C[range(3), POS_ENTRIES] = 1.0
    Aa = np.zeros(A.shape[:-2] + (N_AUG, N_AUG))
    Aa[..., :12, :12] = A
    Aa[..., 12:, :12] = C
    Ba = np.zeros(B.shape[:-2] + (N_AUG, B.shape[-1]))
    Ba[..., :12, :] = B
    return Aa, Ba


def design_lqr(model: TSModel, weights: LqrWeights = LqrWeights(), *,
               integral: bool = False) -> Gains:
    """K_i = R^-1 B_i^T P_i with P_i from the Riccati equation of (A_i, B_i).

    Each rule's design is :func:`quadformation.riccati.lqr`: Laub's Schur method, checked,
    falling back to python-control's solver where the check fails; memoized within the
    process by the exact A_i, B_i, Q, R, so samples that share the controller's model
    share its gains. The returned arrays are the caller's own.

    ``integral``: the LQI, each rule designed on its model augmented with the position-
    error integrals (:func:`augment`), Q = diag(Q, Q_int); K_i is then (4, 15), its last
    three columns the gains on the integrals.
    """
    Q, R = weights.Q, weights.R
    local_A, local_B = model.local.A, model.local.B
    if integral:
        Qa = np.zeros((N_AUG, N_AUG))
        Qa[:12, :12], Qa[12:, 12:] = Q, weights.Q_int
        Q = Qa
        local_A, local_B = augment(local_A, local_B)
    Ks, Ps, eigs = [], [], []
    for i, (A, B) in enumerate(zip(local_A, local_B)):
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


def heading_transform(yaw: float) -> np.ndarray:
    """(12, 12) the map from world-frame errors to errors in the heading frame ``yaw`` (rad):
    the horizontal position (x, y) and velocity pairs rotated by -yaw, the rest unchanged."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(12)
    for jx, jy in ((6, 8), (7, 9)):
        T[jx, jx], T[jx, jy], T[jy, jx], T[jy, jy] = c, s, -s, c
    return T


def hover_closed_loop(model: TSModel, gains: Gains, yaw: float, *,
                      heading: bool = False) -> np.ndarray:
    """The PDC loop linearized at level hover with heading ``yaw`` (rad): (n, n), n = 12
    (15 with integral action: the augmented loop, integrals of the gains' own frame).

    A and B are the Jacobians at (0, 0, yaw); the gain is the memberships' blend
    sum mu_i(0, 0, yaw) K_i that the PDC applies there, acting on errors rotated into the
    heading frame when ``heading`` (:func:`heading_transform`).
    """
    from quadformation.linearize import jacobians, operating_state, trim_input

    e = np.array([0.0, 0.0, yaw])
    A, B = jacobians(operating_state(e), trim_input(e, model.params), model.params)
    mu = model.weights(operating_state(e))
    K = np.einsum("r,rij->ij", mu, gains.K)
    T = heading_transform(yaw) if heading else np.eye(12)
    if K.shape[1] == N_AUG:
        S = np.zeros((3, 12))
        S[range(3), POS_ENTRIES] = 1.0
        A, B = augment(A, B, S @ T)
        K = np.hstack([K[:, :12] @ T, K[:, 12:]])
    else:
        K = K @ T
    return A - B @ K


def blended_hover_max_eig(model: TSModel, gains: Gains, yaw: float, *,
                          heading: bool = False) -> float:
    """Largest real part (1/s) of :func:`hover_closed_loop`. Negative: the blended loop is
    locally stable at that heading. The paper's rule base has yaw rules at 0 and +-60 deg
    only; beyond about +-100 deg the +-60 deg rules' gains, which assume their own heading,
    dominate and the blend goes unstable (docs/control.md); a world-frame single LQR is
    unstable beyond about +-40 deg, the heading-frame one at none.
    """
    return float(np.linalg.eigvals(hover_closed_loop(model, gains, yaw, heading=heading)
                                   ).real.max())


class PDCParams(NamedTuple):
    """Constants of the PDC law (compiled as a typed tuple)."""

    K: np.ndarray  #: (r, 12, 4) LQR gain of each rule, state-major: K[m, j] holds the four
    #: commands' gains on state j side by side (Gains.K[m, :, j]), so the four sums of the
    #: feedback read one contiguous row per state and compile to vector operations
    u_op: np.ndarray  #: (r, 4) each rule's trim input (u1 N, u2 N, u3 N, u4 N m)
    centres: np.ndarray  #: (r, 3) rad, rule operating points (phi, theta, psi)
    inv_sigma: np.ndarray  #: (3,) 1/rad, inverse membership widths
    hover_thrust: float  #: N, m g of the controller's model
    attitude_trim: bool  #: True: trim "attitude"; False: the rules' blended trims
    K_int: np.ndarray  #: (r, 3, 4) each rule's gains on the integrals of x, y, z, state-major
    #: like K: K_int[m, a] the four commands' gains on integral a (zeros: off)
    integral: bool  #: integrate the position errors (state: the three integrals, m s)
    heading: bool  #: rotate horizontal position and velocity errors into the reference's heading
    dt: float  #: s, control period (the integrators' step)
    int_limit: np.ndarray  #: (3,) m s, anti-windup clamps of the integrals


@kernel
def pdc_update(p, state, x, ref, thrust_ff, u, mu):
    """The PDC law (Eq. 18 as read above) for one drone: commands u (4,) and activations
    mu (r,), written in place.

    Parameters
    ----------
    p : PDCParams.
    state : (3,) with ``p.integral`` the integrals of the x, y, z errors (m s); (0,) else.
    x : (12,) the (measured) paper state.  ref : (12,) full-state reference.
    thrust_ff : N, m times the reference's vertical acceleration: added to u1 and divided,
        like the trim, by cos phi cos theta.

    The error e = x - ref (yaw wrapped) has its horizontal position and velocity pairs
    rotated by -psi_ref with ``p.heading``; with ``p.integral`` the feedback adds
    sum mu_m K_int,m s, and the integrals then take a forward-Euler step clamped to
    +-int_limit (anti-windup). With neither, the law is the paper's PDC: every sum in the
    state's order, as it always was.
    """
    membership_of(x[0], x[2], x[4], p.centres, p.inv_sigma, mu)
    K, r = p.K, p.K.shape[0]
    yaw_err = wrap(x[4] - ref[4])
    # horizontal errors (positions 6, 8; velocities 7, 9), in the heading frame if asked
    ex, ey, evx, evy = x[6] - ref[6], x[8] - ref[8], x[7] - ref[7], x[9] - ref[9]
    if p.heading:
        c, s = math.cos(ref[4]), math.sin(ref[4])
        ex, ey = c * ex + s * ey, -s * ex + c * ey
        evx, evy = c * evx + s * evy, -s * evx + c * evy
    u0 = u1 = u2 = u3 = 0.0
    for m in range(r):
        # rule m's feedback K_m e for the four commands at once: four independent sums
        # (each in the order of the state), so the processor overlaps them
        f0, f1, f2, f3 = (K[m, 4, 0] * yaw_err, K[m, 4, 1] * yaw_err, K[m, 4, 2] * yaw_err,
                          K[m, 4, 3] * yaw_err)
        for j in range(12):
            if j != 4:
                if p.heading and 6 <= j <= 9:  # loop-invariant test: off, the paper's loop
                    e = ex if j == 6 else (evx if j == 7 else (ey if j == 8 else evy))
                else:
                    e = x[j] - ref[j]
                f0 += K[m, j, 0] * e
                f1 += K[m, j, 1] * e
                f2 += K[m, j, 2] * e
                f3 += K[m, j, 3] * e
        if p.integral:
            for a in range(3):
                f0 += p.K_int[m, a, 0] * state[a]
                f1 += p.K_int[m, a, 1] * state[a]
                f2 += p.K_int[m, a, 2] * state[a]
                f3 += p.K_int[m, a, 3] * state[a]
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
    if p.integral:
        for a, ea in ((0, ex), (1, ey), (2, x[10] - ref[10])):
            v = state[a] + p.dt * ea
            state[a] = min(max(v, -p.int_limit[a]), p.int_limit[a])


class PDCController:
    """The PDC law for a batch of drones, all gains precomputed (a :class:`Controller`).

    Parameters
    ----------
    model : TSModel (rule base, local models, parameters).
    gains : Gains from :func:`design_lqr`.
    trim : "rules" (blend the rules' trims u_i, the paper's form) or "attitude" (exact
        altitude-holding thrust at the current attitude; removes the ~1 cm altitude bias).
    name : what the law is called in logs ("pdc"; "lqr" for the one-rule baseline).
    heading : act on errors in the reference's heading frame.
    dt : s, control period; int_limit : (3,) m s, the integrals' clamps (integral action,
        when ``gains.K`` is (r, 4, 15) from ``design_lqr(..., integral=True)``).
    preflight_max_eig : 1/s, what the pre-flight check found (recorded, not used).

    One kernel, :func:`pdc_update`, whichever options are on.
    """

    def __init__(self, model: TSModel, gains: Gains, *, trim: str = "attitude",
                 name: str = "pdc", heading: bool = False, dt: float = 0.004,
                 int_limit=(2.0, 2.0, 2.0), preflight_max_eig: float | None = None):
        if trim not in TRIMS:
            raise ParameterError(f"control.trim must be one of {TRIMS}, got {trim!r}")
        self.model = model
        self.gains = gains
        self.trim = trim
        self.name = name
        self.preflight_max_eig = preflight_max_eig
        rules = model.rules
        integral = gains.K.shape[2] == N_AUG
        K_int = (gains.K[:, :, 12:].transpose(0, 2, 1) if integral
                 else np.zeros((rules.size, 3, 4)))
        params = PDCParams(K=np.ascontiguousarray(gains.K[:, :, :12].transpose(0, 2, 1),
                                                  dtype=float),
                           u_op=np.ascontiguousarray(model.local.u_op, dtype=float),
                           centres=np.ascontiguousarray(rules.centres, dtype=float),
                           inv_sigma=rules.inv_sigma,
                           hover_thrust=float(model.params.hover_thrust),
                           attitude_trim=trim == "attitude",
                           K_int=np.ascontiguousarray(K_int, dtype=float),
                           integral=integral, heading=bool(heading), dt=float(dt),
                           int_limit=np.ascontiguousarray(int_limit, dtype=float))
        self._law = CompiledLaw(name=name, update=pdc_update, params=params,
                                state_size=3 if integral else 0, log_name="mu",
                                log_size=rules.size)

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
