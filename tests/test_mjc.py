"""MuJoCo's C entry points as the compiled loop calls them (quadformation.mjc): a flight runs
with MuJoCo's stage timers off and leaves the process's timer callback as it found it, and
the timers change no bit of a flight."""

import contextlib
import ctypes
import ctypes.util

import mujoco
import numpy as np
import pytest

from quadformation import batch, mjc
from quadformation.scenario import load_scenario
from quadformation.sim import simulate

SHORT = ["sim.duration=0.4", "sim.final_window=0.2"]


def hover_command(x, thrust_ff):
    """A host law's commands: the nominal drone's weight plus the feed-forward, no feedback."""
    u = np.zeros((len(x), 4))
    u[:, 0] = 0.486 * 9.81 + thrust_ff
    return u


def step_an_empty_model():
    """One mj_step of a model of its own, outside any flight."""
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    mujoco.mj_step(model, mujoco.MjData(model))


@pytest.fixture
def own_timer():
    """A Python timer callback installed for the test (and the package's state after)."""
    calls = []

    def timer():
        calls.append(1)
        return float(len(calls))

    before = mjc._timer.value
    mujoco.set_mjcb_time(timer)
    yield calls
    mujoco.set_mjcb_time(None)
    mjc._timer.value = before


def test_the_package_installs_a_clock_that_mj_step_reads_and_untimed_turns_it_off():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    assert mjc._timer.value  # the package's clock (set on import, or by MjData): untimed's why
    mujoco.mj_step(model, data)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0
    data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration = 0.0
    before = mjc._timer.value
    with mjc.untimed:
        with mjc.untimed:  # nested (a flight inside a flight's caller)
            assert mjc._timer.value is None
        assert mjc._timer.value is None
        mujoco.mj_step(model, data)
    assert mjc._timer.value == before
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0.0


def test_a_flight_calls_no_timer_and_gives_back_the_one_it_found(own_timer):
    law_saw = []

    def hover(t, x, ref, thrust_ff):  # a host law: it runs between the flight's kernels
        law_saw.append(mjc._timer.value)
        return hover_command(x, thrust_ff)

    def timer_calls(seconds):
        """The user's timer's calls in flights of ``seconds``: the set-up's few mj_forward
        calls read it (outside the flight), the flight's mj_steps must not."""
        own_timer.clear()
        sets = [f"sim.duration={seconds}", "sim.final_window=0.1"]
        simulate(load_scenario("x", sets), progress=False)
        simulate(load_scenario("x", sets), law=hover, progress=False)
        sc = load_scenario("x", sets + [f"{k}={v}" for k, v in batch.BATCH_SETTINGS.items()])
        batch.simulate_batch([sc, sc])
        return len(own_timer)

    before = mjc._timer.value
    assert timer_calls(0.2) == timer_calls(1.0)  # 4 x 800 more mj_steps, no more calls
    assert law_saw and set(law_saw) == {None}
    assert mjc._timer.value == before
    own_timer.clear()
    step_an_empty_model()
    assert own_timer  # still the process's timer


@pytest.mark.parametrize("name", ["x", "gusty"])
def test_the_timers_change_no_bit_of_a_flight(monkeypatch, name):
    sets = ["sim.duration=2", "sim.final_window=1"]
    untimed = simulate(load_scenario(name, sets), progress=False)
    monkeypatch.setattr(mjc, "untimed", contextlib.nullcontext())
    assert mjc._timer.value  # the default clock: mj_step times every stage
    timed = simulate(load_scenario(name, sets), progress=False)
    for a, b in ((untimed.state, timed.state), (untimed.u, timed.u),
                 (untimed.rotor_speed, timed.rotor_speed)):
        assert a.shape == b.shape and a.tobytes() == b.tobytes()


def test_a_library_without_the_timer_symbol_leaves_nothing_to_turn_off(monkeypatch):
    libc = ctypes.util.find_library("c")
    if libc is None:
        pytest.skip("no C library to stand in for a MuJoCo without mjcb_time")
    monkeypatch.setattr(mjc, "_lib", ctypes.CDLL(libc))
    missing = mjc._timer_pointer()
    assert missing.value is None
    monkeypatch.setattr(mjc, "_timer", missing)
    with mjc.untimed:
        assert missing.value is None
    assert missing.value is None


def test_env_and_plant_steps_call_no_timer(own_timer):
    pytest.importorskip("gymnasium")
    from quadformation.envs.single import FormationEnv
    from quadformation.envs.vector import FormationVectorEnv
    from quadformation.plant import MujocoPlant
    from quadformation.scene import build_scene
    from quadformation.config.vehicle import QuadrotorParams

    env = FormationEnv("x", overrides=SHORT)
    env.reset(seed=0)
    venv = FormationVectorEnv(2, "x", overrides=SHORT)
    venv.reset(seed=0)
    plant = MujocoPlant(build_scene([QuadrotorParams()], np.array([[0.0, 0.0, 1.0]])))
    own_timer.clear()
    for _ in range(20):  # 80 physics steps each
        env.step(env.action_space.sample())
        venv.step(venv.action_space.sample())
    plant.step(50)
    assert own_timer == []


def test_a_timer_set_during_a_flight_is_the_one_left_after_it(own_timer):
    mine = []

    def my_timer():
        mine.append(1)
        return 0.0

    for set_to in (my_timer, None):
        def law(t, x, ref, thrust_ff, _set_to=set_to):
            if t == 0.0:  # a host law that sets (or unsets) the process's timer mid-flight
                mujoco.set_mjcb_time(_set_to)
            return hover_command(x, thrust_ff)

        package_clock = None
        if set_to is None:
            mujoco.set_mjcb_time(None)
            package_clock = mjc._timer.value  # mujoco 4.2: the package's own clock
            mujoco.set_mjcb_time(my_timer)
        simulate(load_scenario("x", SHORT), law=law, progress=False)
        assert mujoco.get_mjcb_time() is set_to
        mine.clear()
        step_an_empty_model()  # raised when the pointer was stale
        if set_to is None:
            assert not mine and mjc._timer.value == package_clock
        else:
            assert mine


def test_a_process_forked_inside_gets_the_timer_back():
    before = mjc._timer.value
    u = mjc._Untimed()
    u.__enter__()
    u.__enter__()
    assert mjc._timer.value is None
    u._after_fork()  # what the child of a fork made while another thread flew runs
    assert u._inside == 0 and mjc._timer.value == before
