"""The PDC/LQR loop flying the MuJoCo quadrotor, and the same loop on the Eq. (2) model.

Loop: state -> PDCController.command -> Mixer.mix (saturation) -> plant.set_thrusts ->
plant.step(4): control at 250 Hz, physics at 1 kHz (semi-implicit Euler). The paper rule
base, default LqrWeights. The numbers asserted here are documented in docs/control.md:

* step (0, 0, 2) -> (1, 1, 3) m, trim "attitude": within 2 cm after 3.32 s, no overshoot
  (< 0.1 %), error 0.3 mm at 6 s, tilt 11.8 deg, no rotor saturation;
* same with trim "rules": z settles 1.374 cm high, which is the closed form
  (sum mu_i u1_i - m g) / (sum mu_i K_i[u1, z]) at hover (1.3739 cm);
* recovery from 25 deg of roll at hover: tilt under 1 deg after 2.26 s, drift 0.40 m
  sideways, back within 1 mm at 5 s;
* yaw step of 45 deg: within 1 deg after 1.63 s, overshoot 0.61 deg, roll and pitch
  stay exactly 0 (yaw alone couples into nothing in the rigid body or in Eq. 2);
* the Eq. (2) model under the same loop (RK4 at the control step, inputs from the
  saturated mixer) agrees with MuJoCo to < 1 mm and < 0.4 deg.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pytest

from quadformation import frames as F
from quadformation.laws.pdc.law import PDCController, design_lqr
from quadformation.dynamics import rk4_paper_step
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.mixer import Mixer
from quadformation.config.vehicle import QuadrotorParams
from quadformation.plant import MujocoPlant
from quadformation.scene import build_scene

PARAMS = QuadrotorParams()
CONTROL_DT = 0.004  # s, 250 Hz
PHYSICS_STEPS = 4  # 1 kHz physics
MODEL = TSModel.build(RuleBase.make("paper"), PARAMS)
GAINS = design_lqr(MODEL)
MIXER = Mixer(PARAMS)


@dataclass(frozen=True)
class Run:
    """t : (T + 1,) s; x : (T + 1, 12) paper states; u : (T, 4) commands;
    saturated_steps : number of control steps with any rotor saturated."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    saturated_steps: int


def state(pos=(0.0, 0.0, 2.0), phi_deg=0.0, psi_deg=0.0):
    x = np.zeros(12)
    x[F.POS] = pos
    x[F.PHI] = np.deg2rad(phi_deg)
    x[F.PSI] = np.deg2rad(psi_deg)
    return x


CASES = {
    "step": (state(), state(pos=(1.0, 1.0, 3.0)), 6.0),
    "tilt": (state(phi_deg=25.0), state(), 5.0),
    "yaw": (state(), state(psi_deg=45.0), 5.0),
}


@lru_cache(maxsize=None)
def fly(case: str, trim: str = "attitude", plant: str = "mujoco") -> Run:
    x0, x_ref, seconds = CASES[case]
    ctl = PDCController(MODEL, GAINS, trim=trim)
    steps = int(round(seconds / CONTROL_DT))
    if plant == "mujoco":
        mj = MujocoPlant(build_scene(PARAMS, x0[None, F.POS], timestep=CONTROL_DT / PHYSICS_STEPS))
        mj.set_paper_state(x0[None])
    x = x0[None].copy()
    xs, us, sat = [x[0].copy()], [], 0
    for _ in range(steps):
        u = ctl.command(x, x_ref[None]).u
        mix = MIXER.mix(u)
        sat += bool(mix.saturated.any())
        if plant == "mujoco":
            mj.set_thrusts(mix.thrust)
            mj.step(PHYSICS_STEPS)
            x = mj.paper_state()
        else:
            x = rk4_paper_step(x, MIXER.inputs(mix.thrust), CONTROL_DT, PARAMS)
        xs.append(x[0].copy())
        us.append(u[0])
    return Run(t=CONTROL_DT * np.arange(steps + 1), x=np.array(xs), u=np.array(us),
               saturated_steps=sat)


def settling_time(t, err, band):
    """First time after which |err| stays within band (s); inf if it never does."""
    outside = np.nonzero(np.abs(err) > band)[0]
    if len(outside) == 0:
        return 0.0
    return np.inf if outside[-1] == len(t) - 1 else float(t[outside[-1] + 1])


