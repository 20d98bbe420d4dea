"""The one implementation of the per-update law: compiled == un-compiled, on any input.

Every kernel of the control path is held equal to its own un-compiled self
(``jit.uncompiled``) on random states, NaN/inf and extreme tilts included (hypothesis);
the NumPy-facing classes are held to the kernels; the force kernels to the independent
NumPy forms of dynamics.py; a whole flight of the compiled loop to the un-compiled one.
"""

import math
import re
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from quadformation import forces, formation, frames, fuzzy, loop, mixer
from quadformation.laws.pdc.law import PDCController, design_lqr, pdc_update
from quadformation.dynamics import AeroSwitches, aero_body_torque, rotor_body_wrench
from quadformation.frames import euler_to_quat, quat_to_rotmat
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.jit import uncompiled
from quadformation.config.vehicle import QuadrotorParams
from quadformation.scenario import load_scenario
from quadformation.sim import simulate

PARAMS = QuadrotorParams()
MODEL = TSModel.build(RuleBase.make("paper"), PARAMS)
GAINS = design_lqr(MODEL)
PDC = PDCController(MODEL, GAINS)
PDC_RULES_TRIM = PDCController(MODEL, GAINS, trim="rules")

#: floats with the values that break code: NaN, +-inf, huge, tiny, and angles past 90 deg
WILD = st.one_of(st.floats(-4.0, 4.0), st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, -0.0, math.pi / 2, -math.pi / 2, math.pi, 1e300, -1e-300]))
FAST = settings(max_examples=150, deadline=None, derandomize=True)


def vec(n):
    return arrays(np.float64, n, elements=WILD)


@pytest.fixture(autouse=True)
def _quiet_float_warnings():
    with np.errstate(all="ignore"):
        yield


def same(a, b):
    """Equal to the last bit, NaN where NaN (compiled and Python use the same libm)."""
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@FAST
@given(vec(7), vec(6))
def test_paper_state(q, v):
    a, b = np.zeros(12), np.zeros(12)
    frames.paper_state_of(q, v, a)
    uncompiled(frames.paper_state_of)(q, v, b)
    same(a, b)


@FAST
@given(vec(12))
def test_state_checks(x):
    args = (x, math.cos(math.radians(80.0)), 1000.0, 0.05)
    assert loop.state_status(*args) == uncompiled(loop.state_status)(*args)
    if not np.isfinite(x).all():
        assert loop.state_status(*args) == loop.NONFINITE


@FAST
@given(vec(3))
def test_memberships(xi):
    rules = MODEL.rules
    a, b = np.zeros(rules.size), np.zeros(rules.size)
    fuzzy.membership_of(*xi, rules.centres, rules.inv_sigma, a)
    uncompiled(fuzzy.membership_of)(*xi, rules.centres, rules.inv_sigma, b)
    same(a, b)
    if (np.abs(xi) < 1e100).all():
        assert a.sum() == pytest.approx(1.0) and (a >= 0).all()


@FAST
@given(vec(12), vec(12), WILD, st.booleans())
def test_pdc(x, ref, ff, rules_trim):
    """The compiled law and its un-compiled run agree to the bit, NaN where NaN. An infinite
    angle is the one input they answer differently: Python's math.cos raises ValueError
    where numba's libm call gives NaN; the loop never hands the law such a state (the state
    check stops the flight first, loop.state_status), and the compiled law's commands are
    then NaN."""
    law = (PDC_RULES_TRIM if rules_trim else PDC).law()
    out = [(np.zeros(4), np.zeros(law.log_size)) for _ in range(2)]
    pdc_update(law.params, np.zeros(0), x, ref, ff, *out[0])
    try:
        uncompiled(pdc_update)(law.params, np.zeros(0), x, ref, ff, *out[1])
    except ValueError as exc:  # "math domain error": math.cos / math.sin of +-inf
        assert "math domain error" in str(exc)
        assert np.isinf(np.r_[x[[0, 2, 4]], ref[4]]).any()
        assert np.isnan(out[0][0]).any()
        return
    same(out[0][0], out[1][0])
    same(out[0][1], out[1][1])


