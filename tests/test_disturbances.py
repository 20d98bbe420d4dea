"""Disturbance models: sections, seeds, and the tables computed ahead of the loop.

Statistics are checked against the closed forms they must reproduce (Dryden spectra and
variances, 1 - cos gusts, Gaussian moments, binomial loss fractions) with tolerances of
several standard errors of the estimate.
"""

import math

import numpy as np
import pytest
import scipy.signal

from quadformation import disturbances as dist
from quadformation.errors import ParameterError
from quadformation.frames import ANGLES, POS, RATES, VEL
from quadformation.config.vehicle import QuadrotorParams


def fresh(seed=0, feature="wind"):
    return dist.feature_generators(seed)[feature]


def state_of(rng):
    return rng.bit_generator.state


# --- seeds -------------------------------------------------------------------------

def test_feature_generators_are_fixed_per_name_and_independent():
    gens = dist.feature_generators(7)
    assert tuple(gens) == dist.FEATURES
    again = dist.feature_generators(7)
    draws = {k: g.standard_normal(4) for k, g in gens.items()}
    for k, g in again.items():
        np.testing.assert_array_equal(g.standard_normal(4), draws[k])
    values = np.array(list(draws.values()))
    assert len({tuple(v) for v in values}) == len(values)  # one stream per feature
    other = dist.feature_generators(8)["wind"].standard_normal(4)
    assert not np.array_equal(other, draws["wind"])


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_feature_generators_reject_bad_seeds(seed):
    with pytest.raises(ParameterError, match="seed"):
        dist.feature_generators(seed)


# --- wind: zero level, gusts ---------------------------------------------------------

T_GRID = np.arange(0, 2001) * 0.004  # 8 s at 250 Hz


def test_wind_off_is_exact_zeros_without_draws():
    rng = fresh()
    before = state_of(rng)
    table = dist.wind_table(dist.WindSection(), T_GRID, 4, rng)
    assert table.shape == (len(T_GRID), 4, 3) and table.dtype == np.float64
    assert not table.any()
    assert state_of(rng) == before
    # Mean wind and gusts alone draw nothing either: only turbulence is random.
    dist.wind_table(dist.WindSection(mean=[1.0, 2.0, 0.0], gust_start=[1.0],
                                     gust_duration=[1.0], gust_amplitude=[2.0],
                                     gust_direction=[[1.0, 0.0, 0.0]]), T_GRID, 4, rng)
    assert state_of(rng) == before


def test_constant_wind_is_the_mean_everywhere():
    table = dist.wind_table(dist.WindSection(mean=[3.0, -1.0, 0.5]), T_GRID, 3, fresh())
    np.testing.assert_array_equal(table, np.broadcast_to([3.0, -1.0, 0.5], table.shape))


def test_gust_has_its_one_minus_cos_shape_start_duration_and_peak():
    start, duration, amplitude = 2.0, 1.6, 4.0
    cfg = dist.WindSection(gust_start=[start], gust_duration=[duration],
                           gust_amplitude=[amplitude], gust_direction=[[0.0, 2.0, 0.0]])
    table = dist.wind_table(cfg, T_GRID, 2, fresh())
    np.testing.assert_array_equal(table[:, 0], table[:, 1])
    assert not table[:, :, [0, 2]].any()  # along the normalized direction +y only
    speed = table[:, 0, 1]
    inside = (T_GRID >= start) & (T_GRID <= start + duration)
    assert not speed[~inside].any()
    # (A/2)(1 - cos 2 pi s) = A sin^2(pi s): an independent form of the same profile.
    s = (T_GRID[inside] - start) / duration
    np.testing.assert_allclose(speed[inside], amplitude * np.sin(np.pi * s) ** 2, atol=1e-12)
    k_peak = np.argmax(speed)
    assert T_GRID[k_peak] == pytest.approx(start + duration / 2)
    assert speed[k_peak] == pytest.approx(amplitude)
    assert speed[np.searchsorted(T_GRID, start)] == pytest.approx(0.0, abs=1e-12)


