import numpy as np

from quadformation.mixer import Mixer


def test_eq3_matrix_as_printed(params):
    b, d = params.thrust_coeff, params.drag_coeff
    M = np.array([[b, b, b, b], [0, -b, 0, b], [-b, 0, b, 0], [d, -d, d, -d]])
    w = np.array([190.0, 200.0, 210.0, 205.0])
    np.testing.assert_allclose(Mixer(params).inputs_from_speeds(w), M @ w**2, rtol=1e-12)


def test_round_trip_inside_limits(params, rng):
    mixer = Mixer(params)
    f = rng.uniform(0.2, 0.9, size=(30, 4)) * mixer.max_thrust
    res = mixer.mix(mixer.inputs(f))
    np.testing.assert_allclose(res.thrust, f, rtol=1e-12)
    np.testing.assert_allclose(res.rotor_speed, np.sqrt(f / params.thrust_coeff))
    assert not res.saturated.any()


def test_saturation_is_reported_not_hidden(params):
    mixer = Mixer(params)
    u = np.array([[params.hover_thrust, 0.0, 0.0, 0.0],      # fine
                  [params.hover_thrust, 5.0, 0.0, 0.0],      # rotor 2 would go negative
                  [30.0, 0.0, 0.0, 0.0]])                     # above b w_max^2 on all
    res = mixer.mix(u)
    assert not res.saturated[0].any()
    assert res.saturated[1, 1] and not res.saturated[1, 3]
    assert res.saturated[2].all()
    assert (res.thrust >= 0).all() and (res.thrust <= mixer.max_thrust).all()
    assert np.isfinite(res.rotor_speed).all()
