"""The paper's four cases flown end to end on MuJoCo, against the issue's thresholds.

Nothing the thresholds depend on is shortened: the bundled files run at full length.
"""

import numpy as np
import pytest

from quadformation.metrics import compute_metrics, leader_distances
from quadformation.scenario import load_scenario
from quadformation.sim import simulate


def fly(name, overrides=()):
    sc = load_scenario(name, list(overrides))
    res = simulate(sc, progress=False)
    return res, compute_metrics(res)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["x", "xy", "xyz", "sine"])
def test_paper_case_meets_the_thresholds(name):
    res, m = fly(name)
    assert m.status == "completed"
    assert m.sim_time_s == pytest.approx(res.scenario.sim.duration)
    assert m.final_window_s == 5.0
    assert m.formation_radius_error_m <= 0.05
    assert m.neighbour_distance_error_m <= 0.10
    assert m.min_separation_m >= 0.5
    assert m.rotor_saturation_fraction == 0.0
    assert m.max_tilt_deg < 30.0  # inside the T-S envelope
    if name != "sine":
        assert m.leader_final_error_m <= 0.05
    # the leader really travelled the paper's path
    start = res.scenario.leader.start
    travelled = np.linalg.norm(res.positions[:, 0] - start, axis=-1).max()
    assert travelled > 5.0


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 6])
def test_larger_formation_holds_its_polygon(n):
    # followers start on a perturbed polygon; the leader flies the x path
    rng = np.random.default_rng(n)
    from quadformation.formation import neighbour_distance, polygon_offsets

    start = np.array([1.0, 0.0, 2.0])
    foll = start + polygon_offsets(1.5, n) + rng.uniform(-0.15, 0.15, size=(n, 3)) * [1, 1, 0]
    rows = ", ".join(f"[{a:.4f}, {b:.4f}, {c:.4f}]" for a, b, c in foll)
    res, m = fly("x", [f"formation.followers=[{rows}]"])
    d = neighbour_distance(1.5, n)
    assert m.n_followers == n
    assert m.neighbour_distance_m == pytest.approx(d)
    assert m.status == "completed"
    assert m.formation_radius_error_m <= 0.05
    assert m.neighbour_distance_error_m <= 0.10
    assert m.min_separation_m >= 0.5
    # a regular polygon: the angles around the leader are evenly spread
    rel = res.positions[-1, 1:] - res.positions[-1, 0]
    ang = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    np.testing.assert_allclose(gaps, 2 * np.pi / n, atol=0.05)


@pytest.mark.slow
def test_offsets_mode_flies_the_eq27_formation():
    res, m = fly("x", ["formation.mode=offsets"])
    assert m.status == "completed"
    off = res.scenario.formation_config().offsets
    final = res.positions[-1]
    np.testing.assert_allclose(final[1:] - final[0], off, atol=0.02)
    np.testing.assert_allclose(leader_distances(res.positions)[-1], 1.5, atol=0.02)
    # the default polygon keeps the followers' order around the leader: nobody crosses
    assert m.min_separation_m >= 1.0
    assert m.max_tilt_deg < 15.0


@pytest.mark.slow
def test_vertical_reference_is_tracked_without_lag():
    _, on = fly("x", ["leader.goal=[1, 0, 8]"])
    _, off = fly("x", ["leader.goal=[1, 0, 8]", "leader.feedforward=false"])
    assert on.leader_tracking_rmse_m < 0.002  # m z_ddot_ref in the thrust
    assert off.leader_tracking_rmse_m > 0.02
    assert on.leader_final_error_m < 0.01 and on.status == "completed"


@pytest.mark.slow
def test_headings_outside_the_paper_rule_base_are_refused_and_a_full_circle_flies():
    from quadformation.errors import ScenarioError
    from quadformation.sim import Loop

    with pytest.raises(ScenarioError, match=r"yaw_deg = 180.*centres_deg"):
        Loop.build(load_scenario("x", ["leader.yaw_deg=180"]))
    # yaw rules every 60 deg around the circle, tilt rules at hover: 180 deg holds
    centres = [[0, 0, y] for y in (-120, -60, 0, 60, 120, 180)]
    centres += [[-30, 0, 0], [30, 0, 0], [0, -30, 0], [0, 30, 0]]
    rows = ", ".join(str(c) for c in centres)
    res, m = fly("x", ["leader.yaw_deg=180", "fuzzy.rule_base=custom",
                       f"fuzzy.centres_deg=[{rows}]"])
    assert m.status == "completed"
    assert m.formation_radius_error_m <= 0.05 and m.leader_final_error_m <= 0.05
    np.testing.assert_allclose(np.abs(res.state[-1, :, 4]), np.pi, atol=0.01)


@pytest.mark.slow
def test_runs_are_reproducible():
    a, _ = fly("x", ["sim.duration=4.0", "sim.final_window=1.0"])
    b, _ = fly("x", ["sim.duration=4.0", "sim.final_window=1.0"])
    np.testing.assert_array_equal(a.state, b.state)
