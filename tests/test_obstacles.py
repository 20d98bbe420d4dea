"""Obstacles as data and collisions as outcomes: the closed-form distances against MuJoCo's
own geometry distance, the keys and their errors, the seeded forest, collisions caught in
single flights and batched worlds."""

import math

import mujoco
import numpy as np
import pytest

from quadformation.batch import BATCH_SETTINGS, simulate_batch
from quadformation.config.keys import describe_schema
from quadformation.disturbances import FEATURES, feature_generators
from quadformation.errors import ScenarioError
from quadformation.metrics import compute_metrics
from quadformation.obstacles import (Obstacle, Obstacles, scenario_obstacles,
                                     signed_distance_of)
from quadformation.scenario import load_scenario
from quadformation.scene import build_scene
from quadformation.config.vehicle import QuadrotorParams
from quadformation.sim import Loop, simulate

SHORT = ["sim.duration=4", "sim.final_window=1"]
KINDS = {"box": (0.4, 0.7, 0.3), "cylinder": (0.35, 0.8), "sphere": (0.6,),
         "capsule": (0.3, 0.5)}


def _probe_scene(obstacle: Obstacle, probe_radius: float):
    """A scene of one obstacle and a tiny sphere (the probe) on a mocap body."""
    spec = mujoco.MjSpec()
    types = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
             "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}
    half = obstacle.yaw / 2
    spec.worldbody.add_geom(name="o", type=types[obstacle.kind],
                            size=list(obstacle.size) + [0.0] * (3 - len(obstacle.size)),
                            pos=list(obstacle.pos), quat=[math.cos(half), 0, 0, math.sin(half)])
    body = spec.worldbody.add_body(name="probe", mocap=True)
    body.add_geom(name="p", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[probe_radius, 0, 0])
    model = spec.compile()
    return model, mujoco.MjData(model)


@pytest.mark.parametrize("kind", list(KINDS))
def test_closed_form_distances_equal_mujocos_geometry_distance(kind):
    rng = np.random.default_rng(1)
    ob = Obstacle(kind=kind, pos=(0.3, -0.2, 1.1), size=KINDS[kind], yaw=0.7, name="o",
                  key="obstacles")
    table = Obstacles((ob,)).table()
    r = 1e-3
    model, data = _probe_scene(ob, r)
    fromto = np.zeros(6)
    checked = 0
    for _ in range(200):
        p = np.array(ob.pos) + rng.uniform(-2.0, 2.0, 3)
        d, nx, ny, nz = signed_distance_of(p[0], p[1], p[2], table.kind[0], table.pos[0],
                                           table.size[0], table.rot[0])
        if d < 0.01:
            continue  # MuJoCo's distance of penetrating convex pairs is its own estimate
        data.mocap_pos[0] = p
        mujoco.mj_forward(model, data)
        want = mujoco.mj_geomDistance(model, data, 0, 1, 10.0, fromto) + r
        assert d == pytest.approx(want, abs=2e-6), (kind, p)
        # the normal points from the nearest surface point to p
        surface = fromto[:3]
        n = np.array([nx, ny, nz])
        np.testing.assert_allclose(p - d * n, surface, atol=1e-5)
        checked += 1
    assert checked > 100


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_point_inside_has_a_negative_distance_to_the_nearest_face(kind):
    ob = Obstacle(kind=kind, pos=(0.0, 0.0, 0.0), size=KINDS[kind], yaw=0.0, name="o",
                  key="obstacles")
    t = Obstacles((ob,)).table()
    d = signed_distance_of(0.0, 0.0, 0.05, t.kind[0], t.pos[0], t.size[0], t.rot[0])[0]
    smallest = {"box": -0.25, "cylinder": -0.35, "sphere": -0.55, "capsule": -0.3}[kind]
    assert d == pytest.approx(smallest)


def test_keys_table_lists_the_obstacle_and_safety_keys():
    text = describe_schema()
    for key in ("[[obstacles]].kind", "[[obstacles]].size", "obstacles_forest.count",
                "obstacles_forest.corridor", "obstacles_wall.gap_size", "safety.mode",
                "sim.on_collision"):
        assert f"`{key}`" in text


