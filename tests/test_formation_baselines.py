"""The literature's formation baselines held to their own theory.

First on integrator agents driven by the very kernels the closed loop flies
(:mod:`quadformation.formations.agents`): convergence to the target, the invariances
(bearings under scale, distances under rotation) and the known failures (a non-rigid graph,
a disconnected one, a free scale). Then, on the physics, the clean x case with 3 and 9
followers.
"""

import numpy as np
import pytest

from quadformation.formations import (baselines, bearing, consensus, distance, flocking,
                                     targets, virtual)
from quadformation.formations.agents import complete_graph, fly_agents, still_leader
from quadformation.geometry import polygon_offsets
from quadformation.jit import uncompiled
from quadformation.shapefit import rigid_fit

R = 1.5
LEADER = np.array([1.0, 0.0, 2.0])
#: the x case's followers (scenarios/x.toml)
X_START = np.array([[0.5, -1.4, 2.0], [0.1, 1.2, 2.0], [2.5, 0.2, 2.0]])
MODULES = {"consensus": (consensus, baselines.ConsensusGains),
           "distance": (distance, baselines.DistanceGains),
           "bearing": (bearing, baselines.BearingGains),
           "flocking": (flocking, baselines.FlockingGains),
           "virtual": (virtual, baselines.VirtualStructure)}
SHAPED = ("consensus", "distance", "bearing", "virtual")


def slots_for(start, leader=LEADER, radius=R):
    """The polygon's vertices given to the followers in the order they start around the
    leader (as the scenario gives them, Scenario.formation_config)."""
    rel = np.asarray(start) - leader
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(ang, kind="stable")
    off = np.empty((len(start), 3))
    off[order] = polygon_offsets(radius, len(start), phase=float(ang[order[0]]))
    return off


def nine_start(seed=2, spread=0.15):
    rng = np.random.default_rng(seed)
    return (LEADER + polygon_offsets(R, 9, phase=0.3)
            + rng.normal(0.0, spread, (9, 3)) * [1.0, 1.0, 0.0])


def strategy(name, offsets, **gains):
    mod, section = MODULES[name]
    return mod.compiled(section(**gains), *targets.fixed_slots(offsets))


def final_residual(flight, offsets, window=1.0):
    """max over the last ``window`` s of the rigid fit's residual to the target, m."""
    k = int(round(window / (flight.t[1] - flight.t[0])))
    rel = flight.pos[-k:, 1:] - flight.pos[-k:, :1]
    return float(rigid_fit(rel, offsets).residual.max())


def neighbour_distances(pos, r):
    """Distances (m) of every pair of drones closer than r (leader included)."""
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    return dist[np.triu(np.ones_like(dist, dtype=bool), 1) & (dist < r)]


# --- the kernels -------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(MODULES))
def test_compiled_and_uncompiled_kernels_agree(name):
    rng = np.random.default_rng(3)
    n = 5
    offsets = polygon_offsets(R, n, phase=0.2)
    f = strategy(name, offsets)
    for _ in range(5):
        x = rng.normal(size=(n + 1, 12))
        x[:, 6::2] = LEADER + rng.normal(scale=1.5, size=(n + 1, 3))
        i = int(rng.integers(1, n + 1))
        nbr = np.array(sorted(rng.choice([j for j in range(n + 1) if j != i], 3,
                                         replace=False)), dtype=np.int64)
        seen = np.full_like(x, np.nan)
        seen[np.r_[i, nbr]] = x[np.r_[i, nbr]]
        fast, slow = np.zeros(12), np.zeros(12)
        f.update(f.params, i, 1.0, seen, nbr, np.zeros(0), fast)
        uncompiled(f.update)(f.params, i, 1.0, seen, nbr, np.zeros(0), slow)
        assert np.isfinite(fast).all()  # no row outside i and its neighbours was read
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", SHAPED)
def test_the_target_is_an_equilibrium(name):
    """At the target, moving with the leader, every reference is the follower's own slot
    and the leader's velocity."""
    n = 4
    offsets = polygon_offsets(R, n, phase=0.4)
    f = strategy(name, offsets)
    x = np.zeros((n + 1, 12))
    x[:, 6::2] = LEADER + np.vstack([np.zeros(3), offsets])
    x[:, 7::2] = [0.3, -0.2, 0.1]
    for i, nbr in enumerate(complete_graph(n)[1:], start=1):
        ref = np.zeros(12)
        f.update(f.params, i, 0.0, x, nbr, np.zeros(0), ref)
        np.testing.assert_allclose(ref[6::2], x[i, 6::2], atol=1e-12)
        np.testing.assert_allclose(ref[7::2], x[0, 7::2], atol=1e-12)


