"""The formation-control metrics (quadformation.formation_metrics) against hand-made
trajectories with closed-form answers, and the graph's history of a flight."""

import math

import numpy as np
import pytest
from scipy.spatial.distance import directed_hausdorff

from quadformation.frames import NX, POS
from quadformation.geometry import polygon_offsets
from quadformation.metrics import compute_metrics
from quadformation.scenario import scenario_from_dict
from quadformation.sim import SimResult

R = 1.5
LEADER = np.array([1.0, 0.0, 2.0])
DT = 0.1


def result(positions, *, n, window=1.0, graph=None, u=None, status="completed"):
    """A SimResult whose drones sit at ``positions`` (T, 1 + n, 3), commands ``u``."""
    T = len(positions)
    sc = scenario_from_dict({"formation": {"n_followers": n, "radius": R},
                             "sim": {"duration": (T - 1) * DT, "final_window": window},
                             "graph": graph or {}}, source="<test>")
    state = np.zeros((T, 1 + n, NX))
    state[:, :, POS] = positions
    z4 = np.zeros((T, 1 + n, 4))
    return SimResult(scenario=sc, t=np.arange(T) * DT, state=state,
                     qpos=np.zeros((T, 1 + n, 7)), qvel=np.zeros((T, 1 + n, 6)),
                     ref=np.zeros_like(state), u=z4 if u is None else u, thrust=z4,
                     rotor_speed=z4, rotor_speed_cmd=z4, saturated=z4.astype(bool),
                     law_log=np.zeros((T, 1 + n, 9)), status=status, message="",
                     wall_time_s=1.0, drone_names=tuple(["leader"] + [f"follower{i}" for i in
                                                                      range(1, n + 1)]))


def frames(rel):
    """(T, 1 + n, 3) from followers' positions relative to the leader (T, n, 3)."""
    T = len(rel)
    return np.concatenate([np.repeat(LEADER[None, None], T, 0), LEADER + rel], axis=1)


def test_a_shrinking_polygon_converges_when_its_slot_error_stays_below_5_cm():
    """Followers at (1 + a e^(-t)) times the polygon: every slot error is R a e^(-t), so the
    formation error falls below 5 cm at t* = ln(R a / 0.05), the first sample after it."""
    n, a = 5, 0.2
    t = np.arange(80) * DT
    rel = (1 + a * np.exp(-t))[:, None, None] * polygon_offsets(R, n)[None]
    m = compute_metrics(result(frames(rel), n=n))
    t_star = math.log(R * a / 0.05)
    assert m.convergence_time_s == pytest.approx(DT * math.ceil(t_star / DT + 1e-12))
    # it never converges if the error grows again at the end
    rel[-3:] *= 1.1
    assert compute_metrics(result(frames(rel), n=n)).convergence_time_s is None


def test_a_turning_perfect_polygon_is_converged_from_the_start():
    """The slots turn with the formation (potential fields hold no heading)."""
    n, T = 4, 30
    ang = 0.3 * np.arange(T) * DT
    c, s = np.cos(ang), np.sin(ang)
    V = polygon_offsets(R, n)
    rel = np.stack([c[:, None] * V[:, 0] - s[:, None] * V[:, 1],
                    s[:, None] * V[:, 0] + c[:, None] * V[:, 1], np.zeros((T, n))], -1)
    m = compute_metrics(result(frames(rel[:, [2, 0, 3, 1]]), n=n))
    assert m.convergence_time_s == 0.0
    assert m.hausdorff_m == pytest.approx(0.0, abs=1e-12)
    assert m.edge_length_error_max == pytest.approx(0.0, abs=1e-12)