@FAST
@given(arrays(np.float64, (4, 12), elements=WILD), st.booleans(), st.sampled_from([0.0, 4.0]))
def test_follower_references(x, offsets_mode, plane_gain):
    cfg = formation.FormationConfig(mode="offsets" if offsets_mode else "potential",
                                    radius=1.5, neighbour_distance=2.6, k_att=1.0,
                                    k_rep=1.2, k_damp=0.3,
                                    offsets=formation.polygon_offsets(1.5, 3),
                                    plane_gain=plane_gain)
    refs = formation.FollowerReferences(cfg, 3)
    p, update = refs.constants, refs.strategy.update
    nbr, count = formation.complete_neighbours(4)
    for i in range(1, 4):
        a, b = np.zeros(12), np.zeros(12)
        update(p, i, 0.0, x, nbr[i, :count[i]], np.zeros(0), a)
        uncompiled(update)(p, i, 0.0, x, nbr[i, :count[i]], np.zeros(0), b)
        same(a, b)


@FAST
@given(vec(4))
def test_mixer(u):
    p = mixer.Mixer(PARAMS).constants
    out = [(np.zeros(4), np.zeros(4), np.zeros(4, dtype=bool)) for _ in range(2)]
    for fn, (f, w, s) in zip((mixer.mix_of, uncompiled(mixer.mix_of)), out):
        fn(u, p, f, w, s)
    for a, b in zip(*out):
        same(a, b)
    if np.isfinite(u).all():
        f = out[0][0]
        assert (f >= 0).all() and (f <= p.max_thrust).all()


@FAST
@given(vec(4), vec(4), st.floats(0.0, 1.0), st.floats(0.0, 1e4) | st.just(math.inf))
def test_motor(cmd, prev, decay, max_step):
    a, b = np.zeros(4), np.zeros(4)
    forces.motor_speed_of(cmd, prev, a, decay, max_step)
    uncompiled(forces.motor_speed_of)(cmd, prev, b, decay, max_step)
    same(a, b)


PLANT = forces.plant_constants(PARAMS, aero=AeroSwitches(body_drag=True))


@FAST
@given(vec(7), vec(6), vec(4), vec(3))
def test_force_kernels(q, v, speed, wind):
    a, b = np.zeros(6), np.zeros(6)
    forces.aero_wrench_of(q, v, speed, wind, PLANT, a)
    uncompiled(forces.aero_wrench_of)(q, v, speed, wind, PLANT, b)
    same(a, b)
    aero = a.copy()
    forces.joint_force_of(q, speed, aero, PLANT, a)
    uncompiled(forces.joint_force_of)(q, speed, aero, PLANT, b)
    same(a, b)


@FAST
@given(vec(4))
def test_one_normalization_serves_a_turn_and_its_inverse(q):
    """forces' kernels normalize an attitude once for R v and R^T v: the conjugate's
    normalized entries are the normalized entries negated, to the last bit."""
    w, x, y, z = q
    same(frames.unit_quat(w, -x, -y, -z), np.array(frames.unit_quat(w, x, y, z)) * [1, -1, -1, -1])


def test_numpy_facing_classes_run_the_kernels(rng):
    """PDCController.command, Mixer.mix, FollowerReferences and memberships are the
    per-drone kernels run over a batch."""
    x = rng.normal(scale=0.3, size=(5, 12))
    ref = rng.normal(scale=0.3, size=(5, 12))
    out = PDC.command(x, ref, thrust_ff=0.4)
    for i in range(5):
        u, mu = np.zeros(4), np.zeros(MODEL.rules.size)
        pdc_update(PDC.law().params, np.zeros(0), x[i], ref[i], 0.4, u, mu)
        same(out.u[i], u)
        same(out.mu[i], mu)
    same(fuzzy.memberships(x[:, frames.ANGLES], MODEL.rules), out.mu)


def test_force_kernels_equal_the_independent_numpy_forms(rng):
    n = 7
    qpos = np.zeros((n, 7))
    qpos[:, 3:] = euler_to_quat(rng.uniform(-0.6, 0.6, size=(n, 3)))
    qvel = rng.normal(size=(n, 6))
    speed = rng.uniform(150, 300, size=(n, 4))
    thrust = PARAMS.thrust_coeff * speed**2
    c = forces.plant_constants(PARAMS, aero=AeroSwitches())
    out = np.zeros((n, 6))
    forces.aero_wrenches(qpos, qvel, speed, np.zeros((n, 3)), c, out)
    R = quat_to_rotmat(qpos[:, 3:])
    expected = np.einsum("nij,nj->ni", R, aero_body_torque(qvel[:, 3:], speed, PARAMS))
    np.testing.assert_allclose(out[:, 3:], expected, atol=1e-15)
    np.testing.assert_array_equal(out[:, :3], 0.0)  # still air: no force
    wrench = np.zeros((n, 6))
    forces.joint_forces(qpos, thrust, out, c, wrench)
    f_body, tau_body = rotor_body_wrench(thrust, PARAMS)
    # the free joint's generalized force: world force, body torque (rotors plus aero)
    np.testing.assert_allclose(wrench[:, :3], np.einsum("nij,nj->ni", R, f_body), atol=1e-13)
    np.testing.assert_allclose(wrench[:, 3:], tau_body + aero_body_torque(qvel[:, 3:], speed,
                                                                          PARAMS), atol=1e-13)


