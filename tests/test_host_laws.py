"""Plain-Python laws (quadformation.laws.host) on the host path: the same sensing,
actuation and physics as the compiled loop, so a host law that computes the PDC's own
commands flies the compiled PDC's flight to the bit; bad commands end the flight as
diverged, naming the law, the drone and the update."""

import numpy as np
import pytest

from quadformation.scenario import load_scenario
from quadformation.sim import build_controller, simulate

ARRAYS = ("state", "measured", "qpos", "qvel", "ref", "u", "thrust", "rotor_speed",
          "rotor_speed_cmd", "saturated", "law_log", "wind")


class PDCThroughHost:
    """The scenario's PDC, called as a plain-Python law (its NumPy ``command``)."""

    log_name = "mu"

    def __init__(self, sc):
        self.pdc = build_controller(sc)
        self.log_size = self.pdc.law().log_size
        self.name = "pdc-host"
        self.resets = []

    def reset(self, n, dt):
        self.resets.append((n, dt))

    def update(self, t, x, ref, thrust_ff):
        assert not x.flags.writeable and not ref.flags.writeable
        out = self.pdc.command(x, ref, thrust_ff=thrust_ff)
        return out.u, out.log


@pytest.mark.parametrize("name,sets", [
    ("x", ["sim.duration=3", "sim.final_window=1"]),
    # wind, turbulence, gusts, sensor noise and bias, motor lag, link delay and loss
    ("gusty", ["sim.duration=3", "sim.final_window=1"]),
])
def test_host_path_flies_the_compiled_flight_bit_for_bit(name, sets):
    sc = load_scenario(name, sets)
    compiled = simulate(sc, progress=False)
    law = PDCThroughHost(sc)
    hosted = simulate(sc, law=law, progress=False)
    assert law.resets == [(1 + sc.n_followers, 1.0 / sc.sim.control_rate)]
    assert hosted.status == compiled.status == "completed"
    assert hosted.law == "pdc-host" and hosted.law_log_name == "mu"
    for a in ARRAYS:
        want, got = getattr(compiled, a), getattr(hosted, a)
        if want is None:
            assert got is None, a
        else:
            np.testing.assert_array_equal(got, want, err_msg=a)


def test_reference_engine_runs_the_host_path_uncompiled_to_the_same_bits():
    sc = load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1"])
    fast = simulate(sc, law=PDCThroughHost(sc), progress=False)
    ref = simulate(load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1",
                                       "sim.engine=reference"]),
                   law=PDCThroughHost(sc), progress=False)
    np.testing.assert_array_equal(fast.state, ref.state)


def hover_pd(t, x, ref, thrust_ff):
    """A plain NumPy PD law: what a user writes."""
    m, g = 0.486, 9.81
    e = ref - x
    u = np.zeros((len(x), 4))
    u[:, 0] = m * (g + 4.0 * e[:, 10] + 3.0 * e[:, 11]) + thrust_ff
    u[:, 1] = 0.6 * (-(2.0 * e[:, 8] + 2.5 * e[:, 9]) / g - x[:, 0]) - 0.12 * x[:, 1]
    u[:, 2] = 0.6 * ((2.0 * e[:, 6] + 2.5 * e[:, 7]) / g - x[:, 2]) - 0.12 * x[:, 3]
    u[:, 3] = 0.05 * e[:, 4] - 0.02 * x[:, 5]
    return u


def test_a_plain_function_flies_the_x_case_and_holds_the_formation():
    from quadformation.metrics import compute_metrics

    res = simulate(load_scenario("x"), law=hover_pd, progress=False)
    m = compute_metrics(res)
    assert res.status == "completed" and res.law == "hover_pd"
    assert m.formation_radius_error_m < 0.1  # measured 6.7 cm (the PDC: 0.20 cm)
    assert res.law_log.shape[-1] == 0


def test_a_saved_run_of_a_law_object_says_its_scenario_file_flies_another(tmp_path):
    sc = load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1"])
    simulate(sc, law=hover_pd, progress=False).save(tmp_path / "object")
    def header(run):
        lines = (tmp_path / run / "scenario.toml").read_text().splitlines()
        return " ".join(line for line in lines if line.startswith("#"))

    head = header("object")
    assert "law object 'hover_pd'" in head and "not [control] law = 'pdc'" in head, head
    assert "Re-run with" not in head  # it said so, and re-running flew the PDC
    simulate(sc, progress=False).save(tmp_path / "named")
    head = header("named")
    assert "Re-run with" in head and "law object" not in head


def explode(u):
    raise RuntimeError("user law exploded")