# --- convergence on integrator agents -----------------------------------------------------
@pytest.mark.parametrize("n", [3, 9])
@pytest.mark.parametrize("name", SHAPED)
def test_integrator_agents_reach_the_polygon(name, n):
    start = X_START if n == 3 else nine_start()
    offsets = slots_for(start)
    flight = fly_agents(strategy(name, offsets), start, duration=30.0,
                        leader=still_leader(LEADER))
    assert final_residual(flight, polygon_offsets(R, n)) < 0.01


@pytest.mark.parametrize("model", ["double", "single"])
def test_integrator_agents_reach_the_polygon_behind_a_moving_leader(model):
    """The references carry the leader's velocity: the formation translates with it."""
    v = np.array([0.2, 0.1, 0.0])

    def moving(t):
        return LEADER + v * t, v, 0.0, 0.0

    offsets = slots_for(X_START)
    for name in SHAPED:
        flight = fly_agents(strategy(name, offsets), X_START, duration=30.0, leader=moving,
                            model=model)
        assert final_residual(flight, polygon_offsets(R, 3)) < 0.01, name


@pytest.mark.parametrize("n", [3, 9])
def test_flocking_agents_form_an_alpha_lattice(n):
    """Every pair within the interaction range r ends within 5 % of the lattice distance d
    (R by default), the leader's pairs included, and the flock comes to rest."""
    start = X_START if n == 3 else nine_start()
    f = strategy("flocking", slots_for(start))
    flight = fly_agents(f, start, duration=40.0, leader=still_leader(LEADER))
    d = f.params.d
    assert d == pytest.approx(R)
    pairs = neighbour_distances(flight.pos[-1], f.params.r)
    assert len(pairs) >= n  # each follower has at least the leader or another neighbour
    assert np.abs(pairs / d - 1).max() < 0.05
    assert np.abs(flight.vel[-1]).max() < 0.01


# --- invariances -------------------------------------------------------------------------
def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _displacements(f, rel, nbrs=None):
    """(n, 3) the position references less the followers' positions, leader at the origin."""
    n = len(rel)
    x = np.zeros((n + 1, 12))
    x[1:, 6::2] = rel
    out = np.zeros((n, 3))
    for i, nbr in enumerate(nbrs or complete_graph(n)[1:], start=1):
        ref = np.zeros(12)
        f.update(f.params, i, 0.0, x, nbr, np.zeros(0), ref)
        out[i - 1] = ref[6::2] - x[i, 6::2]
    return out


@pytest.mark.parametrize("scale", [0.5, 1.7, 3.0])
def test_bearing_law_is_blind_to_scale(scale):
    """Without a scale anchor every scaled copy of the target is an equilibrium, and the
    law's output at a scaled formation is the scaled output (u(s p) = s u(p))."""
    rng = np.random.default_rng(0)
    offsets = polygon_offsets(R, 5)
    f = strategy("bearing", offsets, anchor=0)
    np.testing.assert_allclose(_displacements(f, scale * offsets), 0.0, atol=1e-12)
    p = offsets + rng.normal(scale=0.3, size=offsets.shape)
    np.testing.assert_allclose(_displacements(f, scale * p), scale * _displacements(f, p),
                               atol=1e-12)
    # with the anchor, a scaled copy is no longer at rest
    anchored = strategy("bearing", offsets)
    assert np.abs(_displacements(anchored, scale * offsets)).max() > 0.05 * abs(scale - 1)


