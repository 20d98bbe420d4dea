"""The compiled loop against the NumPy reference, and the wrench path against the rotors."""

import numpy as np
import pytest

from quadformation import kernels
from quadformation.dynamics import aero_body_torque, rotor_body_wrench
from quadformation.frames import euler_to_quat, quat_to_rotmat
from quadformation.plant import MujocoPlant
from quadformation.scenario import load_scenario
from quadformation.scene import build_scene
from quadformation.sim import simulate


def test_force_kernels_equal_the_reference_functions(params, rng):
    n = 7
    qpos = np.zeros((n, 7))
    qpos[:, 3:] = euler_to_quat(rng.uniform(-0.6, 0.6, size=(n, 3)))
    qvel = rng.normal(size=(n, 6))
    speed = rng.uniform(150, 300, size=(n, 4))
    thrust = params.thrust_coeff * speed**2
    plant = MujocoPlant(build_scene(params, np.zeros((1, 3)) + [0, 0, 2]))
    c = plant.constants
    xfrc = np.zeros((n, 6))
    kernels.aero_world_torque(qpos, qvel, speed, c, xfrc)
    R = quat_to_rotmat(qpos[:, 3:])
    expected = np.einsum("nij,nj->ni", R, aero_body_torque(qvel[:, 3:], speed, params))
    np.testing.assert_allclose(xfrc[:, 3:], expected, atol=1e-15)
    wrench = np.zeros((n, 6))
    kernels.rotor_world_wrench(qpos, thrust, c, wrench)
    f_body, tau_body = rotor_body_wrench(thrust, params)
    np.testing.assert_allclose(wrench[:, :3], np.einsum("nij,nj->ni", R, f_body), atol=1e-13)
    np.testing.assert_allclose(wrench[:, 3:], np.einsum("nij,nj->ni", R, tau_body), atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [
    [],
    ["formation.mode=offsets", "control.trim=rules"],
    ["aero.gyroscopic=false", "sim.aero_update=physics", "fuzzy.rule_base=grid"],
])
def test_compiled_loop_equals_the_reference_loop(overrides):
    base = ["sim.duration=8", "sim.final_window=2", "leader.goal=[3, 1, 2.5]"] + overrides
    fast = simulate(load_scenario("x", base + ["sim.engine=fast"]), progress=False)
    ref = simulate(load_scenario("x", base + ["sim.engine=reference"]), progress=False)
    assert fast.status == ref.status == "completed"
    for name in ("state", "ref", "u", "thrust", "rotor_speed", "mu", "qpos"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), atol=1e-9,
                                   err_msg=name)
    np.testing.assert_array_equal(fast.saturated, ref.saturated)
    assert np.abs(fast.positions[-1, 0] - fast.positions[0, 0]).max() > 1.0  # it flew


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_wrench_path_gives_the_rotor_trajectories(engine):
    """The large-formation force path is the same physics as the four rotor motors."""
    base = ["sim.duration=10", "sim.final_window=2", "leader.goal=[4, 2, 3]",
            f"sim.engine={engine}"]
    rotors = simulate(load_scenario("xyz", base + ["sim.actuation=rotors"]), progress=False)
    wrench = simulate(load_scenario("xyz", base + ["sim.actuation=wrench"]), progress=False)
    np.testing.assert_allclose(wrench.state, rotors.state, atol=1e-8)
    np.testing.assert_allclose(wrench.thrust, rotors.thrust, atol=1e-8)
    assert np.abs(rotors.positions[-1, 0] - rotors.positions[0, 0]).max() > 2.0


def test_auto_actuation_switches_for_large_formations():
    from quadformation.sim import AUTO_ROTOR_LIMIT, resolve_actuation

    assert resolve_actuation(load_scenario("x")) == "rotors"
    big = load_scenario("x", ["formation.followers=[]",
                              f"formation.n_followers={AUTO_ROTOR_LIMIT}",
                              "formation.radius=6.0"])
    assert resolve_actuation(big) == "wrench"