def test_hausdorff_and_edge_lengths_of_a_polygon_with_one_follower_pushed_out():
    """One follower moved radially by delta: by the mirror symmetry the fitted slots are the
    polygon itself; Hausdorff of the centroid-aligned sets as scipy computes it, and the
    edge-length errors of that follower's links by hand (complete graph and ring)."""
    n, delta = 6, 0.3
    V = polygon_offsets(R, n)
    P = V.copy()
    P[0] *= 1 + delta / R
    rel = np.repeat(P[None], 15, axis=0)
    m = compute_metrics(result(frames(rel), n=n))
    A, B = P - P.mean(0), V - V.mean(0)
    want = max(directed_hausdorff(A, B)[0], directed_hausdorff(B, A)[0])
    assert m.hausdorff_m == pytest.approx(want, rel=1e-9)

    def edge_error(pairs):
        return max(abs(np.linalg.norm(P[i] - P[j]) - np.linalg.norm(V[i] - V[j]))
                   / np.linalg.norm(V[i] - V[j]) for i, j in pairs)

    assert m.edge_length_error_max == pytest.approx(edge_error([(0, j) for j in range(1, n)]),
                                                    rel=1e-9)
    ring = compute_metrics(result(frames(rel), n=n, graph={"topology": "ring"}))
    assert ring.edge_length_error_max == pytest.approx(edge_error([(0, 1), (0, n - 1)]),
                                                       rel=1e-9)
    star = compute_metrics(result(frames(rel), n=n, graph={"topology": "star"}))
    assert star.edge_length_error_max is None  # no links between followers
    assert star.min_connectivity == pytest.approx(1.0)  # L = 0, B = I


def test_near_misses_count_the_time_a_pair_is_closer_than_twice_the_contact_distance():
    """Table 1: arm 0.225 m + rotor 0.1 m, contact at 0.65 m, a near miss below 1.3 m."""
    n, T = 2, 40
    rel = np.repeat(np.array([[3.0, -2.0, 0.0], [3.0, 2.0, 0.0]])[None], T, 0)
    rel[10:17, 1, 1] = -0.8          # 1.2 m apart for 7 samples
    rel[17:20, 1, 1] = -0.69         # 1.31 m apart: not a near miss
    m = compute_metrics(result(frames(rel), n=n))
    assert m.near_miss_s == pytest.approx(7 * DT)


def test_control_effort_is_the_squared_command_beyond_hover_over_time():
    n, T = 3, 20
    rel = np.repeat(polygon_offsets(R, n)[None], T, 0)
    res = result(frames(rel), n=n)
    mg = res.scenario.quadrotor.hover_thrust
    u = np.zeros((T, 1 + n, 4))
    u[:, :, 0] = mg
    u[:, 1:, 0] += 1.0               # 1 N above hover
    u[:, 1:, 3] = 0.5                # and 0.5 N m of yaw torque
    u[:, 0] = 99.0                   # the leader's commands are not the formation's
    res = result(frames(rel), n=n, u=u)
    assert compute_metrics(res).control_effort == pytest.approx(n * T * DT * (1 + 0.25))


def test_a_follower_cut_off_is_named_with_the_time_and_zero_connectivity():
    """A range graph (2 m): follower 3 drifts away from everybody at sample 12."""
    n, T = 3, 30
    rel = np.repeat(np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])[None], T, 0)
    rel[12:, 2] = [6.0, 0.0, 0.0]
    res = result(frames(rel), n=n, graph={"topology": "range", "range": 2.0,
                                          "leader": "range"})
    m = compute_metrics(res)
    assert m.isolated_followers == "follower3 (1.20 s)"
    assert m.min_connectivity == pytest.approx(0.0, abs=1e-12)
    from quadformation.formations.graph import history

    h = history(res.scenario.graph, res.state)
    assert list(h.changes) == [0, 12]
    assert list(h.edges[:12]) == [3 + 3 + 3] * 12 and list(h.edges[12:]) == [2 + 2] * 18
    assert h.tables[1][1][3] == 0  # nobody in follower 3's row
    # before the cut every drone is within 2 m of every other (the followers 2 m and
    # sqrt(2) m apart, 1 m from the leader): L + B = 4 I - J, eigenvalues 1, 4, 4
    assert h.connectivity[0] == pytest.approx(1.0)
    whole = compute_metrics(result(frames(rel[:12]), n=n, graph={
        "topology": "range", "range": 2.0, "leader": "range"}))
    assert whole.isolated_followers == "" and whole.min_connectivity > 0
