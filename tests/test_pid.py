"""The cascaded PID baseline (quadformation/laws/pid/, control.law = "pid").

* the compiled kernel equals its un-compiled self on random inputs, NaN and inf included;
* closed forms: exact hover command, the outer loop's desired tilt from a position error
  (and its yaw rotation and tilt limit), the reference's attitude returned exactly by the
  acceleration feedforward;
* MuJoCo flights: a 1 m altitude step equals the z loop's closed-form third-order response
  s^3 + d s^2 + p s + i; the integrator removes the altitude error of a 20 % heavier plant,
  which without it is the closed form (M - m) g / (m p); a 1 m step in x settles within
  the time docs/control.md states; the paper's x case holds the formation.
"""

import dataclasses
import math

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from quadformation.errors import ParameterError, ScenarioError
from quadformation.jit import uncompiled
from quadformation.metrics import compute_metrics
from quadformation.config.vehicle import QuadrotorParams
from quadformation.laws.pid.law import LOG_FIELDS, STATE_FIELDS, PIDController, PIDGains, pid_update
from quadformation.references import attitude_for_acceleration
from quadformation.scenario import load_scenario
from quadformation.sim import Loop, simulate

PARAMS = QuadrotorParams()
DT = 0.004
GAINS = PIDGains()
#: every term switched on (rate I and D, no feedforward) to exercise every branch
BUSY = PIDGains(rate_i=30.0, rate_d=0.05, yaw_rate_i=10.0, yaw_rate_d=0.02,
                attitude_feedforward=False)
CONTROLLERS = [PIDController(PARAMS, GAINS, dt=DT), PIDController(PARAMS, BUSY, dt=DT)]
PY_UPDATE = uncompiled(pid_update)

#: documented in docs/control.md (1 m step in x, default gains, MuJoCo, 250 Hz)
STEP_SETTLE_S = 11.0  # s, within 2 cm of the goal for good (measured 10.2 s)
STEP_OVERSHOOT = 0.139  # m (13.9 %): the integrator's zero; the linear x loop predicts 13.8 %


def _run(update, law, state, x, ref, ff):
    u, log = np.empty(4), np.empty(law.log_size)
    update(law.params, state, x, ref, ff, u, log)
    return u, log


special = st.sampled_from([math.nan, math.inf, -math.inf])
entries = st.one_of(st.floats(-50.0, 50.0), st.floats(-1e3, 1e3), special)
#: mostly finite vectors: a special value in a few entries at most
vec12 = hnp.arrays(float, 12, elements=st.floats(-3.0, 3.0)) | hnp.arrays(float, 12,
                                                                           elements=entries)
vec10 = hnp.arrays(float, 10, elements=st.floats(-5.0, 5.0)) | hnp.arrays(float, 10,
                                                                           elements=entries)


@pytest.mark.slow  # 200 hypothesis examples of the PID kernel (4 s); the full suite runs them
@settings(max_examples=200, deadline=None)
@given(x=vec12, ref=vec12, state=vec10, ff=st.floats(-20.0, 20.0) | special,
       which=st.sampled_from([0, 1]))
