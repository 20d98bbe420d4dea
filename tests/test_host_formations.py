"""Formation strategies in plain Python (quadformation.formations.host): called once per
control update between the compiled kernels, with the same view of the others the compiled
strategies get; a Python copy of the offsets strategy flies its bits."""

import numpy as np
import pytest

from quadformation.formations import Formation, register, unregister
from quadformation.formations.host import BadReference, HostFormation, references


class Slots(HostFormation):
    """Eq. (27) in NumPy: the leader's state (as heard) moved by each follower's offset."""

    name = "slots"

    def __init__(self, offsets, fail_at=None):
        self.offsets, self.fail_at, self.calls = offsets, fail_at, 0

    def reset(self, n_drones, dt):
        self.calls = 0

    def update(self, t, x, nbr):
        self.calls += 1
        if self.fail_at is not None and t >= self.fail_at:
            raise ZeroDivisionError("the slots divide by zero")
        ref = np.array([x[i, 0] for i in range(1, x.shape[0])])
        ref[:, [6, 8, 10]] += self.offsets
        return ref


@pytest.fixture()
def slots():
    register(Formation(name="slots", build=lambda sc: Slots(sc.formation_config().offsets)))
    register(Formation(name="slots_failing", build=lambda sc: Slots(
        sc.formation_config().offsets, fail_at=0.5)))
    yield
    unregister("slots")
    unregister("slots_failing")


def _inputs(over):
    from quadformation.forces import plant_constants
    from quadformation.formations.host import PLACEHOLDER
    from quadformation.mixer import Mixer
    from quadformation.scenario import load_scenario
    from quadformation.sim import allocate_log, flight_inputs

    sc = load_scenario("x", ["sim.duration=1", "sim.final_window=0.5", *over])
    t, tab, c = flight_inputs(sc, mixer=Mixer(sc.quadrotor).constants, formation=PLACEHOLDER,
                              plant=plant_constants(sc.quadrotor, aero=sc.aero,
                                                    controller_thrust_coeff=1.0))
    log = allocate_log(len(t), 4, 0, measured=False)
    log.state[:] = np.random.default_rng(0).normal(size=log.state.shape)
    return sc, t, tab, c, log


def test_each_follower_sees_itself_and_its_neighbours_through_their_links_only():
    sc, t, tab, c, log = _inputs(["graph.topology=path", "links.neighbour_delay=0.02",
                                  "links.neighbour_loss=0.4", "links.leader_delay=0.04"])
    seen = {}

    class Spy(HostFormation):
        def update(self, t, x, nbr):
            seen.update(x=x.copy(), nbr=[list(v) for v in nbr], writable=x.flags.writeable)
            return np.zeros((3, 12))

    k = 30
    references(Spy(), k, t[k], c, tab, log)
    assert seen["nbr"] == [[], [0, 2], [0, 1, 3], [0, 2]] and not seen["writable"]
    x = seen["x"]
    assert np.isnan(x[0]).all() and np.isnan(x[1, 3]).all() and np.isnan(x[3, 1]).all()
    for i, rows in ((1, [1, 0, 2]), (2, [2, 0, 1, 3]), (3, [3, 0, 2])):
        for s in rows:
            np.testing.assert_array_equal(x[i, s], log.state[tab.links[k, i, s], s])
    np.testing.assert_array_equal(log.ref[k, 1:], 0.0)


def test_references_of_the_wrong_shape_or_not_finite_are_refused_naming_the_update():
    sc, t, tab, c, log = _inputs([])

    class Bad(HostFormation):
        name = "bad"

        def __init__(self, out):
            self.out = out

        def update(self, t, x, nbr):
            return self.out

    with pytest.raises(BadReference, match=r"'bad' returned references of shape \(2, 12\) at "
                                           r"update 3; expected \(3, 12\)"):
        references(Bad(np.zeros((2, 12))), 3, t[3], c, tab, log)
    out = np.zeros((3, 12))
    out[1, 4] = np.nan
    with pytest.raises(BadReference, match="non-finite reference for follower 2 at update 5"):
        references(Bad(out), 5, t[5], c, tab, log)


@pytest.mark.slow  # the host path's kernels compiled (~20 s)
def test_a_python_copy_of_the_offsets_strategy_flies_its_bits(slots):
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    base = ["sim.duration=3", "sim.final_window=1", "links.leader_delay=0.02",
            "links.leader_loss=0.1", "sensors.position_noise=0.01"]
    compiled = simulate(load_scenario("x", base + ["formation.mode=offsets"]), progress=False)
    python = simulate(load_scenario("x", base + ["formation.mode=slots"]), progress=False)
    assert python.status == compiled.status == "completed"
    for name in ("state", "ref", "u"):
        np.testing.assert_array_equal(getattr(python, name), getattr(compiled, name))
    failing = simulate(load_scenario("x", base + ["formation.mode=slots_failing"]),
                       progress=False)
    assert failing.status == "diverged"
    assert ("formation strategy 'slots' raised ZeroDivisionError: the slots divide by zero"
            in failing.message)
    np.testing.assert_array_equal(failing.state, compiled.state[:len(failing.state)])


def test_batched_worlds_refuse_a_python_strategy(slots):
    from quadformation import batch
    from quadformation.errors import ParameterError
    from quadformation.scenario import load_scenario

    with pytest.raises(ParameterError, match="'slots' is a plain-Python strategy: it flies one "
                                             "world at a time"):
        batch._world(load_scenario("x", ["formation.mode=slots"]))
