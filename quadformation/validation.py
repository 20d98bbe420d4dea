"""Validation of the T-S model against the nonlinear model and MuJoCo (Section 3.3, Fig. 4).

Three models start from the same level hover and are driven by the same per-rotor
pseudo-random binary rotor speeds around w_eq (Eq. 16, :func:`prbs_rotor_speeds`):

(a) the corrected Eq. (2) model, :func:`quadformation.dynamics.paper_f`, with the PRBS
    rotor speeds in its gyroscopic term;
(b) the T-S model of Eq. (11), :class:`quadformation.fuzzy.TSModel`;
(c) the MuJoCo quadrotor, :class:`quadformation.plant.MujocoPlant`, rotor thrusts
    b w_i^2, its state read back with ``paper_state()``.

(a) and (b) are integrated with classical RK4 at ``dt`` (inputs held over a step), (c)
with MuJoCo's integrator at the same step. The open-loop quadrotor is unstable (the
attitude is a double integrator), so agreement is reported over a stated horizon,
default 2 s, per state: normalized RMSE (RMSE over the range of the nonlinear signal)
and the largest absolute error, of (b) and of (c) against (a).

This module is the computation only (arrays in, a :class:`ValidationResult` out; no files,
no matplotlib). :mod:`quadformation.validation_report` draws the Fig. 4 figure, writes
``validation.json`` and runs ``quadformation validate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.laws.pdc.law import Gains, LqrWeights, design_lqr
from quadformation.dynamics import paper_f, rk4_paper_step
from quadformation.errors import DivergenceError, ParameterError
from quadformation.frames import DZ, NX, POS, PSI, STATE_NAMES, STATE_UNITS, Z, wrap_angle
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.mixer import Mixer
from quadformation.config.vehicle import QuadrotorParams
from quadformation.plant import MujocoPlant
from quadformation.prbs import prbs_rotor_speeds
from quadformation.scene import build_scene
from quadformation.stability import PDCStabilityResult, check_design

#: Agreement bounds of the default run (horizon 2 s, dt 1 ms, seed 16, amplitude 0.005),
#: as normalized RMSE against the corrected Eq. (2); docs/control.md gives the measured
#: values (all <= 7e-3 where bounded). Not bounded, for reasons stated there:
#: * T-S z (and z_dot): the blend of the tilted rules' affine models has a spurious
#:   vertical acceleration at level hover (+0.122 m/s^2, see
#:   :func:`ts_hover_vertical_acceleration`), so the T-S model drifts up ~0.3 m in 2 s;
#: * MuJoCo psi: Eq. (2) takes Euler rates for body rates, MuJoCo is the exact rigid body;
#:   the yaw signal is tiny (range 0.02 rad), so the kinematic gap (max 0.016 rad) is a
#:   large fraction of it. Its max abs error is bounded instead.
ACCEPT_NRMSE_TS = {"phi": 0.02, "theta": 0.02, "psi": 0.02, "x": 0.02, "y": 0.02}
ACCEPT_NRMSE_MUJOCO = {"phi": 0.02, "theta": 0.02, "x": 0.02, "y": 0.02, "z": 0.02}
ACCEPT_MAX_ABS_MUJOCO_PSI = 0.05  # rad

#: A range below this (in the state's unit) counts as a constant signal: no NRMSE.
_FLAT_RANGE = 1e-12


@dataclass(frozen=True)
class StateAgreement:
    """Agreement of one state over the horizon.

    Attributes
    ----------
    name, unit : the paper state's name and unit (:data:`quadformation.frames.STATE_NAMES`).
    range : max - min of the nonlinear model's signal, in ``unit``.
    nrmse_ts, nrmse_mujoco : RMSE of the T-S / MuJoCo signal against the nonlinear one,
        divided by ``range`` (dimensionless); None if the nonlinear signal is flat.
    max_abs_ts, max_abs_mujoco : largest absolute error, in ``unit``.
    """

    name: str
    unit: str
    range: float
    nrmse_ts: float | None
    max_abs_ts: float
    nrmse_mujoco: float | None
    max_abs_mujoco: float


@dataclass(frozen=True)
class ValidationResult:
    """Everything one validation run produced.

    Attributes
    ----------
    t : (T + 1,) s, sample times from 0 to the horizon.
    rotor_speed : (T, 4) rad/s, the PRBS rotor speeds (held over each step).
    u : (T, 4) the inputs (u1 N, u2 N, u3 N, u4 N m) of those rotor speeds (Eq. 3).
    x_nonlinear, x_ts, x_mujoco : (T + 1, 12) paper states (Eq. 5) of models (a), (b), (c).
    agreement : one :class:`StateAgreement` per paper state, in state order.
    horizon_s, dt, seed, amplitude, bit_time : the run's settings (s, s, -, relative, s).
    integrator : MuJoCo's integrator for model (c).
    rule_base : the rule base's name (``RuleBase.name``).
    rule_centres : (r, 3) rad, the rules' operating attitudes (phi, theta, psi).
    stability : the PDC LMI result (:mod:`quadformation.stability`) for the rule base.
    lqr_max_real_eig : (r,) 1/s, max Re eig(A_i - B_i K_i) of each rule's LQR loop.
    """

    t: np.ndarray
    rotor_speed: np.ndarray
    u: np.ndarray
    x_nonlinear: np.ndarray
    x_ts: np.ndarray
    x_mujoco: np.ndarray
    agreement: tuple[StateAgreement, ...]
    horizon_s: float
    dt: float
    seed: int
    amplitude: float
    bit_time: float
    integrator: str
    rule_base: str
    rule_centres: np.ndarray
    stability: PDCStabilityResult
    lqr_max_real_eig: np.ndarray

    def by_name(self, name: str) -> StateAgreement:
        """The :class:`StateAgreement` of a state by name (e.g. "phi")."""
        for a in self.agreement:
            if a.name == name:
                return a
        raise KeyError(f"no state {name!r}; states are {', '.join(STATE_NAMES)}")


def _agreement(ref: np.ndarray, ts: np.ndarray, mj: np.ndarray) -> tuple[StateAgreement, ...]:
    out = []
    for k, (name, unit) in enumerate(zip(STATE_NAMES, STATE_UNITS)):
        e_ts, e_mj = ts[:, k] - ref[:, k], mj[:, k] - ref[:, k]
        if k == PSI:
            e_ts, e_mj = wrap_angle(e_ts), wrap_angle(e_mj)
        rng = float(np.ptp(ref[:, k]))
        flat = rng < _FLAT_RANGE

        def nrmse(e):
            return None if flat else float(np.sqrt(np.mean(e**2)) / rng)

        out.append(StateAgreement(name=name, unit=unit, range=rng, nrmse_ts=nrmse(e_ts),
                                  max_abs_ts=float(np.abs(e_ts).max()),
                                  nrmse_mujoco=nrmse(e_mj),
                                  max_abs_mujoco=float(np.abs(e_mj).max())))
    return tuple(out)


def simulate_prbs(params: QuadrotorParams, model: TSModel, rotor_speed: np.ndarray, *,
                  dt: float, start_pos: tuple[float, float, float] = (0.0, 0.0, 2.0),
                  integrator: str = "rk4", progress: bool = False
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run models (a), (b), (c) from level hover at ``start_pos`` under the given rotor speeds.

    Parameters
    ----------
    params : QuadrotorParams
    model : the T-S model (b).
    rotor_speed : (T, 4) rad/s, held over each step of ``dt`` s.
    start_pos : m, world frame, the common starting position.
    integrator : MuJoCo's integrator (:data:`quadformation.scene.INTEGRATORS`).
    progress : show a tqdm bar.

    Returns
    -------
    x_nonlinear, x_ts, x_mujoco : (T + 1, 12) paper states.
    """
    steps = len(rotor_speed)
    mixer = Mixer(params)
    u = mixer.inputs_from_speeds(rotor_speed)
    thrust = params.thrust_coeff * rotor_speed**2
    x0 = np.zeros(NX)
    x0[POS] = start_pos
    plant = MujocoPlant(build_scene(params, np.array([start_pos]), timestep=dt,
                                    integrator=integrator), aero_update="physics")
    plant.set_paper_state(x0[None])
    xs = np.empty((3, steps + 1, NX))
    xs[:, 0] = x0
    x_nl, x_ts = x0.copy(), x0.copy()
    iterator = range(steps)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc="PRBS validation", unit="step", leave=False)
    for k in iterator:
        w = rotor_speed[k]
        x_nl = rk4_paper_step(x_nl, u[k], dt, params,
                              model=lambda xx, uu: paper_f(xx, uu, params, rotor_speed=w))
        x_ts = rk4_paper_step(x_ts, u[k], dt, params, model=model)
        plant.set_thrusts(thrust[k][None])
        plant.step(1)
        xs[0, k + 1], xs[1, k + 1], xs[2, k + 1] = x_nl, x_ts, plant.paper_state()[0]
    if not np.all(np.isfinite(xs)):
        raise DivergenceError("PRBS validation produced non-finite states; shorten the "
                              "horizon or lower the amplitude")
    if xs[2, :, Z].min() < 0.1:
        raise DivergenceError(
            f"the MuJoCo quadrotor came within 0.1 m of the floor (start z = {start_pos[2]} m)"
            "; shorten the horizon or start higher")
    return xs[0], xs[1], xs[2]