def test_joint_force_is_mujocos_own_generalized_force_of_the_wrench(rng):
    """What the wrench path writes to qfrc_applied equals MuJoCo's own J^T of the same world
    wrench at the centre of mass (mj_applyFT, what xfrc_applied would do), on a drone of the
    scene at a random attitude."""
    import mujoco

    from quadformation.scene import build_scene

    n = 3
    scene = build_scene(PARAMS, rng.uniform(-2, 2, size=(n, 3)), actuation="wrench")
    model, data = scene.model, mujoco.MjData(scene.model)
    qpos = data.qpos.reshape(n, 7)
    qpos[:, 3:] = euler_to_quat(rng.uniform(-0.8, 0.8, size=(n, 3)))
    mujoco.mj_forward(model, data)
    c = forces.plant_constants(PARAMS, aero=AeroSwitches(body_drag=True))
    thrust = rng.uniform(0.5, 2.5, size=(n, 4))
    aero = rng.normal(size=(n, 6))
    ours = np.zeros((n, 6))
    forces.joint_forces(qpos, thrust, aero, c, ours)
    R = quat_to_rotmat(qpos[:, 3:])
    f_body, tau_body = rotor_body_wrench(thrust, PARAMS)
    for i, body in enumerate(scene.body_ids):
        qfrc = np.zeros(model.nv)
        mujoco.mj_applyFT(model, data, aero[i, :3] + R[i] @ f_body[i],
                          aero[i, 3:] + R[i] @ tau_body[i], data.xipos[body], body, qfrc)
        a = scene.qvel_adr[i]
        np.testing.assert_allclose(ours[i], qfrc[a:a + 6], rtol=0, atol=1e-12)
        assert not np.any(np.delete(qfrc, np.s_[a:a + 6]))  # the other drones feel nothing


def test_body_drag_closed_form():
    """Level drone at rest in a steady wind: F = 1/2 rho (C_d A) |v| v along the wind, plus
    the linear friction's wind part K_ft v_wind."""
    q = np.array([0, 0, 2, 1.0, 0, 0, 0])
    wind = np.array([5.0, 0.0, 0.0])
    out = np.zeros(6)
    forces.aero_wrench_of(q, np.zeros(6), np.zeros(4), wind, PLANT, out)
    drag = 0.5 * PARAMS.air_density * PARAMS.drag_area_x * 25.0
    assert out[0] == pytest.approx(drag + PARAMS.Kftx * 5.0, rel=1e-12)
    assert drag == pytest.approx(0.153, abs=0.001)  # ~0.15 N at 5 m/s, as documented
    np.testing.assert_allclose(out[1:], 0.0, atol=1e-15)


def test_motor_step_response_is_first_order():
    """One rotor's speed after k periods of a held step command: 1 - exp(-k dt / tau)."""
    tau, dt = 0.03, 0.004
    decay = math.exp(-dt / tau)
    speed = np.zeros(4)
    cmd = np.full(4, 300.0)
    for k in range(1, 40):
        forces.motor_speed_of(cmd, speed.copy(), speed, decay, math.inf)
        assert speed[0] == pytest.approx(300.0 * (1 - math.exp(-k * dt / tau)), rel=1e-12)
    limited = np.zeros(4)
    forces.motor_speed_of(cmd, np.zeros(4), limited, decay, 10.0)
    np.testing.assert_array_equal(limited, 10.0)  # rate limit: 10 rad/s per period