def test_bearing_law_without_anchor_keeps_bearings_at_another_scale():
    """The known failure: with the leader as the only known position the followers reach
    the target's bearings at the scale their start leads to, not R."""
    offsets = polygon_offsets(R, 4)
    start = LEADER + 1.6 * offsets + [[0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.0],
                                      [0.1, -0.1, 0.0]]
    flight = fly_agents(strategy("bearing", offsets, anchor=0), start, duration=30.0,
                        leader=still_leader(LEADER))
    rel = flight.pos[-1, 1:] - flight.pos[-1, 0]
    scale = np.linalg.norm(rel, axis=1).mean() / R
    assert scale > 1.3  # not the target's size ...
    # ... but every bearing is the target's: the rigid fit of the rescaled shape is exact
    assert rigid_fit(rel[None] / scale, offsets).residual[0] < 1e-3
    # the anchor fixes it, slowly: the slowest mode (the follower opposite the anchor,
    # collinear with both leaders) decays with a time constant of about 14 s here
    anchored = fly_agents(strategy("bearing", offsets), start, duration=80.0,
                          leader=still_leader(LEADER))
    assert final_residual(anchored, offsets) < 0.01


@pytest.mark.parametrize("angle", [0.3, 2.0, -1.1])
def test_distance_law_is_blind_to_rotation(angle):
    """Rotating the whole formation about the leader rotates the law's output with it, and
    every rotated copy of the target is an equilibrium (distances, no heading)."""
    rng = np.random.default_rng(1)
    offsets = polygon_offsets(R, 5)
    f = strategy("distance", offsets)
    rot = _rz(angle)
    np.testing.assert_allclose(_displacements(f, offsets @ rot.T), 0.0, atol=1e-12)
    p = offsets + rng.normal(scale=0.3, size=offsets.shape) * [1.0, 1.0, 0.0]
    np.testing.assert_allclose(_displacements(f, p @ rot.T), _displacements(f, p) @ rot.T,
                               atol=1e-12)


def test_distance_law_settles_at_the_rotation_its_start_leads_to():
    """From a rotated start the polygon is reached rotated: the fit's rotation, not the
    slots, is where the followers end."""
    offsets = polygon_offsets(R, 3)
    start = LEADER + (offsets + [[0.2, 0.1, 0.0], [0.0, -0.2, 0.0], [-0.1, 0.0, 0.0]]) @ _rz(0.8).T
    flight = fly_agents(strategy("distance", offsets), start, duration=30.0,
                        leader=still_leader(LEADER))
    rel = flight.pos[-1, 1:] - flight.pos[-1, 0]
    assert rigid_fit(rel[None], offsets).residual[0] < 0.01
    assert np.abs(rel - offsets).max() > 0.5  # not at the slots themselves


# --- known failures ----------------------------------------------------------------------
def test_distance_law_on_a_non_rigid_graph_settles_in_another_shape():
    """Every follower hears only the leader (a star): each listed distance (R to the
    leader) is met and the square is not."""
    offsets = polygon_offsets(R, 4)
    ang = np.deg2rad([0.0, 40.0, 80.0, 200.0])
    start = LEADER + 1.2 * np.stack([np.cos(ang), np.sin(ang), np.zeros(4)], axis=-1)
    star = [np.zeros(0, dtype=np.int64)] + [np.array([0], dtype=np.int64)] * 4
    flight = fly_agents(strategy("distance", offsets), start, duration=30.0,
                        leader=still_leader(LEADER), neighbours=star)
    rel = flight.pos[-1, 1:] - flight.pos[-1, 0]
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), R, atol=1e-3)
    assert rigid_fit(rel[None], offsets).residual[0] > 0.3
    # the complete graph (rigid) from the same start reaches the square
    rigid = fly_agents(strategy("distance", offsets), start, duration=30.0,
                       leader=still_leader(LEADER))
    assert final_residual(rigid, offsets) < 0.01


