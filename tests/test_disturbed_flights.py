"""Disturbance features in the closed loop: off is exactly off, draws come from the seed,
and each feature's effect matches its closed form (docs/disturbances.md)."""

import math

import numpy as np
import pytest

from quadformation import disturbances as dist
from quadformation.frames import ANGLES, POS, THETA, Z
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.laws.pdc.law import design_lqr
from quadformation.config.vehicle import QuadrotorParams
from quadformation.results import SimResult
from quadformation.scenario import load_scenario
from quadformation.sim import simulate

SHORT = ["sim.duration=2", "sim.final_window=1", "leader.hold=0.5", "leader.move_time=1.0",
         "leader.goal=[2, 0, 2]"]
HOVER = ["leader.goal=[1, 0, 2]", "sim.final_window=1"]
ZERO_LEVEL = ["wind.mean=[0, 0, 0]", "wind.turbulence='off'", "sensors.position_noise=0.0",
              "sensors.attitude_bias=[0, 0, 0]", "plant.mass=1.0", "plant.inertia=1.0",
              "motors.tau=0.0", "motors.rate_limit=0.0", "links.leader_delay=0.0",
              "links.neighbour_loss=0.0", "aero.body_drag=false", "seed=12345"]
NOISY = ["sensors.position_noise=0.01", "sensors.velocity_noise=0.02",
         "sensors.attitude_noise=0.002", "sensors.rates_noise=0.01",
         "sensors.position_bias=[0.01, -0.02, 0.0]", "wind.turbulence='light'",
         "aero.body_drag=true", "links.neighbour_loss=0.2"]


def fly(name, overrides):
    return simulate(load_scenario(name, overrides), progress=False)


def assert_same_run(a: SimResult, b: SimResult):
    assert a.arrays().keys() == b.arrays().keys()
    for key, arr in a.arrays().items():
        np.testing.assert_array_equal(getattr(b, key), arr, err_msg=key)


def test_every_feature_at_zero_level_flies_bit_identically():
    plain = fly("x", SHORT)
    zero = fly("x", SHORT + ZERO_LEVEL)
    assert_same_run(plain, zero)
    assert zero.measured is None and zero.wind is None


def test_noisy_runs_come_from_the_seed_and_rerun_from_the_resolved_scenario(tmp_path):
    a = fly("x", SHORT + NOISY + ["seed=7"])
    again = fly("x", SHORT + NOISY + ["seed=7"])
    other = fly("x", SHORT + NOISY + ["seed=8"])
    assert_same_run(a, again)
    assert not np.array_equal(a.measured, other.measured)
    a.save(tmp_path)
    rerun = simulate(load_scenario(tmp_path / "scenario.toml"), progress=False)
    assert_same_run(a, rerun)


def test_measured_minus_true_state_has_the_set_statistics():
    res = fly("x", SHORT + ["sensors.position_noise=0.01", "sensors.attitude_noise=0.002",
                            "sensors.position_bias=[0.01, -0.02, 0.0]"])
    err = res.measured - res.state
    pos = err[:, :, POS].reshape(-1, 3)
    n = len(pos)
    np.testing.assert_allclose(pos.mean(axis=0), [0.01, -0.02, 0.0], atol=5 * 0.01 / n**0.5)
    np.testing.assert_allclose(pos.std(axis=0), 0.01, rtol=0.05)
    np.testing.assert_allclose(err[:, :, ANGLES].std(), 0.002, rtol=0.05)
    np.testing.assert_array_equal(err[:, :, 1::2][:, :, 3:], 0.0)  # velocity: no noise set


def test_follower_reference_lags_the_leader_by_exactly_the_delay():
    delay = 5  # control periods of 4 ms
    res = fly("x", SHORT + ["formation.mode=offsets", f"links.leader_delay={delay * 0.004}"])
    offsets = res.scenario.formation_config().offsets
    k = np.arange(delay, len(res.t))
    for i in range(1, res.n_drones):
        np.testing.assert_array_equal(res.ref[k, i][:, POS],
                                      res.state[k - delay, 0][:, POS] + offsets[i - 1])
    # before the first packet arrives, the followers use the leader's first state
    np.testing.assert_array_equal(res.ref[:delay, 1][:, POS],
                                  np.repeat(res.state[:1, 0][:, POS] + offsets[0], delay, 0))


