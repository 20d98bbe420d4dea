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
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quadformation.control import Gains, LqrWeights, design_lqr
from quadformation.dynamics import paper_f, rk4_paper_step
from quadformation.errors import DivergenceError, ParameterError
from quadformation.frames import DZ, NX, POS, PSI, STATE_NAMES, STATE_UNITS, Z, wrap_angle
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.mixer import Mixer
from quadformation.params import QuadrotorParams
from quadformation.plant import MujocoPlant
from quadformation.prbs import prbs_rotor_speeds
from quadformation.scene import build_scene
from quadformation.stability import PDCStabilityResult, check_design

#: Default output directory of ``quadformation validate``.
DEFAULT_OUT_DIR = "renders/validation"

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
    horizon_s, dt, seed, amplitude : the run's settings (s, s, -, relative).
    stability : the PDC LMI result (:mod:`quadformation.stability`) for the rule base.
    lqr_max_real_eig : (r,) 1/s, max Re eig(A_i - B_i K_i) of each rule's LQR loop.
    figure_path, json_path : where the figure and the metrics were written.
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
    stability: PDCStabilityResult
    lqr_max_real_eig: np.ndarray
    figure_path: Path
    json_path: Path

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


def plot_validation(t: np.ndarray, x_nl: np.ndarray, x_ts: np.ndarray,
                    x_mj: np.ndarray, path: Path, *, title: str) -> None:
    """Twelve panels like the paper's Fig. 4: each state vs time, three models."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 3, figsize=(13, 11), sharex=True)
    for k, ax in enumerate(axes.T.ravel()):
        ax.plot(t, x_nl[:, k], color="black", lw=1.6, label="nonlinear Eq. (2)")
        ax.plot(t, x_ts[:, k], color="tab:orange", lw=1.2, ls="--",
                label="T-S model Eq. (11)")
        ax.plot(t, x_mj[:, k], color="tab:blue", lw=1.0, ls=":", label="MuJoCo")
        ax.set_ylabel(f"{STATE_NAMES[k]} [{STATE_UNITS[k]}]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def validate(out_dir: Path, *, params: QuadrotorParams = QuadrotorParams(),
             rules: RuleBase | None = None, horizon_s: float = 2.0, dt: float = 0.001,
             seed: int = 16, amplitude: float = 0.005, bit_time: float = 0.05,
             weights: LqrWeights = LqrWeights(), integrator: str = "rk4",
             lmi: bool = True, progress: bool = True) -> ValidationResult:
    """Drive the nonlinear, T-S and MuJoCo models with the same PRBS; write figure and metrics.

    Parameters
    ----------
    out_dir : directory for ``validation.png`` and ``validation.json`` (created).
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
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rules = RuleBase.make("paper") if rules is None else rules
    model = TSModel.build(rules, params)
    steps = int(round(horizon_s / dt))
    speeds = prbs_rotor_speeds(params, steps, dt=dt, seed=seed, amplitude=amplitude,
                               bit_time=bit_time)
    x_nl, x_ts, x_mj = simulate_prbs(params, model, speeds, dt=dt, integrator=integrator,
                                     progress=progress)
    t = dt * np.arange(steps + 1)
    agreement = _agreement(x_nl, x_ts, x_mj)

    gains: Gains = design_lqr(model, weights)
    lqr_eigs = gains.closed_loop_eigs.real.max(axis=1)
    if lmi:
        stability = check_design(model, gains)
    else:
        stability = PDCStabilityResult(feasible=None, solver="none", n_rules=rules.size,
                                       n_lmis=0, min_eig_P=None, max_lmi_eig=None,
                                       decay_rate=None, message="LMI test not requested")

    figure_path = out_dir / "validation.png"
    json_path = out_dir / "validation.json"
    plot_validation(t, x_nl, x_ts, x_mj, figure_path,
                    title=(f"PRBS validation: w_eq (1 +- {amplitude:g}), seed {seed}, "
                           f"rule base '{rules.name}' (r = {rules.size}), MuJoCo {integrator}"))
    doc = {
        "description": "T-S model (Eq. 11) and MuJoCo against the corrected Eq. (2) under "
                       "the same per-rotor PRBS rotor speeds (Eq. 16), from level hover",
        "horizon_s": horizon_s, "dt_s": dt, "seed": seed, "amplitude": amplitude,
        "bit_time_s": bit_time, "rule_base": rules.name, "n_rules": rules.size,
        "mujoco_integrator": integrator,
        "nrmse_definition": "RMSE(model - nonlinear) / (max - min of nonlinear); null if "
                            "the nonlinear signal is flat",
        "states": {a.name: asdict(a) for a in agreement},
        "pdc_lmi": stability.as_dict(),
        "lqr_closed_loop_max_real_eig": [float(v) for v in lqr_eigs],
        "rule_centres_deg": np.rad2deg(rules.centres).tolist(),
    }
    json_path.write_text(json.dumps(doc, indent=2, allow_nan=False))
    return ValidationResult(t=t, rotor_speed=speeds, u=Mixer(params).inputs_from_speeds(speeds),
                            x_nonlinear=x_nl, x_ts=x_ts, x_mujoco=x_mj, agreement=agreement,
                            horizon_s=horizon_s, dt=dt, seed=seed, amplitude=amplitude,
                            stability=stability, lqr_max_real_eig=lqr_eigs,
                            figure_path=figure_path, json_path=json_path)