def test_consensus_on_a_disconnected_graph_does_not_converge():
    """Followers 2 and 3 hear only each other: their pair agrees on its own shape but its
    centroid stays where it started (nothing pins it), far from the slots."""
    offsets = slots_for(X_START)
    start = X_START + [[0.0, 0.0, 0.0], [0.6, 0.4, 0.0], [0.6, 0.4, 0.0]]
    cut = [np.zeros(0, dtype=np.int64), np.array([0], dtype=np.int64),
           np.array([3], dtype=np.int64), np.array([2], dtype=np.int64)]
    flight = fly_agents(strategy("consensus", offsets), start, duration=30.0,
                        leader=still_leader(LEADER), neighbours=cut)
    p = flight.pos[-1]
    np.testing.assert_allclose(p[1], LEADER + offsets[0], atol=1e-3)  # it hears the leader
    # within the pair: p_2 - delta_2 = p_3 - delta_3 (their relative shape converged)
    np.testing.assert_allclose(p[2] - offsets[1], p[3] - offsets[2], atol=1e-3)
    # their centroid has not moved: the error is the start's, not zero
    np.testing.assert_allclose(p[2:].mean(axis=0), start[1:].mean(axis=0), atol=1e-6)
    assert np.linalg.norm(p[2] - LEADER - offsets[1]) > 0.5
    connected = fly_agents(strategy("consensus", offsets), start, duration=30.0,
                           leader=still_leader(LEADER),
                           neighbours=[cut[0], np.array([0, 2]), np.array([1, 3]), cut[3]])
    assert final_residual(connected, polygon_offsets(R, 3)) < 0.01


def test_virtual_structure_turns_with_the_leader():
    """The slots turn with the leader's heading; with turn = false they do not."""
    rate = 0.1  # rad/s

    def turning(t):
        return LEADER, np.zeros(3), rate * t, rate

    offsets = slots_for(X_START)
    for turn in (True, False):
        flight = fly_agents(strategy("virtual", offsets, turn=turn), X_START, duration=20.0,
                            leader=turning)
        rel = flight.pos[-1, 1:] - flight.pos[-1, 0]
        heading = rate * flight.t[-1] if turn else 0.0
        np.testing.assert_allclose(rel, offsets @ _rz(heading).T, atol=0.02)


def test_virtual_structure_estimates_the_frame_through_neighbours():
    """A follower that does not hear the leader places the frame from its neighbours'
    slots and reaches its own."""
    offsets = slots_for(X_START)
    chain = [np.zeros(0, dtype=np.int64), np.array([0]), np.array([1]), np.array([2])]
    flight = fly_agents(strategy("virtual", offsets), X_START, duration=30.0,
                        leader=still_leader(LEADER), neighbours=chain)
    np.testing.assert_allclose(flight.pos[-1, 1:], LEADER + offsets, atol=1e-3)


# --- the tables --------------------------------------------------------------------------
def test_tables_refuse_what_the_theory_does_not_allow():
    from quadformation.config.fields import FieldError

    with pytest.raises(FieldError, match="b = 1 < a = 5"):
        baselines.FlockingGains(b=1.0)
    with pytest.raises(FieldError, match="anchor = 7 but there are 3 followers"):
        bearing.compiled(baselines.BearingGains(anchor=7), *targets.fixed_slots(
            polygon_offsets(R, 3)))


# --- the closed loop: the clean x case on the physics ------------------------------------
#: the strategies whose target is the leader-centred polygon, and the followers' counts
POLYGON_FLIGHTS = [(name, n) for name in SHAPED for n in (3, 9)]
FAST_FLIGHT = ("consensus", 3)  # one flight in the default suite (its compile ~8 s)


def fly_x_case(mode, n, *overrides):
    """The x case (scenarios/x.toml) flown by ``mode`` with 3 followers (the file's) or 9
    (:func:`nine_start`)."""
    import json

    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    over = [f"formation.mode={mode}", *overrides]
    if n == 9:
        over.append("formation.followers=" + json.dumps(nine_start().round(3).tolist()))
    res = simulate(load_scenario("scenarios/x.toml", over), progress=False)
    assert res.status == "completed", res.message
    return res


def shape_convergence_time(res, eps=0.01):
    """s, the first time after which the polygon's residual stays under eps (m)."""
    rel = res.state[:, 1:, 6::2] - res.state[:, :1, 6::2]
    residual = rigid_fit(rel, polygon_offsets(R, rel.shape[1])).residual
    above = np.flatnonzero(residual >= eps)
    return 0.0 if not above.size else float(res.t[min(above[-1] + 1, len(res.t) - 1)])


@pytest.mark.parametrize("name, n", [
    pytest.param(*case, marks=() if case == FAST_FLIGHT else pytest.mark.slow)
    for case in POLYGON_FLIGHTS])