def run_validation(*, params: QuadrotorParams = QuadrotorParams(),
                   rules: RuleBase | None = None, horizon_s: float = 2.0, dt: float = 0.001,
                   seed: int = 16, amplitude: float = 0.005, bit_time: float = 0.05,
                   weights: LqrWeights = LqrWeights(), integrator: str = "rk4",
                   lmi: bool = True, progress: bool = False) -> ValidationResult:
    """Drive the nonlinear, T-S and MuJoCo models with the same PRBS and compare them.

    Parameters
    ----------
    params : QuadrotorParams
    rules : the T-S rule base; default the paper's nine points.
    horizon_s : s, length of the run (the open loop is unstable: keep it short).
    dt : s, integration and sample step of all three models.
    seed : PRBS seed.
    amplitude : relative PRBS amplitude around w_eq (Eq. 16: 0.005).
    bit_time : s, how long each PRBS bit is held.
    weights : LQR weights for the per-rule closed-loop eigenvalues reported.
    integrator : MuJoCo's integrator.
    lmi : run the PDC LMI test (:func:`quadformation.stability.check_design`), ~4 s.
    progress : show a progress bar.

    Returns
    -------
    ValidationResult
    """
    if not (horizon_s > 0 and dt > 0 and horizon_s >= dt):
        raise ParameterError(f"validation needs horizon_s >= dt > 0, got horizon_s="
                             f"{horizon_s!r}, dt={dt!r}")
    if not (0 < amplitude < 1):
        raise ParameterError(f"PRBS amplitude is relative to w_eq and must be in (0, 1), "
                             f"got {amplitude!r} (Eq. 16 uses 0.005)")
    rules = RuleBase.make("paper") if rules is None else rules
    model = TSModel.build(rules, params)
    steps = int(round(horizon_s / dt))
    speeds = prbs_rotor_speeds(params, steps, dt=dt, seed=seed, amplitude=amplitude,
                               bit_time=bit_time)
    x_nl, x_ts, x_mj = simulate_prbs(params, model, speeds, dt=dt, integrator=integrator,
                                     progress=progress)
    gains: Gains = design_lqr(model, weights)
    if lmi:
        stability = check_design(model, gains)
    else:
        stability = PDCStabilityResult(feasible=None, solver="none", n_rules=rules.size,
                                       n_lmis=0, min_eig_P=None, max_lmi_eig=None,
                                       decay_rate=None, message="LMI test not requested")
    return ValidationResult(t=dt * np.arange(steps + 1), rotor_speed=speeds,
                            u=Mixer(params).inputs_from_speeds(speeds),
                            x_nonlinear=x_nl, x_ts=x_ts, x_mujoco=x_mj,
                            agreement=_agreement(x_nl, x_ts, x_mj), horizon_s=horizon_s,
                            dt=dt, seed=seed, amplitude=amplitude, bit_time=bit_time,
                            integrator=integrator, rule_base=rules.name,
                            rule_centres=np.array(rules.centres),
                            stability=stability,
                            lqr_max_real_eig=gains.closed_loop_eigs.real.max(axis=1))


