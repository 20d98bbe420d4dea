"""The interactive 3-D replay (quadformation/replay.py): a Rerun recording of a run, read
back with rerun's own reader (rerun.chunk.RrdReader): its entities, its time range and its
values against the log and closed forms. Skips when rerun-sdk (the 'replay' extra) is not
installed; the error without it does not."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from quadformation.scenario import load_scenario

R = 1.5  # the x case's formation radius, m
NAMES = ("leader", "follower1", "follower2", "follower3")


def fake_run(seconds: float = 2.0, hz: float = 100.0):
    """The x case's layout: the leader flies +x at 0.5 m/s and yaws at 0.2 rad/s; each
    follower 0.1 m beyond R at a fixed bearing; commands u_j = j + drone index."""
    from quadformation.results import SimResult

    sc = load_scenario("x")
    t = np.arange(0.0, seconds + 1e-9, 1.0 / hz)
    T, n = len(t), len(NAMES)
    qpos = np.zeros((T, n, 7))
    qpos[:, 0, 0] = 1.0 + 0.5 * t
    qpos[:, 0, 2] = 2.0
    for i in range(1, n):
        a = 2 * math.pi * i / 3
        qpos[:, i, :3] = qpos[:, 0, :3] + (R + 0.1) * np.array([math.cos(a), math.sin(a), 0])
    half = 0.1 * t  # yaw 0.2 t: quaternion (cos, 0, 0, sin) of half the angle
    qpos[..., 3] = np.cos(half)[:, None]
    qpos[..., 6] = np.sin(half)[:, None]
    state = np.zeros((T, n, 12))
    state[..., 6], state[..., 8], state[..., 10] = qpos[..., 0], qpos[..., 1], qpos[..., 2]
    state[..., 0] = 0.1                      # roll 0.1 rad: tilt 5.73 deg
    ref = state.copy()
    ref[:, 0, 6] += 0.03                     # the leader 3 cm behind its reference
    u = np.zeros((T, n, 4)) + np.arange(1, 5)[None, None, :] + np.arange(n)[None, :, None]
    return SimResult(scenario=sc, t=t, state=state, qpos=qpos, qvel=np.zeros((T, n, 6)),
                     ref=ref, u=u, thrust=np.zeros_like(u), rotor_speed=np.zeros_like(u),
                     rotor_speed_cmd=np.zeros_like(u), saturated=np.zeros(u.shape, bool),
                     law_log=np.zeros((T, n, 9)), status="completed", message="",
                     wall_time_s=0.0, drone_names=NAMES)


def read_back(path):
    """entity -> (timelines, record batches) of a recording, by rerun's own reader."""
    from rerun.chunk import RrdReader

    out: dict[str, tuple[set, list]] = {}
    for chunk in RrdReader(path).stream():
        timelines, batches = out.setdefault(chunk.entity_path, (set(), []))
        timelines.update(chunk.timeline_names)
        batches.append(chunk.to_record_batch())
    return out


def column(batches, name: str) -> list:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def seconds(batches) -> np.ndarray:
    import pyarrow as pa

    vals = [b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches
            if "sim_time" in b.schema.names]
    return np.sort(np.concatenate(vals)) / 1e9


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (the 'replay' extra)")
    from quadformation.replay import write_replay

    res = fake_run()
    path = write_replay(res, tmp_path_factory.mktemp("replay") / "x.rrd")
    return res, path, read_back(path)


def test_the_recording_holds_every_entity(recording):
    res, path, ents = recording
    timed = ({f"/world/{k}/{n}" for k in ("drones", "trails") for n in NAMES}
             | {f"/world/links/leader-{n}" for n in NAMES[1:]}
             | {"/world/reference/leader", "/errors/leader_tracking_m",
                "/errors/radius_m/worst", "/errors/neighbour_m/worst"}
             | {f"/errors/radius_m/{n}" for n in NAMES[1:]}
             | {f"/attitude/{n}/tilt_deg" for n in NAMES}
             | {f"/inputs/{n}/u{j}" for n in NAMES for j in range(1, 5)})
    static = ({f"/world/drones/{n}/body" for n in NAMES} | {f"/world/paths/{n}" for n in NAMES}
              | {"/world", "/title", "/world/reference/path", "/world/reference/waypoints"})
    found = {e for e in ents if not e.startswith("/__")}   # /__properties: rerun's own
    assert found == timed | static
    for e in timed:
        assert ents[e][0] == {"sim_time"}, e
    for e in static - timed:
        assert ents[e][0] == set(), e