def test_entries_are_validated_naming_the_entry():
    with pytest.raises(ScenarioError, match=r"sphere takes 1 number.*entry 1 \('ball'\)"):
        load_scenario("x", ['obstacles=[{kind="sphere", size=[1, 2], pos=[4, 4, 2], '
                            'name="ball"}]'])
    with pytest.raises(ScenarioError, match="accepted values are 'box'"):
        load_scenario("x", ['obstacles=[{kind="cone"}]'])
    with pytest.raises(ScenarioError, match="must be an array of tables"):
        load_scenario("x", ["obstacles=3"])


def test_an_obstacle_over_a_drones_start_is_refused():
    with pytest.raises(ScenarioError, match=r"--set obstacles.*'crate'.*leader's start"):
        load_scenario("x", ['obstacles=[{kind="box", pos=[1, 0, 2], size=[0.2, 0.2, 0.2], '
                            'name="crate"}]'])


def test_a_window_smaller_than_a_drone_is_refused():
    with pytest.raises(ScenarioError, match=r"obstacles_wall.*gap_size.*wider and higher"):
        load_scenario("x", ["obstacles_wall.width=10", "obstacles_wall.gap_size=[0.5, 2]"])


def test_a_forest_that_cannot_be_placed_is_refused():
    with pytest.raises(ScenarioError, match=r"obstacles_forest.count.*could be placed"):
        load_scenario("x", ["obstacles_forest.count=400", "obstacles_forest.area=[2, 4, -1, 1]"])


def test_the_forest_is_drawn_from_its_own_stream_of_the_seed():
    overrides = ["obstacles_forest.count=12", "obstacles_forest.area=[2, 8, -5, 5]",
                 "obstacles_forest.corridor=5"]
    a = scenario_obstacles(load_scenario("x", overrides + ["seed=4"]))
    b = scenario_obstacles(load_scenario("x", overrides + ["seed=4"]))
    c = scenario_obstacles(load_scenario("x", overrides + ["seed=5"]))
    assert a == b and a != c and len(a) == 12
    # the corridor around the leader's path (y = 0 from x = 1 to 7) is clear
    for o in a.items:
        assert abs(o.pos[1]) >= 2.5 + o.size[0] - 1e-12 or not 1 <= o.pos[0] <= 7
    # the obstacles' stream is appended: every other feature's draws are as before
    assert FEATURES[-1] == "obstacles"
    old = np.random.SeedSequence(4).spawn(len(FEATURES) - 1)
    new = feature_generators(4)
    for name, child in zip(FEATURES, old):
        assert new[name].random() == np.random.default_rng(child).random()


def test_wall_is_four_boxes_around_the_window():
    sc = load_scenario("x", ["obstacles_wall.width=8", "obstacles_wall.centre=[4, 0]",
                             "obstacles_wall.gap_size=[2, 1.5]",
                             "obstacles_wall.gap_centre=[0.5, 2]"])
    obs = scenario_obstacles(sc)
    assert obs.names == ("wall_left", "wall_right", "wall_below", "wall_above")
    d, _ = obs.clearance(np.array([[4.0, 0.5, 2.0], [4.0, 1.5, 2.0], [4.0, 0.5, 2.75]]))
    np.testing.assert_allclose(d, [0.75, 0.0, 0.0], atol=1e-12)
    d, _ = obs.clearance(np.array([[4.0, -2.0, 2.0]]))
    assert d[0] < 0  # inside the wall


def test_obstacles_are_geoms_of_the_scene_and_off_is_todays_scene():
    sc = load_scenario("x", ['obstacles=[{kind="cylinder", pos=[4, 3, 1], size=[0.3, 1], '
                             'name="post"}]'])
    scene = Loop.build(sc).scene
    gid = scene.model.geom("post").id
    assert scene.model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert scene.model.geom("leader/envelope").size[0] == pytest.approx(0.325)
    plain = Loop.build(load_scenario("x")).scene.model
    bare = build_scene(QuadrotorParams(), load_scenario("x").initial_positions).model
    assert plain.ngeom == bare.ngeom and "envelope" not in str(
        [plain.geom(i).name for i in range(plain.ngeom)])


def _into_a_box(*extra):
    return load_scenario("x", SHORT + ['obstacles=[{kind="box", pos=[3.5, 0, 2], '
                                       'size=[0.2, 0.2, 0.5], name="crate"}]', *extra])