#: Why a large unbounded error is expected, and where the docs explain it: (model, states)
#: -> (sentence, docs section). Shown as the verdict of those checks.
EXPECTED_LARGE = {
    ("T-S", ("z", "z_dot")): (
        "the T-S blend has a spurious +0.122 m/s^2 lift at level hover (each tilted rule's "
        "affine model extrapolated to level), so its altitude climbs ~0.3 m in 2 s while "
        "Eq. (2) sinks 5 cm: a property of the paper's rule base, not a broken model",
        "docs/control.md, section 2 (A property of the blend) and section 6"),
    ("MuJoCo", ("psi", "psi_dot")): (
        "Eq. (2) integrates body rates as Euler rates while MuJoCo is the exact rigid body; "
        "on a yaw signal of only ~0.02 rad that kinematic gap is a large fraction, so the "
        "max |error| is bounded instead",
        "docs/control.md, section 6"),
}
#: Where the docs explain the two design checks.
DOCS_LQR, DOCS_LMI = "docs/control.md, section 3", "docs/control.md, section 7"
#: The name of the PDC LMI check (its value: the best certified decay rate, 1/s).
LMI_CHECK = "PDC LMI, best certified decay rate"


@dataclass(frozen=True)
class Check:
    """One check of a validation run and its verdict.

    Attributes
    ----------
    name : what is checked, e.g. "T-S z NRMSE", :data:`LMI_CHECK`.
    value : the measured number (NRMSE dimensionless, errors in ``unit``, decay rate 1/s),
        or None if not measured.
    bound : the acceptance bound ``value`` must not exceed (None: not bounded).
    unit : the unit of ``value`` and ``bound`` ("" if dimensionless).
    verdict : "pass", "fail" (counts for the exit code), "expected" (unbounded and large,
        for the reason given), "info" (unbounded, reported only), "certified",
        "not certified" or "not run" (the PDC LMI, which never sets the exit code).
    reason : one sentence: why the verdict ("" for a plain pass).
    docs : the docs section that explains it ("" if none).
    gates : whether a "fail" sets ``quadformation validate``'s exit code (the ``ACCEPT_*``
        bounds do; the LQR and LMI design checks are reported only).
    """

    name: str
    value: float | None
    bound: float | None
    unit: str
    verdict: str
    reason: str = ""
    docs: str = ""
    gates: bool = False