def test_motor_lag_in_flight_is_the_first_order_recursion():
    res = fly("x", SHORT + ["motors.tau=0.03"])
    decay = math.exp(-0.004 / 0.03)
    w, cmd = res.rotor_speed, res.rotor_speed_cmd
    np.testing.assert_allclose(w[1:], cmd[:-1] + (w[:-1] - cmd[:-1]) * decay, rtol=1e-12)
    np.testing.assert_allclose(res.thrust, res.scenario.quadrotor.thrust_coeff * w**2,
                               rtol=1e-12)
    assert np.abs(w - cmd).max() > 1.0  # the lag shows


def test_steady_wind_gives_the_closed_form_tilt():
    """Hovering leader in a 5 m/s wind along x: it leans into the wind by
    atan((1/2 rho C_d A V^2 + K_ft V) / (m g)) (drag plus the linear friction's wind part)."""
    V = 5.0
    res = fly("x", HOVER + ["sim.duration=6", "aero.body_drag=true", f"wind.mean=[{V}, 0, 0]"])
    assert res.status == "completed"
    p = QuadrotorParams()
    force = float(dist.steady_drag(V, p)) + p.Kftx * V
    expected = math.atan2(force, p.mass * p.gravity)
    pitch = -res.state[-250:, 0, THETA].mean()  # nose down into the wind: theta < 0
    assert pitch == pytest.approx(expected, rel=0.02)
    assert math.degrees(expected) == pytest.approx(1.87, abs=0.05)


def test_heavier_plant_sits_low_by_the_pdc_closed_form():
    """+20 % plant mass, controller designed for Table 1: the PDC (no integrator) holds the
    extra weight with its altitude feedback, e_z = -(m_p - m_c) g / sum_i mu_i K_i[u1, z]."""
    res = fly("x", HOVER + ["sim.duration=8", "plant.mass=1.2"])
    p = QuadrotorParams()
    model = TSModel.build(RuleBase.make("paper"), p)
    K = design_lqr(model).K
    mu = model.weights(np.zeros(12))
    k_z = float(mu @ K[:, 0, Z])
    expected = -0.2 * p.mass * p.gravity / k_z
    e_z = res.state[-250:, 0, Z].mean() - 2.0
    assert e_z == pytest.approx(expected, rel=0.01)
    assert -0.25 < expected < -0.23  # 24 cm low: K[u1, z] = 3.98 N/m against 0.95 N


@pytest.mark.slow
def test_formation_under_a_heavier_plant_within_documented_bounds():
    """The x case with +20 % plant mass (docs/disturbances.md, "Measured effects"): the
    leader sits 24 cm low (the closed form above); offsets hold the shape (1.9 cm), the
    potential fields do not (36.6 cm: a follower's standing altitude error can only come from
    the attraction's vertical part, off the leader's plane), the PID's integrator holds it
    (4.1 cm). All complete and keep their distance."""
    from quadformation.metrics import compute_metrics

    bounds = {(): (0.30, 0.40), ("formation.mode=offsets",): (0.0, 0.03),
              ("control.law=pid",): (0.0, 0.05)}
    for extra, (low, high) in bounds.items():
        m = compute_metrics(fly("x", ["plant.mass=1.2", *extra]))
        assert m.status == "completed", extra
        assert low <= m.formation_radius_error_m < high, (extra, m.formation_radius_error_m)
        assert m.min_separation_m > 1.4, extra


@pytest.mark.slow
def test_bundled_gusty_scenario_completes():
    from quadformation.metrics import compute_metrics

    res = fly("gusty", [])
    m = compute_metrics(res)
    assert m.status == "completed"
    assert res.wind is not None and np.abs(res.wind).max() > 3.0
    assert m.formation_radius_error_m < 0.10 and m.neighbour_distance_error_m < 0.10
    assert m.min_separation_m > 0.5