def test_gusts_add_to_the_mean_and_to_each_other():
    cfg = dist.WindSection(mean=[1.0, 0.0, 0.0], gust_start=[1.0, 1.0],
                           gust_duration=[2.0, 2.0], gust_amplitude=[2.0, 3.0],
                           gust_direction=[[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    table = dist.wind_table(cfg, np.array([0.0, 2.0, 4.0]), 1, fresh())
    np.testing.assert_allclose(table[:, 0], [[1, 0, 0], [3, 0, -3], [1, 0, 0]], atol=1e-12)


# --- wind: Dryden turbulence ------------------------------------------------------------

def test_presets_follow_mil_f_8785c():
    # h = 5 m = 16.404 ft: 0.177 + 0.000823 h = 0.19050; worked by hand.
    p = dist.dryden_params(dist.WindSection(turbulence="moderate", altitude=5.0))
    assert p.sigma_w == pytest.approx(0.1 * 30 * 0.514444, rel=1e-9)
    assert p.sigma_u == pytest.approx(2.99583, rel=1e-4)
    assert p.sigma_v == p.sigma_u
    assert p.L_w == 5.0
    assert p.L_u == pytest.approx(119.97 * 0.3048, rel=1e-4)
    assert p.L_v == p.L_u
    # At 1000 ft the factor is exactly 1: sigma_u = sigma_w and L_u = L_w = h.
    top = dist.dryden_params(dist.WindSection(turbulence="severe", altitude=304.8))
    assert top.sigma_u == pytest.approx(top.sigma_w, rel=1e-12)
    assert top.sigma_w == pytest.approx(4.5 * 0.514444, rel=1e-9)
    assert top.L_u == pytest.approx(304.8, rel=1e-12)
    light = dist.dryden_params(dist.WindSection(turbulence="light", altitude=5.0))
    assert light.sigma_u == pytest.approx(p.sigma_u / 2, rel=1e-12)
    # Given values replace the computed ones.
    mixed = dist.dryden_params(dist.WindSection(turbulence="light", sigma_w=0.3, L_u=12.0))
    assert (mixed.sigma_w, mixed.L_u, mixed.sigma_u) == (0.3, 12.0, light.sigma_u)
    assert dist.dryden_params(dist.WindSection()) is None


@pytest.mark.parametrize("component", ["u", "v", "w"])
def test_dryden_psd_integrates_to_the_variance_and_matches_its_filter(component):
    sigma, length, speed = 1.3, 7.0, 4.0
    omega = np.geomspace(1e-4, 1e4, 200001)
    psd = dist.dryden_psd(omega, sigma, length, speed, component)
    assert np.trapezoid(psd, omega) == pytest.approx(sigma**2, rel=2e-3)
    num, den = dist.dryden_transfer_function(sigma, length, speed, component)
    _, h = scipy.signal.freqs(num, den, worN=omega[::1000])
    np.testing.assert_allclose(np.abs(h) ** 2, psd[::1000], rtol=1e-10)


def test_discrete_dryden_model_is_stationary_with_variance_sigma_squared():
    p = dist.DrydenParams(sigma_u=1.0, sigma_v=0.7, sigma_w=0.4, L_u=20.0, L_v=9.0, L_w=3.0,
                          airspeed=5.0)
    for dt in (0.001, 0.004, 0.1, 2.0):
        Ad, Sq, C, S0 = dist.dryden_discrete(p, dt)
        P = S0 @ S0.T
        np.testing.assert_allclose(Ad @ P @ Ad.T + Sq @ Sq.T, P, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.diag(C @ P @ C.T), p.sigmas**2, rtol=1e-9)
        # The u filter's sampled autocorrelation is exp(-V dt / L).
        assert Ad[0, 0] == pytest.approx(math.exp(-p.airspeed * dt / p.L_u), rel=1e-12)


def _check_dryden_statistics(n_samples, n_fields, seed):
    """Welch estimate of a long draw against the analytic spectra, band by band.

    Each band's tolerance is 4.5 standard errors of its mean periodogram: n_fields x
    (segments) averages per bin, adjacent bins of the Hann window counted as half
    independent.
    """
    cfg = dist.WindSection(turbulence="custom", sigma_u=1.5, sigma_v=1.0, sigma_w=0.6,
                           L_u=5.0, L_v=4.0, L_w=2.0, airspeed=10.0, field="per_drone")
    dt, nperseg = 0.01, 2048
    t = np.arange(n_samples) * dt
    table = dist.wind_table(cfg, t, n_fields, fresh(seed))  # no mean: world axes = u, v, w
    p = dist.dryden_params(cfg)
    # Correlation times L / V of 0.2 to 0.5 s: the variance estimate is good to ~1.5 %
    # over 2^15 samples of 16 fields.
    np.testing.assert_allclose(table.var(axis=(0, 1)), p.sigmas**2,
                               rtol=6 * math.sqrt(0.5 * 2 / (n_samples * dt * n_fields)))
    f, pxx = scipy.signal.welch(table, fs=1 / dt, nperseg=nperseg, axis=0)
    pxx = pxx.mean(axis=1)  # (F, 3) averaged over the independent fields
    n_avg = n_fields * (2 * n_samples // nperseg - 1)
    bands = np.geomspace(0.25, 5.0, 7)
    for c, comp in enumerate("uvw"):
        analytic = 2 * np.pi * dist.dryden_psd(2 * np.pi * f, p.sigmas[c], p.lengths[c],
                                               p.airspeed, comp)
        for lo, hi in zip(bands[:-1], bands[1:]):
            sel = (f >= lo) & (f < hi)
            ratio = pxx[sel, c].mean() / analytic[sel].mean()
            tol = 4.5 / math.sqrt(n_avg * sel.sum() / 2)
            assert ratio == pytest.approx(1.0, abs=tol), (comp, lo, hi, tol)


def test_turbulence_has_the_dryden_psd_and_variance():
    _check_dryden_statistics(2**15, 16, seed=3)


@pytest.mark.slow
def test_turbulence_has_the_dryden_psd_and_variance_long_draw():
    _check_dryden_statistics(2**18, 32, seed=4)


def test_shared_field_is_equal_across_drones_and_per_drone_is_not():
    t = np.arange(500) * 0.004
    shared = dist.wind_table(dist.WindSection(turbulence="light"), t, 3, fresh())
    np.testing.assert_array_equal(shared[:, 0], shared[:, 2])
    own = dist.wind_table(dist.WindSection(turbulence="light", field="per_drone"), t, 3,
                          fresh())
    assert not np.allclose(own[:, 0], own[:, 1])


def test_turbulence_u_lies_along_the_horizontal_mean_wind():
    cfg = dist.WindSection(mean=[0.0, 2.0, 0.0], turbulence="custom", sigma_u=2.0,
                           sigma_v=0.0, sigma_w=0.0, L_u=2.0, airspeed=10.0,
                           field="per_drone")
    table = dist.wind_table(cfg, np.arange(4000) * 0.01, 8, fresh(5)) - [0.0, 2.0, 0.0]
    assert not table[:, :, [0, 2]].any()
    assert table[:, :, 1].std() == pytest.approx(2.0, rel=0.1)
    axes = dist.turbulence_axes(np.array([1.0, 1.0, 5.0]))
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(axes[:, 0], [2**-0.5, 2**-0.5, 0.0])
    assert np.linalg.det(axes) == pytest.approx(1.0)  # right-handed: v to the left of u


def test_wind_tables_repeat_with_the_seed_and_change_with_it():
    cfg = dist.WindSection(turbulence="moderate", field="per_drone")
    a = dist.wind_table(cfg, T_GRID, 4, fresh(11))
    np.testing.assert_array_equal(a, dist.wind_table(cfg, T_GRID, 4, fresh(11)))
    assert not np.allclose(a, dist.wind_table(cfg, T_GRID, 4, fresh(12)))


def test_wind_table_needs_evenly_spaced_times():
    with pytest.raises(ParameterError, match="evenly spaced"):
        dist.wind_table(dist.WindSection(turbulence="light"), np.array([0.0, 0.1, 0.3]), 1,
                        fresh())


# --- sensors -------------------------------------------------------------------------------

def test_sensor_zero_level_is_exact_zeros_without_draws():
    rng = fresh(feature="sensors")
    before = state_of(rng)
    table = dist.sensor_noise_table(dist.SensorsSection(), 50, 3, rng)
    assert table.shape == (50, 3, 12) and not table.any()
    assert state_of(rng) == before


def test_sensor_noise_has_the_set_bias_and_std_in_its_groups():
    cfg = dist.SensorsSection(attitude_noise=0.01, rates_noise=0.05, position_noise=0.02,
                              velocity_noise=0.0, position_bias=[0.1, -0.2, 0.3],
                              attitude_bias=[0.0, 0.0, 0.05])
    T, n = 20000, 4
    table = dist.sensor_noise_table(cfg, T, n, fresh(feature="sensors"))
    std = {"attitude": 0.01, "rates": 0.05, "position": 0.02}
    bias = np.zeros(12)
    bias[POS] = [0.1, -0.2, 0.3]
    bias[ANGLES[2]] = 0.05
    flat = table.reshape(-1, 12)
    for group, idx in (("attitude", ANGLES), ("rates", RATES), ("position", POS)):
        se = std[group] / math.sqrt(T * n)
        np.testing.assert_allclose(flat[:, idx].mean(axis=0), bias[idx], atol=5 * se)
        np.testing.assert_allclose(flat[:, idx].std(axis=0), std[group], rtol=0.02)
    # A group at zero level is exactly its bias.
    np.testing.assert_array_equal(flat[:, VEL], 0.0)


def test_drawn_bias_is_constant_in_time_with_the_set_spread_and_kept_when_noise_is_added():
    cfg = dist.SensorsSection(velocity_bias_std=0.2, velocity_bias=[1.0, 0.0, 0.0])
    table = dist.sensor_noise_table(cfg, 5, 5000, fresh(feature="sensors"))
    np.testing.assert_array_equal(table[0], table[4])
    drawn = table[0][:, VEL]
    np.testing.assert_allclose(drawn.mean(axis=0), [1.0, 0.0, 0.0], atol=5 * 0.2 / 70)
    np.testing.assert_allclose(drawn.std(axis=0), 0.2, rtol=0.05)
    assert not table[0][:, POS].any()
    noisy = dist.SensorsSection(velocity_bias_std=0.2, velocity_bias=[1.0, 0.0, 0.0],
                                position_noise=0.1)
    with_noise = dist.sensor_noise_table(noisy, 5, 5000, fresh(feature="sensors"))
    np.testing.assert_array_equal(with_noise[:, :, VEL], table[:, :, VEL])


def test_turning_wind_on_does_not_change_the_sensor_draws():
    cfg = dist.SensorsSection(position_noise=0.01)
    alone = dist.sensor_noise_table(cfg, 100, 4, dist.feature_generators(2)["sensors"])
    gens = dist.feature_generators(2)
    dist.wind_table(dist.WindSection(turbulence="severe"), T_GRID, 4, gens["wind"])
    beside = dist.sensor_noise_table(cfg, 100, 4, gens["sensors"])
    np.testing.assert_array_equal(alone, beside)
    other_seed = dist.sensor_noise_table(cfg, 100, 4, dist.feature_generators(3)["sensors"])
    assert not np.allclose(alone, other_seed)


# --- links ---------------------------------------------------------------------------------

DT = 0.004


def test_links_at_zero_level_are_exactly_k_without_draws():
    rng = fresh(feature="links")
    before = state_of(rng)
    table = dist.link_table(dist.LinksSection(), 40, 4, rng, dt=DT)
    assert table.dtype == np.int32 and table.shape == (40, 4, 4)
    np.testing.assert_array_equal(table, np.broadcast_to(np.arange(40)[:, None, None],
                                                         (40, 4, 4)))
    assert state_of(rng) == before


def test_link_table_lags_by_exactly_the_delay():
    cfg = dist.LinksSection(leader_delay=0.02, neighbour_delay=0.012)
    T, n = 60, 4
    table = dist.link_table(cfg, T, n, fresh(feature="links"), dt=DT)
    k = np.arange(T)
    for i in range(1, n):
        np.testing.assert_array_equal(table[:, i, 0], np.maximum(k - 5, 0))
        np.testing.assert_array_equal(table[:, i, i], k)
        for j in range(1, n):
            if j != i:
                np.testing.assert_array_equal(table[:, i, j], np.maximum(k - 3, 0))
    np.testing.assert_array_equal(table[:, 0, :], np.broadcast_to(k[:, None], (T, n)))


@pytest.mark.parametrize(("delay", "samples"), [(0.0, 0), (0.02, 5), (0.021, 5),
                                                (0.0229, 6), (0.002, 1)])
def test_delays_round_to_whole_control_periods(delay, samples):
    assert dist.delay_samples(delay, DT) == samples


def test_a_delay_below_half_a_period_is_an_error():
    with pytest.raises(ParameterError, match="leader_delay"):
        dist.link_table(dist.LinksSection(leader_delay=0.001), 10, 2, fresh(), dt=DT)


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_lost_packets_hold_the_last_received_with_the_set_frequency(p):
    cfg = dist.LinksSection(leader_delay=0.008, leader_loss=p, neighbour_loss=p)
    T, n, lag = 6000, 4, 2
    table = dist.link_table(cfg, T, n, fresh(feature="links"), dt=DT)
    k = np.arange(T)
    held_fractions = []
    for i in range(1, n):
        for j in range(n):
            if j == i:
                continue
            col = table[:, i, j].astype(int)
            d = lag if j == 0 else 0
            fresh_sample = col[d:] == k[d:] - d
            # Each update either receives the packet sent d updates ago or holds the last.
            assert np.all(fresh_sample[1:] | (col[d + 1:] == col[d:-1]))
            assert np.all(np.diff(col) >= 0) and np.all(col <= np.maximum(k - d, 0))
            held_fractions.append(1 - fresh_sample[1:].mean())
    se = math.sqrt(p * (1 - p) / T)
    np.testing.assert_allclose(held_fractions, p, atol=5 * se)
    # Receivers lose packets independently.
    assert not np.array_equal(table[:, 1, 0], table[:, 2, 0])


def test_link_tables_repeat_with_the_seed_and_change_with_it():
    cfg = dist.LinksSection(leader_loss=0.3)
    a = dist.link_table(cfg, 200, 3, fresh(1, "links"), dt=DT)
    np.testing.assert_array_equal(a, dist.link_table(cfg, 200, 3, fresh(1, "links"), dt=DT))
    assert not np.array_equal(a, dist.link_table(cfg, 200, 3, fresh(2, "links"), dt=DT))


# --- plant, motors ---------------------------------------------------------------------------

def test_plant_at_factors_one_is_the_controllers_model():
    q = QuadrotorParams()
    assert dist.plant_params(q, dist.PlantSection()) is q


def test_plant_factors_scale_the_named_parameters():
    q = QuadrotorParams()
    plant = dist.PlantSection(mass=1.2, inertia=1.1, inertia_axes=[1.0, 1.0, 0.9],
                              thrust_coeff=0.95, arm_length=1.05, friction=2.0)
    p = dist.plant_params(q, plant)
    assert p.mass == pytest.approx(0.486 * 1.2)
    assert (p.Ix, p.Iy, p.Iz) == pytest.approx((q.Ix * 1.1, q.Iy * 1.1, q.Iz * 0.99))
    assert p.thrust_coeff == pytest.approx(q.thrust_coeff * 0.95)
    assert p.arm_length == pytest.approx(q.arm_length * 1.05)
    assert p.Kftz == pytest.approx(q.Kftz * 2) and p.Kfax == pytest.approx(q.Kfax * 2)
    assert (p.drag_coeff, p.rotor_inertia, p.max_rotor_speed) == (
        q.drag_coeff, q.rotor_inertia, q.max_rotor_speed)


def test_a_plant_that_cannot_hover_is_an_error_naming_the_section():
    with pytest.raises(ParameterError, match=r"\[plant\].*max_rotor_speed"):
        dist.plant_params(QuadrotorParams(), dist.PlantSection(mass=5.0))


def test_motor_lag_steps_follow_one_minus_exp():
    tau, dt = 0.03, 0.001
    alpha = dist.motor_lag_coefficient(tau, dt)
    omega, out = 0.0, []
    for _ in range(200):
        omega += alpha * (1.0 - omega)
        out.append(omega)
    t = dt * np.arange(1, 201)
    np.testing.assert_allclose(out, 1 - np.exp(-t / tau), rtol=1e-12)
    np.testing.assert_allclose(dist.motor_step_response(t, tau), 1 - np.exp(-t / tau))
    assert dist.motor_lag_coefficient(0.0, dt) == 1.0
    assert not dist.MotorsSection().active and dist.MotorsSection(tau=0.03).active


# --- body drag ----------------------------------------------------------------------------

def test_steady_drag_and_tilt_closed_forms():
    drag = QuadrotorParams()
    np.testing.assert_allclose(dist.steady_drag(np.array([2.0, 5.0, 10.0]), drag),
                               [0.0245, 0.153125, 0.6125], rtol=1e-12)
    tilt = dist.hover_tilt(5.0, drag)
    assert math.degrees(tilt) == pytest.approx(math.degrees(math.atan(0.153125 / 4.76766)))
    force = dist.body_drag_force(np.array([[-5.0, 0.0, 0.0], [3.0, 4.0, 0.0]]), drag)
    np.testing.assert_allclose(force[0], [0.153125, 0.0, 0.0], rtol=1e-12)
    np.testing.assert_allclose(force[1], -0.5 * 1.225 * 0.01 * 5.0 * np.array([3, 4, 0]))


def test_hover_tilt_balances_thrust_drag_and_weight():
    """Pitch the drone by the predicted tilt; thrust + drag + weight must then be zero."""
    drag = QuadrotorParams(drag_area_z=0.01)  # tilt-independent drag area: the closed form is exact
    m, g, wind = 0.486, 9.81, 8.0
    theta = -float(dist.hover_tilt(wind, drag))  # nose into the wind
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # body to world, pitch about y
    v_rel_world = -np.array([wind, 0.0, 0.0])  # drone at rest, air moving towards +x
    drag_world = R @ dist.body_drag_force(R.T @ v_rel_world, drag)
    thrust = (m * g - drag_world[2]) / c
    total = R @ [0, 0, thrust] + drag_world + [0, 0, -m * g]
    np.testing.assert_allclose(total, 0.0, atol=1e-12)


# --- section validation -------------------------------------------------------------------

@pytest.mark.parametrize(("kwargs", "match"), [
    ({"gust_start": [1.0], "gust_duration": [1.0], "gust_amplitude": [1.0]},
     "gust_direction has 0 entries"),
    ({"gust_start": [1.0], "gust_duration": [0.0], "gust_amplitude": [1.0],
      "gust_direction": [[1, 0, 0]]}, r"gust_duration\[0\] = 0.0: must be > 0"),
    ({"gust_start": [1.0], "gust_duration": [1.0], "gust_amplitude": [1.0],
      "gust_direction": [[0, 0, 0]]}, "zero vector"),
    ({"turbulence": "custom", "sigma_u": 1.0}, "needs sigma_u, sigma_v and sigma_w"),
    ({"turbulence": "gale"}, "accepted values are 'off', 'light'"),
    ({"sigma_w": 1.0}, "turbulence = 'off'"),
    ({"altitude": 1.0}, r"altitude = 1.0: must be >= 3.048 \(m\)"),
    ({"mean": [1.0, 2.0]}, "three numbers"),
])
def test_wind_section_errors_name_the_key_and_what_is_accepted(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        dist.WindSection(**kwargs)


def test_other_sections_check_their_values():
    with pytest.raises(ParameterError, match=r"\[links\] leader_loss = 1.0: must be in"):
        dist.LinksSection(leader_loss=1.0)
    with pytest.raises(ParameterError, match=r"\[sensors\] position_noise"):
        dist.SensorsSection(position_noise=-0.1)
    with pytest.raises(ParameterError, match=r"\[plant\] mass"):
        dist.PlantSection(mass=0.0)
    with pytest.raises(ParameterError, match=r"\[motors\] tau"):
        dist.MotorsSection(tau=math.inf)


def test_sections_at_defaults_are_inactive_and_carry_the_schema_metadata():
    import dataclasses
    for name, cls in dist.SECTIONS.items():
        section = cls()
        assert not section.active, name
        for f in dataclasses.fields(cls):
            assert {"unit", "doc", "kind", "choices", "gt", "ge", "le"} <= set(f.metadata)
            assert f.metadata["kind"] in ("float", "optfloat", "int", "bool", "str", "vec3",
                                          "matrix3", "floats")


@pytest.mark.parametrize("cfg", [
    dist.WindSection(),
    dist.WindSection(turbulence="moderate", mean=[2.0, 1.0, 0.0], L_w=4.0),
    dist.WindSection(turbulence="custom", sigma_u=1.0, sigma_v=0.5, sigma_w=0.2),
])
def test_resolved_wind_reloads_to_the_same_tables(cfg):
    import tomllib

    import tomli_w

    text = tomli_w.dumps(dist.resolved_section(cfg))
    again = dist.WindSection(**tomllib.loads(text))
    assert not any(isinstance(v, float) and math.isnan(v)
                   for v in dist.resolved_section(again).values())
    assert dist.dryden_params(again) == dist.dryden_params(cfg)
    np.testing.assert_array_equal(dist.wind_table(again, T_GRID, 2, fresh(9)),
                                  dist.wind_table(cfg, T_GRID, 2, fresh(9)))


def test_vector_errors_name_the_element():
    with pytest.raises(ParameterError, match=r"inertia_axes\[1\] = 0.0: must be > 0"):
        dist.PlantSection(inertia_axes=[1.0, 0.0, 1.0])


def _schema_rows(cls):
    import dataclasses
    rows = []
    for f in dataclasses.fields(cls):
        m = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if isinstance(default, float) and math.isnan(default):
            default = "computed"
        accepted = [f"{text} {m[k]:g}" for k, text in (("gt", ">"), ("ge", ">="), ("le", "<="))
                    if m.get(k) is not None]
        if m.get("choices"):
            accepted.append(" / ".join(m["choices"]))
        rows.append(f"| `{f.name}` | {default} | {m['unit']} | {m['kind']} | "
                    f"{', '.join(accepted)} | {m['doc']} |")
    return rows


def test_docs_list_every_key_as_the_schema_has_it_and_the_drag_table():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "disturbances.md").read_text(
        encoding="utf-8")
    for name, cls in dist.SECTIONS.items():
        assert f"### [{name}]" in text
        for row in _schema_rows(cls):
            assert row in text, row
    drag = QuadrotorParams()
    for v in (2.0, 5.0, 10.0):
        force = float(dist.steady_drag(v, drag))
        tilt = math.degrees(float(dist.hover_tilt(v, drag)))
        assert f"| {v:g} m/s | {force:.3g} N | {tilt:.2f}° |" in text