def test_compiled_equals_uncompiled(x, ref, state, ff, which):
    law = CONTROLLERS[which].law()
    s_fast, s_py = state.copy(), state.copy()
    u_fast, log_fast = _run(law.update, law, s_fast, x, ref, ff)
    u_py, log_py = _run(PY_UPDATE, law, s_py, x, ref, ff)
    np.testing.assert_allclose(u_fast, u_py, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(log_fast, log_py, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s_fast, s_py, rtol=1e-12, atol=1e-12)
    finite = np.isfinite(x).all() and np.isfinite(ref).all() and np.isfinite(state).all() \
        and math.isfinite(ff)
    if finite:
        assert np.isfinite(u_fast).all() and np.isfinite(s_fast).all()
    else:  # NaN out, state untouched
        assert np.isnan(u_fast).all() and np.isnan(log_fast).all()
        np.testing.assert_array_equal(s_fast, state)


def hover(pos=(1.0, 0.0, 2.0), psi=0.0):
    x = np.zeros(12)
    x[[6, 8, 10]] = pos
    x[4] = psi
    return x


def test_hover_command_is_exactly_mg():
    ctrl = CONTROLLERS[0]
    x = hover()
    out = ctrl.command(x, x)
    np.testing.assert_array_equal(out.u[0], [PARAMS.mass * PARAMS.gravity, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out.log[0], [0.0, 0.0, PARAMS.mass * PARAMS.gravity])
    assert out.log.shape == (1, len(LOG_FIELDS))
    assert ctrl.law().state_size == len(STATE_FIELDS)


def test_outer_loop_tilt_closed_form():
    """A position error e along world x at level hover: a = p e + i e dt (the integrator is
    updated first), theta_d = atan(a / g); at yaw 90 deg the same error asks for roll."""
    g, k = PARAMS.gravity, GAINS
    e = 0.1
    x = hover()
    ref = x.copy()
    ref[6] += e
    a = k.pos_p_xy * e + k.pos_i_xy * (e * DT)
    out = CONTROLLERS[0].command(x, ref)
    assert out.log[0, 1] == pytest.approx(math.atan2(a, g), abs=1e-15)
    assert out.log[0, 0] == 0.0
    state = np.zeros((1, len(STATE_FIELDS)))
    CONTROLLERS[0].command(x, ref, state=state)
    assert state[0, 0] == pytest.approx(e * DT, abs=1e-18)  # int_x, m s
    # yaw +90 deg: body y is world -x; a positive roll tilts the thrust towards +x
    x90, ref90 = hover(psi=math.pi / 2), hover(psi=math.pi / 2)
    ref90[6] += e
    out = CONTROLLERS[0].command(x90, ref90)
    assert out.log[0, 0] == pytest.approx(math.atan2(a, math.hypot(0.0, g)), abs=1e-12)
    assert abs(out.log[0, 1]) < 1e-15
    # a 100 m error: the tilt is held at max_tilt_deg, direction kept
    far = x.copy()
    far[6] += 100.0
    far[8] += 100.0
    out = CONTROLLERS[0].command(x, far)
    phi_d, theta_d = out.log[0, 0], out.log[0, 1]
    tilt = math.degrees(math.acos(math.cos(phi_d) * math.cos(theta_d)))
    assert tilt == pytest.approx(GAINS.max_tilt_deg, abs=1e-9)


def test_feedforward_returns_the_reference_attitude():
    """On its reference, the drone asks for exactly the attitude the reference was built
    with (references.attitude_for_acceleration) and the thrust m (g + z_ddot) / cos cos."""
    rng = np.random.default_rng(3)
    m, g = PARAMS.mass, PARAMS.gravity
    for _ in range(20):
        acc = rng.uniform(-4.0, 4.0, 3)
        yaw = rng.uniform(-math.pi, math.pi)
        phi, theta = attitude_for_acceleration(acc, yaw, g)
        ref = hover(psi=yaw)
        ref[0], ref[2] = phi, theta
        out = CONTROLLERS[0].command(ref, ref, thrust_ff=m * acc[2])
        np.testing.assert_allclose(out.log[0, :2], [phi, theta], atol=1e-12)
        assert out.u[0, 0] == pytest.approx(m * (g + acc[2]) / (np.cos(phi) * np.cos(theta)),
                                            rel=1e-12)
        np.testing.assert_allclose(out.u[0, 1:], 0.0, atol=1e-12)


def test_gains_are_checked():
    with pytest.raises(ParameterError, match=r"\[pid\] rate_p"):
        PIDGains(rate_p=-1.0)
    with pytest.raises(ParameterError, match="pos_i_z"):
        PIDGains(pos_i_z=100.0)  # d p < i: the z loop is unstable
    with pytest.raises(ScenarioError, match=r"\[pid\].*max_tilt_deg"):
        load_scenario("x", ["control.law=pid", "pid.max_tilt_deg=85"])
    with pytest.raises(ScenarioError, match=r"\[pid\].*unknown key"):
        load_scenario("x", ["pid.kp=1"])


# --- MuJoCo flights ---------------------------------------------------------------------

def step_scenario(goal, *extra, duration=8.0):
    return load_scenario("x", ["control.law=pid", f"leader.goal={list(goal)}",
                               "leader.move_time=0.004", "leader.feedforward=false",
                               "leader.hold=1.0", "leader.dwell=0", "formation.mode=offsets",
                               f"sim.duration={duration}", *extra])


def test_altitude_step_matches_the_closed_form_z_loop():
    """z has no inner loop: a 1 m step of the reference must follow
    (p s + i) / (s^3 + d s^2 + p s + i) (measured: within 3 mm at every instant)."""
    res = simulate(step_scenario((1.0, 0.0, 3.0)), progress=False)
    k = GAINS
    t = res.t[res.t >= 1.0] - 1.0
    z = res.positions[res.t >= 1.0, 0, 2] - 2.0
    loop = ct.tf([k.pos_p_z, k.pos_i_z], [1.0, k.pos_d_z, k.pos_p_z, k.pos_i_z])
    _, z_lin = ct.step_response(loop, t)
    assert res.status == "completed"
    assert np.abs(z - z_lin).max() < 5e-3
    assert z.max() - 1.0 == pytest.approx(z_lin.max() - 1.0, abs=3e-3)  # the overshoot


def test_integrator_removes_mass_mismatch():
    """The plant is 20 % heavier than the controller's model. Without the z integrator the
    drone hangs (M - m) g / (m p) low; with it the error goes to zero."""
    m, heavy = PARAMS.mass, 1.2 * PARAMS.mass
    sag = (heavy - m) * PARAMS.gravity / (m * GAINS.pos_p_z)
    errors = {}
    for ki in (0.0, GAINS.pos_i_z):
        sc = load_scenario("x", ["control.law=pid", f"quadrotor.mass={heavy}",
                                 "leader.goal=[1.0, 0.0, 2.0]", "sim.duration=15.0",
                                 f"pid.pos_i_z={ki}", "formation.mode=offsets"])
        loop = Loop.build(sc)  # scene of the heavy plant
        model = PIDController(PARAMS, sc.pid, dt=1.0 / sc.sim.control_rate)
        res = simulate(sc, loop=dataclasses.replace(loop, controller=model), progress=False)
        assert res.status == "completed"
        errors[ki] = 2.0 - res.positions[-1, 0, 2]
    assert errors[0.0] == pytest.approx(sag, rel=0.02)
    assert abs(errors[GAINS.pos_i_z]) < 1e-3


def test_one_metre_step_settles_in_documented_time():
    """A raw 1 m step of the reference in x (no feedforward): the integrator's zero makes
    it overshoot (a loop with three integrators has zero error integral), then settle."""
    res = simulate(step_scenario((2.0, 0.0, 2.0), duration=13.0), progress=False)
    assert res.status == "completed"
    t = res.t - 1.0
    err = np.abs(res.positions[:, 0, 0] - 2.0)
    outside = np.nonzero((t >= 0) & (err > 0.02))[0]
    settle = t[outside[-1] + 1]
    assert settle < STEP_SETTLE_S
    assert res.positions[:, 0, 0].max() - 2.0 == pytest.approx(STEP_OVERSHOOT, abs=0.01)


@pytest.mark.slow
def test_x_case_holds_the_formation():
    res = simulate(load_scenario("x", ["control.law=pid"]), progress=False)
    m = compute_metrics(res)
    assert res.status == "completed" and res.law == "pid" and res.law_log_name == "pid"
    assert m.formation_radius_error_m < 0.05
    assert m.neighbour_distance_error_m < 0.10
    assert m.min_separation_m > 0.5
    assert m.leader_final_error_m < 0.05
    # the law's log: desired roll, pitch and thrust, the thrust being u1
    np.testing.assert_array_equal(res.law_log[..., 2], res.u[..., 0])


def test_reference_engine_flies_the_same():
    """sim.engine = "reference" runs the same PID un-compiled: the same flight."""
    runs = [simulate(load_scenario("x", ["control.law=pid", f"sim.engine={e}"]), duration=0.2,
                     progress=False) for e in ("fast", "reference")]
    np.testing.assert_allclose(runs[0].state, runs[1].state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[0].law_log, runs[1].law_log, rtol=0, atol=1e-9)