@pytest.mark.parametrize("bad,match,drone", [
    # a law that raises: the exception and where, instead of a traceback and a lost flight
    (explode, r"control law 'bad' raised RuntimeError: user law exploded "
              r"\(test_host_laws.py:\d+, in explode\) at update 0 at t = 0.200 s", None),
    (lambda u: u[:, :3], r"command of shape \(4, 3\) at update 0; expected \(4, 4\)", None),
    (lambda u: "thrust", r"returned str, not a \(4, 4\) array", None),
    (lambda u: (u, np.zeros((4, 2))), r"returned \(u, log\) at update 0 but has log_size = 0",
     None),  # it read "returned tuple, not a (4, 4) array"
    (lambda u: u + 0j, r"returned complex commands at update 0", None),  # was cast, warning
    (lambda u: [list(u[0])] + [[1.0]] * 3, r"returned list, not a \(4, 4\) array", None),
    (lambda u: (list(u[0]), [1.0]), r"returned tuple, not a \(4, 4\) array", None),  # ragged
    (lambda u: np.where(np.arange(4)[:, None] == 2, np.nan, u),
     r"drone 2 \(follower2\) got the non-finite command \[.*nan.*\] from control law 'bad' "
     r"at update 0 at t = 0.200 s", 2),
])
def test_bad_host_commands_end_the_flight_as_diverged_naming_law_drone_and_update(
        bad, match, drone):
    from quadformation.laws.host import HostLaw

    class Bad(HostLaw):
        name = "bad"

        def update(self, t, x, ref, thrust_ff):
            u = hover_pd(t, x, ref, thrust_ff)
            return bad(u) if t >= 0.2 else u

    res = simulate(load_scenario("x", ["sim.duration=1", "sim.final_window=0.5"]), law=Bad(),
                   progress=False)
    assert res.status == "diverged"
    assert len(res.t) == 50  # rows 0 .. 49 kept: update 50 (t = 0.2 s) did not fly
    assert __import__("re").search(match.replace("update 0", "update 50"), res.message), \
        res.message


def test_a_compiled_law_with_a_non_finite_command_diverges_naming_the_drone():
    from quadformation.laws.pdc.law import PDCController

    sc = load_scenario("x", ["sim.duration=0.5", "sim.final_window=0.2"])
    pdc = build_controller(sc)
    law = pdc.law()
    broken = law.params._replace(hover_thrust=float("nan"))

    class NaNPDC:
        name = "pdc"

        def law(self):
            import dataclasses
            return dataclasses.replace(law, params=broken)

    res = simulate(sc, law=NaNPDC(), progress=False)
    assert res.status == "diverged"
    assert "drone 0 (leader) got a non-finite command from its control law at t = 0.000 s" \
        in res.message
    assert isinstance(pdc, PDCController)


def test_a_registered_host_law_is_named_by_its_registered_name():
    from quadformation.laws import HostLaw, Law, register, unregister

    class Unnamed(HostLaw):      # no name of its own: it was reported as 'host'
        def update(self, t, x, ref, thrust_ff):
            raise RuntimeError("no command")

    register(Law(name="unnamed_host", build=lambda sc: Unnamed()))
    try:
        res = simulate(load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1",
                                           "control.law=unnamed_host"]), progress=False)
    finally:
        unregister("unnamed_host")
    assert res.law == "unnamed_host" and res.status == "diverged"
    assert res.message.startswith("control law 'unnamed_host' raised RuntimeError: no command")


def test_a_registered_law_may_build_a_plain_function():
    from quadformation.errors import QuadformationError
    from quadformation.laws import Law, register, unregister

    sc0 = load_scenario("x")
    hover = sc0.quadrotor.mass * sc0.quadrotor.gravity

    def build(sc):
        def update(t, x, ref, thrust_ff):  # hover thrust, no torques
            return np.tile([hover, 0.0, 0.0, 0.0], (len(x), 1))
        return update

    register(Law(name="fn_law", build=build))
    register(Law(name="not_a_law", build=lambda sc: 42))
    try:
        res = simulate(load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1",
                                           "control.law=fn_law"]), progress=False)
        with pytest.raises(QuadformationError, match="'not_a_law'.*build\\(\\) returned int"):
            simulate(load_scenario("x", ["control.law=not_a_law"]), progress=False)
    finally:
        unregister("fn_law")
        unregister("not_a_law")
    # it flew (it raised AttributeError 'function' object has no attribute 'update' before)
    assert res.status == "completed" and res.law == "fn_law", res.message
    assert np.allclose(res.u[:, :, 0], hover) and not res.u[:, :, 1:].any()