def test_results_module_imports_neither_mujoco_nor_numba():
    code = ("import sys, quadformation.results, quadformation.metrics, quadformation.plots; "
            "print(sorted(m for m in ('mujoco', 'numba') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_result_save_and_load_round_trip(tmp_path):
    from quadformation.results import SimResult

    res = simulate(load_scenario("x", ["sim.duration=0.5", "sim.final_window=0.5"]),
                   progress=False)
    res.save(tmp_path)
    back = SimResult.load(tmp_path)
    for name, arr in res.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), arr, err_msg=name)
    assert back.scenario.resolved() == res.scenario.resolved()
    assert (back.status, back.law, back.drone_names) == (res.status, "pdc", res.drone_names)
    # body rates come back exactly from qvel (not rebuilt from Euler rates)
    np.testing.assert_array_equal(back.qvel[:, :, 3:], res.qvel[:, :, 3:])


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [
    [],
    ["formation.mode=offsets", "control.trim=rules"],
    ["aero.gyroscopic=false", "sim.aero_update=physics", "fuzzy.rule_base=grid"],
    ["control.law=lqr"],
    ["control.integral=true", "formation.plane_gain=4"],
    ["control.law=lqr", "control.frame=heading", "leader.yaw_deg=45"],
])
def test_compiled_loop_equals_the_uncompiled_loop(overrides):
    base = ["sim.duration=4", "sim.final_window=2", "leader.goal=[3, 1, 2.5]",
            "leader.move_time=1.0", "leader.hold=0.5"] + overrides
    fast = simulate(load_scenario("x", base + ["sim.engine=fast"]), progress=False)
    ref = simulate(load_scenario("x", base + ["sim.engine=reference"]), progress=False)
    assert fast.status == ref.status == "completed"
    for name, arr in fast.arrays().items():
        np.testing.assert_array_equal(getattr(ref, name), arr, err_msg=name)
    assert np.abs(fast.positions[-1, 0] - fast.positions[0, 0]).max() > 1.0  # it flew


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_wrench_path_gives_the_rotor_trajectories(engine):
    """The large-formation force path is the same physics as the four rotor motors."""
    duration = 10 if engine == "fast" else 3
    base = [f"sim.duration={duration}", "sim.final_window=2", "leader.goal=[4, 2, 3]",
            "leader.hold=0.5", "leader.move_time=1.0", f"sim.engine={engine}"]
    rotors = simulate(load_scenario("xyz", base + ["sim.actuation=rotors"]), progress=False)
    wrench = simulate(load_scenario("xyz", base + ["sim.actuation=wrench"]), progress=False)
    np.testing.assert_allclose(wrench.state, rotors.state, atol=1e-8)
    np.testing.assert_allclose(wrench.thrust, rotors.thrust, atol=1e-8)
    assert np.abs(rotors.positions[-1, 0] - rotors.positions[0, 0]).max() > 1.0


def test_auto_actuation_switches_for_large_formations():
    from quadformation.sim import AUTO_ROTOR_LIMIT, resolve_actuation

    assert resolve_actuation(load_scenario("x")) == "rotors"
    big = load_scenario("x", ["formation.followers=[]",
                              f"formation.n_followers={AUTO_ROTOR_LIMIT}",
                              "formation.radius=6.0"])
    assert resolve_actuation(big) == "wrench"


@pytest.mark.slow
def test_multi_model_beats_a_single_lqr_on_an_aggressive_leader():
    """x case with 0.8 s moves: the PDC completes while one LQR at hover diverges."""
    base = ["leader.move_time=0.8", "sim.duration=12", "sim.final_window=2"]
    pdc = simulate(load_scenario("x", base), progress=False)
    lqr = simulate(load_scenario("x", base + ["control.law=lqr"]), progress=False)
    assert pdc.status == "completed"
    assert lqr.status == "diverged"
    assert 2.0 < lqr.sim_time_s < 4.0
    assert lqr.law == "lqr" and lqr.mu.shape[-1] == 1


def _kernel_calls(dispatcher) -> set[str]:
    """The quadformation kernels that ``dispatcher``'s own compiled code still calls (its
    optimized LLVM IR; the wrappers and the definitions linked in beside it are skipped)."""
    name = dispatcher.py_func.__name__
    mangled = f"{len(name)}{name}B"  # numba's mangling: length, name, then the ABI tags
    called, inside = set(), False
    for ir in dispatcher.inspect_llvm().values():
        for line in ir.splitlines():
            if line.startswith("define"):
                symbol = re.search(r'@"?([^\s("]+)', line).group(1)
                inside = symbol.startswith("_ZN13quadformation") and mangled in symbol
            elif line.startswith("}"):
                inside = False
            elif inside:
                called.update(re.findall(r'call [^@]*@"?(_ZN13quadformation[A-Za-z0-9_]+)',
                                         line))
    return called