@pytest.mark.slow
def test_a_drone_into_a_box_ends_the_flight_as_collided_where_mujoco_sees_the_contact():
    sc = _into_a_box()
    loop = Loop.build(sc)
    res = simulate(sc, loop=loop, progress=False)
    assert res.status == "collided"
    assert "touched obstacle 'crate' (box, [obstacles]), its centre at" in res.message
    drone = int(res.message.split()[1])
    m = compute_metrics(res).as_dict()
    assert m["collisions"] >= 1 and m["first_collision_s"] == pytest.approx(res.t[-1])
    assert m["min_clearance_m"] < 0
    # MuJoCo's own contacts at the state the flight stopped in: the leader's envelope on
    # the crate, and no such contact one row before
    model, data = loop.plant.model, loop.plant.data
    mujoco.mj_forward(model, data)
    pairs = {(model.geom(c.geom1).name, model.geom(c.geom2).name)
             for c in data.contact[:data.ncon]}
    name = f"{res.drone_names[drone]}/envelope"
    assert {("crate", name), (name, "crate")} & pairs
    x_before = res.state[-2]
    from quadformation.obstacles.collisions import describe_collision
    assert describe_collision(sc, x_before, res.drone_names) == ""


@pytest.mark.slow
def test_record_mode_counts_collisions_and_flies_on():
    res = simulate(_into_a_box("sim.on_collision=record", "sim.contacts=off"), progress=False)
    assert res.status == "completed" and len(res.t) == 1001
    m = compute_metrics(res).as_dict()
    assert m["collisions"] == 1 and 1.0 < m["first_collision_s"] < 4.0


@pytest.mark.slow
def test_batched_worlds_see_only_their_own_obstacles_and_equal_their_single_flights():
    batched = [f"{k}={v}" for k, v in BATCH_SETTINGS.items()]
    scs = [_into_a_box(*batched), load_scenario("x", SHORT + batched),
           _into_a_box(*batched, "sim.on_collision=record")]
    batch = simulate_batch(scs)
    assert [r.status for r in batch] == ["collided", "completed", "completed"]
    for sc, b in zip(scs, batch):
        alone = simulate(sc, progress=False)
        assert (alone.status, alone.message) == (b.status, b.message)
        for key, arr in alone.arrays().items():
            np.testing.assert_array_equal(b.arrays()[key], arr, err_msg=key)


@pytest.mark.slow
def test_run_exits_3_on_a_collision_and_writes_every_output(tmp_path):
    from quadformation.cli import main

    code = main(["run", "x", "--out", str(tmp_path), "--set", "sim.duration=4",
                 "--set", "sim.final_window=1", "--set", "output.video=false",
                 "--set", 'obstacles=[{kind="box", pos=[3.5, 0, 2], size=[0.2, 0.2, 0.5], '
                 'name="crate"}]'])
    assert code == 3
    import json
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "collided" and metrics["collisions"] == 1
    assert (tmp_path / "trajectory.npz").is_file() and (tmp_path / "scenario.toml").is_file()


def _flown(name, *extra):
    res = simulate(load_scenario(name, list(extra)), progress=False)
    return res, compute_metrics(res).as_dict()


@pytest.mark.slow
def test_the_forest_is_crossed_without_a_collision_with_the_obstacle_term_and_the_filter():
    res, m = _flown("forest")
    assert res.status == "completed" and m["collisions"] == 0 and m["min_clearance_m"] > 0
    res, m = _flown("forest", "formation.k_obs=0", "safety.mode=off")
    assert res.status == "completed" and m["collisions"] > 0  # measured, not hidden


@pytest.mark.slow
def test_the_swap_completes_without_a_collision_with_the_filter_and_collides_without():
    res, m = _flown("swap")
    assert res.status == "completed" and m["collisions"] == 0
    target = np.asarray(res.scenario.formation.offsets) + [0.0, 0.0, 4.5]
    np.testing.assert_allclose(res.state[-1, 1:, 6::2], target, atol=0.01)
    assert m["min_separation_m"] > 2 * 0.325  # envelopes apart
    res, m = _flown("swap", "safety.mode=off")
    assert m["collisions"] > 0


@pytest.mark.slow
def test_the_window_is_met_without_a_collision_and_its_local_minimum_is_measured():
    res, m = _flown("window")
    assert res.status == "completed" and m["collisions"] == 0 and m["min_clearance_m"] > 0
    x_followers = res.state[-1, 1:, 6]
    assert (x_followers < 4.5).sum() >= 2  # the two abreast held behind the wall
    res, m = _flown("window", "formation.k_obs=0", "safety.mode=off")
    assert m["collisions"] > 0