def test_its_time_range_is_the_runs(recording):
    res, _, ents = recording
    drone = seconds(ents["/world/drones/leader"][1])
    np.testing.assert_allclose(drone, res.t, atol=1e-9)            # every log row
    for e in ("/world/links/leader-follower1", "/world/trails/leader",
              "/world/reference/leader"):
        s = seconds(ents[e][1])
        assert s[0] == pytest.approx(0.0) and s[-1] == pytest.approx(res.t[-1]), e
        assert 5 <= len(s) < len(res.t), e                           # thinned to watch


def test_poses_errors_and_inputs_read_back(recording):
    res, _, ents = recording
    batches = ents["/world/drones/follower2"][1]
    pos = np.array(column(batches, "Transform3D:translation"), float).reshape(-1, 3)
    np.testing.assert_allclose(pos, res.qpos[:, 2, :3], atol=1e-5)
    quat = np.array(column(batches, "Transform3D:quaternion"), float).reshape(-1, 4)
    np.testing.assert_allclose(quat[:, 3], np.cos(0.1 * res.t), atol=1e-6)   # (x, y, z, w)
    np.testing.assert_allclose(quat[:, 2], np.sin(0.1 * res.t), atol=1e-6)

    def scalars(entity):
        return np.array(column(ents[entity][1], "Scalars:scalars"), float).ravel()

    np.testing.assert_allclose(scalars("/errors/radius_m/worst"), 0.1, atol=1e-9)
    np.testing.assert_allclose(scalars("/errors/leader_tracking_m"), 0.03, atol=1e-9)
    # neighbours 2 (R + 0.1) sin 60 deg apart, d = 2 R sin 60 deg: error 0.2 sin 60 deg
    np.testing.assert_allclose(scalars("/errors/neighbour_m/worst"),
                               0.2 * math.sin(math.pi / 3), atol=1e-9)
    np.testing.assert_allclose(scalars("/attitude/leader/tilt_deg"), math.degrees(0.1),
                               atol=1e-9)
    np.testing.assert_allclose(scalars("/inputs/follower3/u2"), 2 + 3)
    labels = column(ents["/world/reference/waypoints"][1], "Points3D:labels")
    assert labels == [[str(k) for k in range(1, 8)]]        # the x case's seven waypoints


def test_a_graph_or_obstacle_is_one_more_layer(tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (the 'replay' extra)")
    import rerun as rr

    from quadformation.replay import DEFAULT_LAYERS, edges_layer, write_replay

    def obstacles(rec, run):
        rec.log("world/obstacles/pillar", rr.Boxes3D(half_sizes=[[0.2, 0.2, 1.5]],
                                                      centers=[[4.0, 0, 1.5]]), static=True)

    ring = edges_layer([(1, 2), (2, 3), (3, 1)], root="world/graph")
    path = write_replay(fake_run(seconds=0.5), tmp_path / "g.rrd",
                        layers=DEFAULT_LAYERS + (ring, obstacles))
    ents = read_back(path)
    assert {"/world/graph/follower1-follower2", "/world/graph/follower3-follower1",
            "/world/obstacles/pillar"} <= set(ents)


def test_the_cli_writes_a_saved_runs_replay(tmp_path, capsys):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (the 'replay' extra)")
    from quadformation.cli import main

    run = fake_run(seconds=0.5).save(tmp_path / "run")
    assert main(["replay", str(run)]) == 0
    assert (run / "x.rrd").is_file() and "rerun " in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "nothing")]) == 2
    assert "output folder of a run" in capsys.readouterr().err


def test_without_rerun_it_says_what_to_install(tmp_path, monkeypatch):
    from quadformation.replay import ReplayError, write_replay

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    with pytest.raises(ReplayError, match=r"quadformation\[replay\]"):
        write_replay(fake_run(seconds=0.1), tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()