def test_closed_loop_reaches_the_polygon(name, n):
    """Consensus, distance, bearing and virtual structure bring the followers onto the
    leader-centred polygon: shape residual under 1 cm over the final 5 s, converged (for
    good) a little after the leader's last step ends at 24.5 s."""
    from quadformation.metrics import compute_metrics

    res = fly_x_case(name, n)
    m = compute_metrics(res)
    assert m.final_window_s == 5.0
    assert m.shape_residual_max_m < 0.01
    assert shape_convergence_time(res) < 30.0


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 9])
def test_closed_loop_flocking_forms_an_alpha_lattice(n):
    """Over the final 5 s every pair within the interaction range is within 5 % of d."""
    res = fly_x_case("flocking", n)
    d = R  # flocking.spacing = 1: the formation's radius
    final = res.t >= res.t[-1] - 5.0
    worst = max(np.abs(neighbour_distances(p, 1.2 * d) / d - 1).max()
                for p in res.state[final, :, 6::2][::25])
    assert worst < 0.05


@pytest.mark.slow
def test_closed_loop_distance_law_on_a_star_settles_in_another_shape():
    """The known failure on the physics: four followers that hear only the leader (a star,
    not rigid) each meet their one distance, R, and keep the angles they started at."""
    import json

    from quadformation.metrics import compute_metrics

    ang = np.deg2rad([0.0, 40.0, 80.0, 200.0])
    start = LEADER + 1.2 * np.stack([np.cos(ang), np.sin(ang), np.zeros(4)], axis=-1)
    res = fly_x_case("distance", 4, "graph.topology=star",
                     "formation.followers=" + json.dumps(start.round(3).tolist()))
    rel = res.state[-1, 1:, 6::2] - res.state[-1, :1, 6::2]
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), R, atol=0.01)
    assert compute_metrics(res).shape_residual_max_m > 0.3


# --- a schedule of shapes (formation.shapes) -----------------------------------------------
TRIANGLE_LINE_TRIANGLE = '[{from = 35.0, shape = "line"}, {from = 65.0, shape = "polygon"}]'


def test_shape_places_are_their_closed_forms():
    from quadformation.geometry import line_offsets, v_offsets

    line = line_offsets(1.2, 4)
    np.testing.assert_allclose(line[:, [0, 2]], 0.0)
    np.testing.assert_allclose(np.sort(line[:, 1]), [-2.4, -1.2, 1.2, 2.4])
    v = v_offsets(1.0, 4, angle=np.deg2rad(30.0))
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), [1.0, 1.0, 2.0, 2.0])
    np.testing.assert_allclose(np.rad2deg(np.arctan2(np.abs(v[:, 1]), -v[:, 0])), 30.0)


def test_a_schedule_moves_each_follower_as_little_as_it_can():
    """Each new shape's places go to the followers by the least total squared distance from
    where they were; a polygon again is the formation's own, slot for slot."""
    import itertools

    from quadformation.config.shapes import shape_schedule

    base = slots_for(X_START)
    rel = X_START - LEADER
    phase = float(np.arctan2(rel[:, 1], rel[:, 0]).min())
    entries = [{"from": 10.0, "shape": "line"}, {"from": 20.0, "shape": "polygon"}]
    times, slots = shape_schedule(entries, base, radius=R, phase=phase)
    np.testing.assert_array_equal(times, [0.0, 10.0, 20.0])
    np.testing.assert_allclose(slots[0], base)
    np.testing.assert_allclose(slots[2], base, atol=1e-12)
    cost = min(((slots[0] - slots[1][list(p)]) ** 2).sum()
               for p in itertools.permutations(range(3)))
    assert ((slots[0] - slots[1]) ** 2).sum() == pytest.approx(cost)