def tilt_deg(x):
    return np.rad2deg(np.arccos(np.cos(x[:, F.PHI]) * np.cos(x[:, F.THETA])))


def test_position_step_settles_with_attitude_trim():
    run = fly("step")
    x_ref = CASES["step"][1]
    err = np.linalg.norm(run.x[:, F.POS] - x_ref[F.POS], axis=1)
    ts = settling_time(run.t, err, 0.02)
    assert 3.0 < ts < 3.6  # measured 3.32 s
    # overshoot past the target along each axis, as a fraction of the 1 m step
    overshoot = (run.x[:, F.POS] - x_ref[F.POS]).max(axis=0) / 1.0
    assert np.all(overshoot < 0.001)
    final = run.x[-1, F.POS] - x_ref[F.POS]
    assert np.linalg.norm(final) < 0.01  # measured 0.3 mm
    assert abs(final[2]) < 1e-4  # the attitude trim leaves no altitude bias
    assert 8.0 < tilt_deg(run.x).max() < 15.0  # measured 11.8 deg
    assert run.saturated_steps == 0


def test_rules_trim_leaves_the_closed_form_altitude_bias():
    run = fly("step", trim="rules")
    x_ref = CASES["step"][1]
    bias = run.x[-1, F.Z] - x_ref[F.Z]
    assert 0.005 < bias < 0.03  # measured 1.374 cm
    mu = MODEL.weights(x_ref)
    predicted = ((mu @ MODEL.local.u_op[:, 0] - PARAMS.hover_thrust)
                 / (mu @ GAINS.K[:, 0, F.Z]))
    assert bias == pytest.approx(predicted, rel=0.01)
    assert np.abs(run.x[-1, [F.X, F.Y]] - x_ref[[F.X, F.Y]]).max() < 1e-3
    err = np.linalg.norm(run.x[:, F.POS] - x_ref[F.POS], axis=1)
    assert settling_time(run.t, err, 0.02) < 3.8  # measured 3.51 s


def test_recovers_from_25_degrees_of_roll():
    run = fly("tilt")
    x_ref = CASES["tilt"][1]
    assert settling_time(run.t, tilt_deg(run.x), 1.0) < 2.6  # measured 2.26 s
    drift = np.linalg.norm(run.x[:, F.POS] - x_ref[F.POS], axis=1)
    assert 0.2 < drift.max() < 0.5  # measured 0.40 m, sideways (roll accelerates along -y)
    assert np.abs(run.x[:, F.Z] - x_ref[F.Z]).max() < 0.02
    assert drift[-1] < 0.005  # measured 0.8 mm at 5 s
    assert run.saturated_steps == 0


def test_yaw_step_of_45_degrees():
    run = fly("yaw")
    psi_ref = CASES["yaw"][1][F.PSI]
    err_deg = np.rad2deg(run.x[:, F.PSI] - psi_ref)
    assert settling_time(run.t, err_deg, 1.0) < 2.0  # measured 1.63 s
    assert err_deg.max() < 2.0  # overshoot, measured 0.61 deg
    assert np.abs(err_deg[-1]) < 0.1
    assert np.rad2deg(np.abs(run.x[:, [F.PHI, F.THETA]])).max() < 0.1
    assert np.abs(run.x[:, F.POS] - CASES["yaw"][0][F.POS]).max() < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_eq2_model_flies_like_mujoco(case):
    """Same loop, same control rate, the Eq. (2) model in place of MuJoCo. Eq. (2) is a
    small-angle model (Euler rates = body rates) at a 4 ms RK4 step; MuJoCo is the exact
    rigid body at 1 ms: the documented gap is < 1 mm in position, < 0.4 deg in angle."""
    mj, eq2 = fly(case), fly(case, plant="paper")
    assert np.abs(mj.x[:, F.POS] - eq2.x[:, F.POS]).max() < 2e-3
    assert np.rad2deg(np.abs(mj.x[:, F.ANGLES] - eq2.x[:, F.ANGLES]).max()) < 0.5
    assert np.abs(mj.u - eq2.u).max() < 0.01  # N (and N m): the same commands (1.4e-3)