#: Why a compiled loop can lack what jit's compile options give it on a checkout that ran
#: older code (the failure messages of the tests below).
STALE_CACHE = ("numba's disk cache does not see jit's compile options change: kernels "
               "cached before it are kept (delete the *.nbi and *.nbc files under "
               "quadformation's __pycache__ folders)")


def _flown_loops():
    """The x case's scenario, and the compiled loops of a single flight and of batched worlds
    after flying 1 s of it each."""
    from quadformation import batch

    base = ["sim.duration=1", "sim.final_window=0.5"]
    sc = load_scenario("x", base)
    simulate(sc, progress=False)
    batch.simulate_batch([load_scenario("x", base + [f"{k}={v}" for k, v in
                                                     batch.BATCH_SETTINGS.items()])] * 2)
    return sc, (loop.fly_chunk, batch.fly_batch_chunk)


def test_the_compiled_loops_are_one_function_each():
    """Every kernel is inlined into the loop that calls it (``jit.JIT_OPTIONS``,
    ``forceinline``): no call passes the log's and the constants' records field by field.
    The loops of a single flight and of batched worlds, after flying."""
    for dispatcher in _flown_loops()[1]:
        assert dispatcher.signatures, dispatcher
        assert _kernel_calls(dispatcher) == set(), (
            f"{dispatcher.py_func.__name__} calls kernels it should inline; {STALE_CACHE}")


def test_the_compiled_loops_multiply_in_vector_lanes_and_leave_numbas_setting_alone():
    """The PDC's four command sums compile to vector multiplies (``jit.kernel`` compiles
    with LLVM's SLP vectorizer; the gains are stored state-major, ``PDCParams.K[m, j]`` the
    four commands' gains on state j), and numba's own setting is as it was afterwards."""
    import numba

    from quadformation.jit import kernel

    before = numba.config.SLP_VECTORIZE
    sc, loops = _flown_loops()
    for dispatcher in loops:
        ir = "".join(dispatcher.inspect_llvm().values())
        assert re.search(r"fmul <\d+ x double>", ir), (
            f"{dispatcher.py_func.__name__} has no vector multiply; {STALE_CACHE}")

    @kernel(cache=False)
    def fresh(a):  # a compilation now, under the kernel's switch
        return a + 1.0

    assert fresh(1.0) == 2.0 and numba.config.SLP_VECTORIZE == before
    from quadformation.sim import build_controller

    ctl = build_controller(sc)
    K = ctl.law().params.K
    assert K.flags.c_contiguous and np.array_equal(K, ctl.gains.K[:, :, :12].transpose(0, 2, 1))


@pytest.mark.parametrize("compiled", [True, False])
def test_a_failed_state_check_names_the_first_drone_with_every_state_logged(compiled):
    """sense_step checks each drone's state as it is written, yet logs every drone's state
    of the row before it reports the first failure (in drone order)."""
    from quadformation import batch
    from quadformation.layout import NX
    from quadformation.sim import allocate_log

    w = batch._world(load_scenario("x", ["sim.duration=1", "sim.final_window=0.5"]))
    log = allocate_log(len(w.t), 4, w.law.log_size, measured=False)
    qpos = np.zeros((4, 7))
    qpos[:, 3] = 1.0
    qpos[:, :3] = [[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]]
    qpos[1, 3:] = euler_to_quat(np.deg2rad([85.0, 0.0, 0.0]))  # beyond the tilt limit
    qpos[2, 0] = np.nan                                          # and a later NaN
    qvel = np.full((4, 6), 0.01)
    sense = loop.sense_step if compiled else uncompiled(loop.sense_step)
    status, drone = sense(3, qpos, qvel, w.formation.update, w.formation.params, w.consts,
                          w.tables, log, np.zeros((4, NX)))
    assert (status, drone) == (loop.TILTED, 1)
    x3 = np.zeros(12)
    frames.paper_state_of(qpos[3], qvel[3], x3)
    same(log.state[3, 3], x3)                     # the last drone's state is in the log
    assert np.isnan(log.state[3, 2, 6])
    same(log.qpos[3], qpos)
