"""Physical failures during a flight are caught and named, never reported as a success."""

import mujoco
import numpy as np
import pytest

from quadformation.errors import ScenarioError
from quadformation.scenario import load_scenario
from quadformation.outcomes import mujoco_warnings
from quadformation.sim import Loop, simulate

SHORT = ["sim.duration=1", "sim.final_window=0.5"]


def test_wrench_path_with_rk4_is_refused_naming_both_keys():
    sc = load_scenario("x", SHORT + ["sim.actuation=wrench", "sim.integrator=rk4"])
    with pytest.raises(ScenarioError, match=r"actuation.*integrator = 'rk4'"):
        Loop.build(sc)


def test_mujoco_warning_counters_are_read():
    loop = Loop.build(load_scenario("x", SHORT))
    data = loop.plant.data
    assert mujoco_warnings(data) == []
    data.ctrl[0] = np.nan  # MuJoCo zeroes a bad control and counts mjWARN_BADCTRL
    mujoco.mj_step(loop.plant.model, data)
    assert any(w.startswith("mjWARN_BADCTRL") for w in mujoco_warnings(data))


def test_a_mujoco_reset_mid_flight_is_a_divergence_not_a_completion(monkeypatch):
    """MuJoCo resets an unstable simulation to its initial state (time 0): the drones then
    look as if frozen at their start. The loop sees the clock go back and stops at the
    update whose physics it happened in. (Run un-compiled, so that MuJoCo's step can be
    wrapped: the loop calls the C mj_step through quadformation.loop.mj_step.)"""
    from quadformation import loop

    step = loop.mj_step
    calls = {"n": 0}
    models = {}

    def unstable(model, data):
        step(model, data)
        calls["n"] += 1
        if calls["n"] == 400:  # what mj_resetData does after "The simulation is unstable"
            m, d = models[data]
            mujoco.mj_resetData(m, d)

    sc = load_scenario("x", ["sim.duration=0.6", "sim.final_window=0.5",
                             "sim.engine=reference"])
    built = Loop.build(sc)
    models[built.plant.data._address] = (built.plant.model, built.plant.data)
    monkeypatch.setattr(loop, "mj_step", unstable)
    res = simulate(sc, progress=False, loop=built)
    assert res.status == "diverged"
    assert "MuJoCo reset the simulation" in res.message
    assert len(res.t) == 100 and "t = 0.400 s" in res.message


def _no_thrust(t, x, ref, thrust_ff):
    return np.zeros((len(x), 4))


@pytest.mark.parametrize("batched", [False, True])
def test_drones_that_fall_to_the_ground_end_the_flight_as_diverged_not_completed(batched):
    """A law that gives no thrust drops every drone from its start: without the air's
    friction, the rotors' drag and the gyroscopic torque, a free fall, so the first control
    update at which a drone is below sim.min_altitude (0.05 m) is the first after
    t = sqrt(2 (z0 - 0.05) / g) (the Euler step's first-order error, 3 mm, is under one
    control period's fall). The flight stops there as diverged, naming the drone and the ground,
    alone and as a batched world (its floor has no contacts); it had been 'completed',
    drones resting on the floor."""
    from quadformation import batch

    calm = ["aero.trans_friction=false", "aero.rot_friction=false", "aero.gyroscopic=false",
            "sim.duration=2", "sim.final_window=1"]
    if batched:
        calm += [f"{k}={v}" for k, v in batch.BATCH_SETTINGS.items()]
    sc = load_scenario("x", calm)
    res = simulate(sc, progress=False, law=_no_thrust)
    z0 = sc.initial_positions[:, 2].min()
    g = sc.quadrotor.gravity
    t_fall = np.sqrt(2 * (z0 - 0.05) / g)
    dt = 1 / sc.sim.control_rate
    assert res.status == "diverged" and "fell below sim.min_altitude (hit the ground)" in \
        res.message, res.message
    # the log keeps the rows before the update that failed, which the message names
    t_stop = res.t[-1] + dt
    assert f"at t = {t_stop:.3f} s" in res.message
    assert t_fall <= t_stop < t_fall + 2 * dt
    assert res.state[-1, :, 10].min() >= 0.05
    # with the check turned off the floor holds the drones (contacts on): completed, as before
    if not batched:
        off = simulate(load_scenario("x", calm + ["sim.min_altitude=-1"]), progress=False,
                       law=_no_thrust)
        assert off.status == "completed" and off.state[-1, :, 10].max() < 0.05


def test_the_ground_check_is_checked_against_the_start_height():
    from quadformation.errors import ParameterError

    with pytest.raises((ScenarioError, ParameterError), match=r"min_altitude.*0\.3"):
        load_scenario("x", ["sim.min_altitude=0.5"])