@pytest.mark.parametrize("entry, match", [
    ({"from": 1.0, "shape": "circle"}, "accepted values are 'polygon'"),
    ({"shape": "line"}, "needs from = a time"),
    ({"from": 1.0, "shape": "line", "radius": 2.0}, "radius is not a key of a 'line'"),
    ({"from": 1.0, "shape": "offsets", "offsets": [[1.0, 0.0, 0.0]]}, "needs offsets = 3 rows"),
    ({"from": 1.0, "shape": "v", "angle_deg": 95.0}, r"angle_deg = 95.0 must lie in \(0, 90\)"),
])
def test_a_bad_schedule_is_refused_naming_the_entry(entry, match):
    from quadformation.errors import ScenarioError
    from quadformation.scenario import load_scenario

    from quadformation.config.fields import toml_value

    with pytest.raises(ScenarioError, match=match) as err:
        load_scenario("scenarios/x.toml", ["formation.mode=consensus",
                                            "formation.shapes=" + toml_value([entry])])
    assert "shapes[0]" in str(err.value)
    with pytest.raises(ScenarioError, match="not after the previous"):
        load_scenario("scenarios/x.toml", [
            "formation.shapes=" + toml_value([{"from": 5.0, "shape": "line"},
                                              {"from": 5.0, "shape": "polygon"}])])


@pytest.mark.parametrize("mode", ["potential", "offsets", "flocking"])
def test_strategies_without_slots_refuse_a_schedule(mode):
    from quadformation.errors import ParameterError
    from quadformation.scenario import load_scenario
    from quadformation.sim import build_formation

    sc = load_scenario("scenarios/x.toml", [f"formation.mode={mode}",
                                            "formation.shapes=" + TRIANGLE_LINE_TRIANGLE])
    with pytest.raises(ParameterError, match="formation.shapes is read by the strategies"):
        build_formation(sc)


def _schedule(*entries):
    from quadformation.config.shapes import shape_schedule

    rel = X_START - LEADER
    return shape_schedule(list(entries), slots_for(X_START), radius=R,
                          phase=float(np.arctan2(rel[:, 1], rel[:, 0]).min()))


def _settling(flight, slots, start, end, eps=0.01):
    """s after ``start`` from which the residual to ``slots`` stays under eps until
    ``end`` (inf if it never does)."""
    seg = (flight.t >= start) & (flight.t < end)
    residual = rigid_fit(flight.pos[seg, 1:] - flight.pos[seg, :1], slots).residual
    above = np.flatnonzero(residual >= eps)
    if not above.size:
        return 0.0
    return np.inf if above[-1] + 1 == len(residual) else flight.t[seg][above[-1] + 1] - start


def test_agents_reform_triangle_line_triangle():
    """Every strategy with slots follows the schedule to a line 1.5 m behind the leader and
    back: consensus and the virtual structure re-form within 10 s, the distance and bearing
    laws more slowly (measured on these agents: about 24 and 17 s to the line)."""
    times, slots = _schedule({"from": 20.0, "shape": "line", "behind": R},
                             {"from": 60.0, "shape": "polygon"})
    within = {"consensus": 10.0, "virtual": 10.0, "distance": 35.0, "bearing": 35.0}
    for name, limit in within.items():
        mod, section = MODULES[name]
        flight = fly_agents(mod.compiled(section(), times, slots), X_START, duration=60.0,
                            leader=still_leader(LEADER))
        assert _settling(flight, slots[1], 20.0, 60.0) < limit, name


def test_a_line_through_the_leader_is_rigid_for_no_graph():
    """The known failure of a collinear target: leader and followers on one line have no
    distance or bearing rigidity. Consensus and the virtual structure (positions, not
    distances or bearings) reach it; the distance law creeps (no first-order stiffness
    across the line), the bearing law never gets there (positions along the line free)."""
    times, slots = _schedule({"from": 0.0, "shape": "line"})
    ends = {}
    for name in SHAPED:
        mod, section = MODULES[name]
        flight = fly_agents(mod.compiled(section(), times, slots), X_START, duration=40.0,
                            leader=still_leader(LEADER))
        ends[name] = final_residual(flight, slots[0])
    assert ends["consensus"] < 0.01 and ends["virtual"] < 0.01
    assert ends["distance"] > 0.05
    assert ends["bearing"] > 0.5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["consensus", "virtual"])