def _fmt(v: float | None) -> str:
    return "   -    " if v is None or not math.isfinite(v) else f"{v:8.2e}"


def within_bounds(result: ValidationResult) -> list[str]:
    """The documented bounds (``ACCEPT_*``) the result violates, as sentences; [] if none."""
    bad = []
    for which, bounds in (("T-S", ACCEPT_NRMSE_TS), ("MuJoCo", ACCEPT_NRMSE_MUJOCO)):
        for name, bound in bounds.items():
            a = result.by_name(name)
            v = a.nrmse_ts if which == "T-S" else a.nrmse_mujoco
            if v is None or v > bound:
                bad.append(f"{name}: {which} NRMSE {v} > {bound}")
    psi = result.by_name("psi").max_abs_mujoco
    if psi > ACCEPT_MAX_ABS_MUJOCO_PSI:
        bad.append(f"psi: MuJoCo max abs error {psi:.3g} rad > {ACCEPT_MAX_ABS_MUJOCO_PSI}")
    return bad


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


def run_validate_cli(out: str | None) -> int:
    """``quadformation validate [--out DIR]``: run :func:`validate`, print a summary table.

    Returns 0 if the attitude and position agreement is within the documented bounds,
    1 otherwise (the table and files are written either way).
    """
    out_dir = Path(out if out is not None else DEFAULT_OUT_DIR)
    res = validate(out_dir)
    print(f"PRBS validation over {res.horizon_s:g} s (dt {res.dt:g} s, seed {res.seed}, "
          f"amplitude {res.amplitude:g}); errors against the corrected Eq. (2)")
    print(f"{'state':10s} {'unit':6s} {'range':>9s} | {'T-S nrmse':>9s} {'T-S max':>9s} | "
          f"{'MJ nrmse':>9s} {'MJ max':>9s}")
    for a in res.agreement:
        print(f"{a.name:10s} {a.unit:6s} {a.range:9.2e} | {_fmt(a.nrmse_ts):>9s} "
              f"{a.max_abs_ts:9.2e} | {_fmt(a.nrmse_mujoco):>9s} {a.max_abs_mujoco:9.2e}")
    print(f"LQR closed loop, max Re eig per rule: "
          f"{', '.join(f'{v:.3f}' for v in res.lqr_max_real_eig)} 1/s")
    print(f"PDC LMI: {res.stability.message}")
    print(f"wrote {res.figure_path} and {res.json_path}")
    bad = within_bounds(res)
    for b in bad:
        print(f"out of bounds: {b}")
    return 1 if bad else 0