def checks(result: ValidationResult) -> tuple[Check, ...]:
    """Every check of a run with its bound and verdict, in report order: the NRMSE of each
    state for the T-S model then MuJoCo, the MuJoCo yaw error, the per-rule LQR loops and
    the PDC LMI. Only the ``ACCEPT_*`` bounds decide the exit code (``Check.gates``)."""
    out = []
    for which, bounds in (("T-S", ACCEPT_NRMSE_TS), ("MuJoCo", ACCEPT_NRMSE_MUJOCO)):
        for a in result.agreement:
            v = a.nrmse_ts if which == "T-S" else a.nrmse_mujoco
            bound = bounds.get(a.name)
            name = f"{which} {a.name} NRMSE"
            if bound is not None:
                ok = v is not None and v <= bound
                out.append(Check(name, v, bound, "", "pass" if ok else "fail",
                                 "" if ok else f"exceeds its bound {bound:g}",
                                 "docs/control.md, section 6", gates=True))
                continue
            why = next((w for (m, states), w in EXPECTED_LARGE.items()
                        if m == which and a.name in states), None)
            if why is not None:
                out.append(Check(name, v, None, "", "expected", *why))
            else:
                out.append(Check(name, v, None, "", "info",
                                 "a rate, not bounded: it follows its bounded angle or "
                                 "position"))
    psi = result.by_name("psi").max_abs_mujoco
    ok = psi <= ACCEPT_MAX_ABS_MUJOCO_PSI
    out.append(Check("MuJoCo psi max |error|", psi, ACCEPT_MAX_ABS_MUJOCO_PSI, "rad",
                     "pass" if ok else "fail",
                     "the yaw gap of Eq. (2)'s small-angle kinematics stays small" if ok
                     else "the yaw differs more than Eq. (2)'s small-angle kinematics explain",
                     "docs/control.md, section 6", gates=True))
    eig = float(np.max(result.lqr_max_real_eig))
    out.append(Check("LQR closed loop, max Re eig over rules", eig, 0.0, "1/s",
                     "pass" if eig < 0 else "fail",
                     "every rule's LQR loop is stable" if eig < 0 else
                     "a rule's LQR loop is unstable: check the LQR weights", DOCS_LQR))
    st = result.stability
    if st.feasible is None:
        lmi = Check(LMI_CHECK, st.decay_rate, None, "1/s", "not run", st.message, DOCS_LMI)
    elif st.feasible:
        lmi = Check(LMI_CHECK, st.decay_rate, None, "1/s", "certified",
                    "a common quadratic Lyapunov function proves the blended PDC loop "
                    "stable", DOCS_LMI)
    else:
        why = ("expected for the paper's rule base: no single quadratic Lyapunov function "
               "fits its yaw rules 120 deg apart; " if result.rule_base in ("paper", "grid")
               else "no common quadratic Lyapunov function was found; ")
        lmi = Check(LMI_CHECK, st.decay_rate, None, "1/s", "not certified",
                    why + "the test is only sufficient (it allows arbitrarily fast rule "
                    "switching), it does not show instability, and the closed-loop flights "
                    "are stable", DOCS_LMI)
    out.append(lmi)
    return tuple(out)


def within_bounds(result: ValidationResult) -> list[str]:
    """The documented bounds (``ACCEPT_*``) the result violates, as sentences; [] if none."""
    return [f"{c.name} {c.value if c.value is None else f'{c.value:.3g}'} > {c.bound:g}"
            + (f" {c.unit}" if c.unit else "")
            for c in checks(result) if c.verdict == "fail" and c.gates]


def ts_hover_vertical_acceleration(model: TSModel) -> float:
    """z_ddot, m/s^2, of the T-S model at level hover at rest with the hover thrust m g.

    The nonlinear model gives 0. Each tilted rule i (tilt a_i, trim thrust m g / cos a_i)
    extrapolates its affine model to level, giving g (a_i tan a_i + cos a_i - 1) (the
    curvature of cos a neglected by the linearization), and the blend weights them by
    mu_i(0). Evaluated here through the model itself.
    """
    p = model.params
    x = np.zeros(NX)
    u = np.array([p.hover_thrust, 0.0, 0.0, 0.0])
    return float(model(x, u)[DZ])