def test_closed_loop_reforms_triangle_line_triangle(name):
    """The x case held 95 s: the triangle, a line abreast through the leader from 35 s, the
    triangle again from 65 s. Each shape is re-formed within 10 s of its switch (to 1 cm)
    and held; the metrics fit the shape in force at the end."""
    from quadformation.config.shapes import scenario_schedule
    from quadformation.metrics import compute_metrics

    res = fly_x_case(name, 3, "sim.duration=95", "formation.shapes=" + TRIANGLE_LINE_TRIANGLE)
    times, slots = scenario_schedule(res.scenario)
    np.testing.assert_array_equal(times, [0.0, 35.0, 65.0])
    flight = type("Flight", (), {"t": res.t, "pos": res.state[:, :, 6::2]})
    for s, (start, end) in enumerate([(35.0, 65.0), (65.0, 95.01)], start=1):
        assert _settling(flight, slots[s], start, end) < 10.0
    m = compute_metrics(res)
    assert m.shape_residual_max_m < 0.01
    assert m.min_separation_m > 0.5


# --- a follower that drops out (formation.dropout) ------------------------------------------
DROPOUT = ("formation.followers=[]", "formation.n_followers=4", "formation.dropout=2",
           "formation.dropout_time=30", "sim.duration=50")


def test_after_a_drop_out_the_others_get_the_polygon_of_n_minus_1():
    from quadformation.config.shapes import shape_schedule

    base = polygon_offsets(R, 4, phase=0.1)
    times, slots = shape_schedule([], base, radius=R, phase=0.1, dropout=2, dropout_time=30.0)
    np.testing.assert_array_equal(times, [0.0, 30.0])
    np.testing.assert_allclose(slots[1][1], base[1])  # the failed follower keeps its slot
    rest = slots[1][[0, 2, 3]]
    assert rigid_fit(rest[None], polygon_offsets(R, 3)).residual[0] < 1e-12
    # ... matched to where they were: the least total squared move of all matchings
    import itertools

    moved = ((rest - base[[0, 2, 3]]) ** 2).sum()
    assert moved == pytest.approx(min(((rest[list(p)] - base[[0, 2, 3]]) ** 2).sum()
                                      for p in itertools.permutations(range(3))))


def test_no_drop_out_is_exactly_off():
    from quadformation.loop import LoopConstants
    from quadformation.metrics import OPTIONAL
    from quadformation.scenario import load_scenario
    from quadformation.sim import failure_table

    sc = load_scenario("scenarios/x.toml")
    assert failure_table(sc, 4).shape == (0,)
    assert LoopConstants._field_defaults["failed_from"].shape == (0,)
    assert "dropout_follower" in OPTIONAL  # absent from metrics.json unless recorded
    table = failure_table(load_scenario("scenarios/x.toml", list(DROPOUT)), 5)
    assert table[2] == 30 * 250 and (np.delete(table, 2) == np.iinfo(np.int64).max).all()


def test_a_drop_out_names_a_follower():
    from quadformation.errors import ScenarioError
    from quadformation.scenario import load_scenario

    with pytest.raises(ScenarioError, match=r"dropout = 5: give a follower 1..4"):
        load_scenario("scenarios/x.toml", ["formation.n_followers=4", "formation.followers=[]",
                                            "formation.dropout=5"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["consensus", "virtual"])
def test_closed_loop_rest_reform_after_a_rotor_failure(name):
    """Four followers; follower 2's rotors stop at 30 s: it falls to the floor, unchecked
    (the flight completes), and the other three re-form the triangle, within 10 s; the
    metrics and the summary are theirs and say so."""
    from quadformation.cli import _summary
    from quadformation.metrics import compute_metrics

    res = fly_x_case(name, 4, *DROPOUT)
    after = res.t >= 30.0
    assert (res.thrust[after, 2] == 0.0).all() and (res.thrust[~after, 2] > 0.0).all()
    assert res.state[-1, 2, 10] < 0.3  # on the floor
    m = compute_metrics(res)
    assert (m.dropout_follower, m.dropout_time_s, m.n_followers) == (2, 30.0, 3)
    assert 0.0 < m.reform_time_s < 10.0
    assert m.shape_residual_max_m < 0.01 and m.min_altitude_m > 1.9  # the others'
    written = type("Written", (), {"files": {}, "notes": {}, "errors": {}})()
    assert "drop-out                  follower 2 at 30 s; the others re-formed in" in _summary(
        res.scenario, m, written, None)