def test_a_saved_run_of_a_law_not_registered_here_names_the_law_not_its_table(tmp_path):
    from dataclasses import dataclass

    from quadformation.config import Section, key
    from quadformation.errors import RenderError
    from quadformation.laws import HostLaw, Law, register, unregister
    from quadformation.rendering.saved import load_saved_run

    @dataclass(frozen=True)
    class HoverGains(Section):
        table = "hover_law"
        scale: float = key(1.0, "-", "thrust scale", gt=0)

    class Hover(HostLaw):
        def update(self, t, x, ref, thrust_ff):
            return np.zeros((len(x), 4))

    law = Law(name="hover_law", build=lambda sc: Hover(), sections={"hover_law": HoverGains})
    register(law)
    try:
        res = simulate(load_scenario("x", ["sim.duration=0.1", "sim.final_window=0.1",
                                           "control.law=hover_law"]), progress=False)
        res.save(tmp_path)
    finally:
        unregister("hover_law")
    with pytest.raises(RenderError) as err:  # its [hover_law] table is no longer known
        load_saved_run(tmp_path)
    text = str(err.value)
    assert "[control] law = 'hover_law'" in text and "unknown" not in text, text
    assert "registered from Python" in text and "qf.render_result" in text, text
    register(law)  # where it is registered, the run reads back
    try:
        assert load_saved_run(tmp_path).scenario.control.law == "hover_law"
    finally:
        unregister("hover_law")


def test_a_kernel_numba_cannot_compile_is_a_set_up_error_for_its_law():
    from quadformation.errors import ParameterError
    from quadformation.jit import kernel
    from quadformation.laws import CompiledLaw

    @kernel(cache=False)
    def dict_update(p, state, x, ref, thrust_ff, u, log):
        d = {"thrust": 1.0}  # a dict needs numba's reference counting: it cannot compile
        u[0] = d["thrust"]

    class Uncompilable:
        name = "uncompilable"

        def law(self):
            return CompiledLaw(name="uncompilable", update=dict_update, params=(1.0,),
                               state_size=0, log_name="none", log_size=0)

    sc = load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1"])
    with pytest.raises(ParameterError) as err:  # it flew as 'diverged' at t = 0 before
        simulate(sc, law=Uncompilable(), progress=False)
    text = str(err.value)
    assert "'uncompilable'" in text and "does not compile with numba" in text, text
    assert "sim.engine = 'reference'" in text, text
    # the reference engine it points to runs the kernel as Python: a numba function it
    # still calls, failing to compile, ends that flight as diverged, naming the error
    import numba

    def with_helper():
        bad = numba.njit(lambda: object())  # captured: uncompiled() leaves it compiled

        @kernel(cache=False)
        def helper_update(p, state, x, ref, thrust_ff, u, log):
            u[0] = bad()
        return helper_update

    class Helper(Uncompilable):
        def law(self):
            return CompiledLaw(name="uncompilable", update=with_helper(), params=(1.0,),
                               state_size=0, log_name="none", log_size=0)

    ref = load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.1",
                              "sim.engine=reference"])
    res = simulate(ref, law=Helper(), progress=False)  # a raw TypingError escaped here
    assert res.status == "diverged" and "raised TypingError" in res.message, res.message


def test_a_compiled_law_that_raises_un_compiled_ends_the_flight_naming_the_error():
    import dataclasses

    sc = load_scenario("x", ["sim.duration=0.5", "sim.final_window=0.2",
                             'sim.engine="reference"'])
    law = build_controller(sc).law()
    calls = []

    def update(*args):
        calls.append(1)
        if len(calls) > 4 * 30:  # once per drone: update 30 of the flight
            raise ZeroDivisionError("gain / 0")
        return law.update(*args)

    class Raising:
        name = "pdc"

        def law(self):
            return dataclasses.replace(law, update=update)

    res = simulate(sc, law=Raising(), progress=False)
    assert res.status == "diverged" and len(res.t) == 30      # rows 0 .. 29 flew
    assert ("a control update of law 'pdc' raised ZeroDivisionError: gain / 0 "
            "(test_host_laws.py:") in res.message and "at t = 0.120 s" in res.message


def test_host_laws_refuse_what_cannot_be_a_law():
    with pytest.raises(TypeError, match=r"must take \(t, x, ref, thrust_ff\)"):
        simulate(load_scenario("x", ["sim.duration=0.1", "sim.final_window=0.1"]),
                 law=lambda t: None, progress=False)
    with pytest.raises(ValueError, match="law= or loop="):
        from quadformation.sim import Loop

        sc = load_scenario("x", ["sim.duration=0.1", "sim.final_window=0.1"])
        simulate(sc, law=hover_pd, loop=Loop.build(sc), progress=False)
