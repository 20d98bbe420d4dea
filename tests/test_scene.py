"""The MJCF model and the compiled scene hold exactly the parameter set."""

import mujoco
import numpy as np
import pytest

from quadformation.mixer import ROTOR_DIRECTIONS, ROTOR_YAW_SIGNS
from quadformation.config.vehicle import QuadrotorParams
from quadformation.scene import QUADROTOR_XML, build_scene

PAPER_START = np.array([[1, 0, 2], [0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], float)


def test_bundled_xml_is_table1_as_written(params):
    """models/quadrotor.xml itself, compiled alone, is the Table 1 quadrotor."""
    m = mujoco.MjModel.from_xml_path(str(QUADROTOR_XML))
    body = m.body("quadrotor").id
    assert m.body_mass[body] == pytest.approx(params.mass, rel=1e-9)
    np.testing.assert_allclose(m.body_inertia[body], params.inertia, rtol=1e-9)
    np.testing.assert_allclose(m.body_ipos[body], 0.0, atol=1e-12)
    for i in range(4):
        site = m.site(f"rotor{i + 1}").id
        np.testing.assert_allclose(m.site_pos[site], params.arm_length * ROTOR_DIRECTIONS[i],
                                   atol=1e-12)
        act = m.actuator(f"rotor{i + 1}")
        np.testing.assert_allclose(
            act.gear, [0, 0, 1, 0, 0, ROTOR_YAW_SIGNS[i] * params.yaw_torque_per_thrust],
            rtol=1e-5)
        assert act.trnid[0] == site
        np.testing.assert_allclose(act.ctrlrange, [0, params.max_rotor_thrust], rtol=1e-4)


@pytest.mark.parametrize("overrides", [{}, {"mass": 0.7, "arm_length": 0.3, "Iz": 9e-3,
                                            "drag_coeff": 2e-6, "max_rotor_speed": 500.0}])
def test_compiled_scene_equals_parameter_set(overrides):
    params = QuadrotorParams(**overrides)
    scene = build_scene(params, PAPER_START)
    m = scene.model
    assert scene.n_drones == 4 and scene.names[0] == "leader"
    for k, b in enumerate(scene.body_ids):
        assert m.body_mass[b] == pytest.approx(params.mass)
        np.testing.assert_allclose(m.body_inertia[b], params.inertia)
        np.testing.assert_allclose(m.body_pos[b], PAPER_START[k])
        for i, a in enumerate(scene.actuator_ids[k]):
            site = m.actuator_trnid[a, 0]
            assert m.site_bodyid[site] == b
            np.testing.assert_allclose(m.site_pos[site], params.arm_length * ROTOR_DIRECTIONS[i],
                                       atol=1e-12)
            np.testing.assert_allclose(
                m.actuator_gear[a], [0, 0, 1, 0, 0,
                                     ROTOR_YAW_SIGNS[i] * params.yaw_torque_per_thrust])
            np.testing.assert_allclose(m.actuator_ctrlrange[a], [0, params.max_rotor_thrust])
        np.testing.assert_allclose(m.dof_damping[scene.qvel_adr[k]:scene.qvel_adr[k] + 3],
                                   params.trans_friction)
    # The scene's total mass is drones only: visual geoms add nothing.
    assert m.body_mass.sum() == pytest.approx(4 * params.mass)


def test_distinct_colours(params):
    scene = build_scene(params, PAPER_START)
    m = scene.model
    hulls = [m.geom_rgba[m.geom(f"{n}/hull").id] for n in scene.names]
    assert len({tuple(np.round(c, 3)) for c in hulls}) == 4


def test_rotor_radius_of_the_contact_flag_is_the_models():
    import mujoco

    from quadformation.layout import ROTOR_RADIUS
    from quadformation.resources import model_path

    m = mujoco.MjModel.from_xml_path(str(model_path("quadrotor")))
    for k in range(1, 5):
        assert m.geom(f"prop{k}").size[0] == ROTOR_RADIUS


# --- the fast builder against the one-drone-at-a-time build ---------------------------

def slow_scene_model(per_drone, pos0, yaw0, *, actuation, visual, contacts, timestep=0.001,
                     integrator="euler", render_size=(1280, 720), floor_size=60.0):
    """The scene as built before the template builder: models/quadrotor.xml parsed per
    drone, the magnitudes written out here, colours set and elements deleted per drone."""
    from quadformation.frames import euler_to_quat
    from quadformation.layout import DRONE_COLOURS
    from quadformation.scene import _world_spec

    spec = _world_spec(gravity=per_drone[0].gravity, timestep=timestep, integrator=integrator,
                       contacts=contacts, render_size=render_size, floor_size=floor_size)
    n = len(per_drone)
    names = ["leader"] + [f"follower{i}" for i in range(1, n)]
    quat0 = euler_to_quat(np.stack([np.zeros(n), np.zeros(n), yaw0], axis=-1))
    for i, (name, p) in enumerate(zip(names, per_drone)):
        child = mujoco.MjSpec.from_file(str(QUADROTOR_XML))
        body = child.body("quadrotor")
        body.explicitinertial = True
        body.mass, body.inertia, body.ipos = p.mass, np.array(p.inertia), np.zeros(3)
        for k in range(1, 5):
            site = child.site(f"rotor{k}")
            site.pos = p.arm_length * np.array(site.pos) / np.linalg.norm(site.pos)
            act = child.actuator(f"rotor{k}")
            act.gear = np.array([0, 0, 1, 0, 0, np.sign(act.gear[5]) * p.yaw_torque_per_thrust])
            act.ctrlrange = np.array([0.0, p.max_rotor_thrust])
            geom = child.geom(f"prop{k}")
            d = np.array([geom.pos[0], geom.pos[1], 0.0])
            d /= np.linalg.norm(d)
            geom.pos = np.array([d[0] * p.arm_length, d[1] * p.arm_length, geom.pos[2]])
        for axis, e in (("x", np.array([1.0, 0, 0])), ("y", np.array([0, 1.0, 0]))):
            # -l * e as written before: its -0.0 entries reach geom_quat's sign bits
            child.geom(f"arm_{axis}").fromto = np.concatenate([-p.arm_length * e,
                                                               p.arm_length * e])
        child.option.timestep = timestep
        rgba = DRONE_COLOURS[i % len(DRONE_COLOURS)]
        child.geom("hull").rgba = np.array(rgba)
        child.geom("prop1").rgba = np.array(rgba[:3] + (0.5,))
        if actuation == "wrench":
            for k in range(1, 5):
                child.delete(child.actuator(f"rotor{k}"))
        if not visual:
            for element in list(child.geoms) + list(child.sites):
                child.delete(element)
        frame = spec.worldbody.add_frame(pos=pos0[i], quat=quat0[i])
        frame.attach_body(child.body("quadrotor"), f"{name}/", "")
    model = spec.compile()
    for name, p in zip(names, per_drone):
        a = model.jnt_dofadr[model.joint(f"{name}/root").id]
        model.dof_damping[a:a + 3] = p.trans_friction
    return model


def model_bytes(m):
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf


MIXED = [QuadrotorParams(), QuadrotorParams(mass=0.7, Ix=5e-3, Iz=9e-3),
         QuadrotorParams(arm_length=0.3, drag_coeff=2e-6, max_rotor_speed=500.0,
                         Kftx=0.01)]


@pytest.mark.parametrize("actuation, visual, contacts", [
    ("rotors", True, True), ("wrench", True, True), ("wrench", True, False),
    ("wrench", False, False)])
def test_scene_equals_the_one_drone_at_a_time_build(actuation, visual, contacts):
    """Three 4-drone worlds, each drone of a world its own parameter set (two worlds share
    sets, one set repeats within a world): the compiled model is the same binary model, to
    the byte (every body, mass, inertia, damping, position, quat, option, name)."""
    per_drone = [MIXED[(w + k) % 3] for w in range(3) for k in (0, 1, 2, 0)]
    rng = np.random.default_rng(3)
    pos0 = rng.uniform(-5, 5, (12, 3))
    yaw0 = rng.uniform(-np.pi, np.pi, 12)
    fast = build_scene(per_drone, pos0, initial_yaw=yaw0, actuation=actuation,
                       visual=visual, contacts=contacts).model
    slow = slow_scene_model(per_drone, pos0, yaw0, actuation=actuation, visual=visual,
                            contacts=contacts)
    assert fast.nbody == 13 and fast.nu == (48 if actuation == "rotors" else 0)
    assert fast.ngeom == (1 + 12 * 7 if visual else 1)
    np.testing.assert_array_equal(fast.body_mass[1:], [p.mass for p in per_drone])
    np.testing.assert_array_equal(model_bytes(fast), model_bytes(slow))


@pytest.mark.parametrize("damping", ["implicit", "explicit"])
def test_damping_is_integrated_as_chosen(damping):
    """A drone coasting sideways with its rotors off: the linear friction b alone slows its
    horizontal velocity, by 1 / (1 + h b / m) per Euler step when MuJoCo takes the damping
    implicitly and by (1 - h b / m) when explicitly (sim.damping)."""
    p = QuadrotorParams()
    scene = build_scene(p, np.array([[0.0, 0.0, 50.0]]), actuation="wrench", contacts=False,
                        damping=damping)
    data = mujoco.MjData(scene.model)
    data.qvel[0] = 2.0
    n, h = 400, scene.model.opt.timestep
    mujoco.mj_step(scene.model, data, nstep=n)
    a = h * p.trans_friction[0] / p.mass
    expected = 2.0 / (1 + a) ** n if damping == "implicit" else 2.0 * (1 - a) ** n
    other = 2.0 * (1 - a) ** n if damping == "implicit" else 2.0 / (1 + a) ** n
    assert data.qvel[0] == pytest.approx(expected, rel=1e-12)
    assert data.qvel[0] != pytest.approx(other, rel=1e-10)  # the two differ by 5e-10 here


def test_explicit_damping_needs_the_euler_step():
    from quadformation.errors import ParameterError

    with pytest.raises(ParameterError, match="damping"):
        build_scene(QuadrotorParams(), np.array([[0.0, 0.0, 1.0]]), integrator="rk4",
                    damping="explicit")
