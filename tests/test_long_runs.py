"""After a long flight: metrics in pieces, trajectory.npz from the memory-mapped log,
trajectory.csv in pieces, a log too large for an npz kept as the run's trajectory, and
figures drawn from a thinned view. Each forced on a short run by a small piece size."""

from __future__ import annotations

import dataclasses
import json
import tracemalloc

import numpy as np
import pytest

from quadformation import cli, inputs, metrics, outputs, plots, sim
from quadformation.frames import POS, Z
from quadformation.results import STREAMED, STREAMED_INPUTS, SimResult, write_npz
from quadformation.scenario import load_scenario

#: Metrics that are means (sums over pieces): equal up to the order of the summation.
MEANS = ("leader_tracking_rmse_m", "radius_error_rms_m", "neighbour_error_rms_m",
         "shape_residual_rms_m")


@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    """A 3 s gusty flight (sensor noise and wind: every optional array) streamed to disk,
    its time and leader tables too (inputs.INPUT_CHUNK lowered): its arrays are maps."""
    chunk, inputs.INPUT_CHUNK = inputs.INPUT_CHUNK, 100
    try:
        log = tmp_path_factory.mktemp("flight") / STREAMED
        res = simulate_quietly(load_scenario("gusty", duration=3.0), log)
    finally:
        inputs.INPUT_CHUNK = chunk
    assert (log / STREAMED_INPUTS / "t.npy").is_file()
    return res


def simulate_quietly(sc, log_dir=None):
    return sim.simulate(sc, progress=False, log_dir=log_dir)


def is_mapped(a) -> bool:
    """True for a view (of a view ...) of a memory-mapped file."""
    while a is not None and not isinstance(a, np.memmap):
        a = a.base
    return a is not None


def assert_same_metrics(got: dict, want: dict):
    for name, value in want.items():
        if name in MEANS:
            assert got[name] == pytest.approx(value, rel=1e-12, abs=0, nan_ok=True), name
        else:  # extremes, counts, facts: the same bits
            assert got[name] == value or (np.isnan(got[name]) and np.isnan(value)), name


@pytest.mark.parametrize("chunk", [1, 97])
def test_metrics_in_pieces_equal_the_whole_run_at_once(streamed, monkeypatch, chunk):
    res = streamed
    assert is_mapped(res.state) and is_mapped(res.t) and len(res.t) == 751
    whole = metrics.compute_metrics(res).as_dict()
    monkeypatch.setattr(metrics, "CHUNK", chunk)
    assert_same_metrics(metrics.compute_metrics(res).as_dict(), whole)
    # and the whole run against independent sums of numpy's norms
    p = res.positions
    err = np.linalg.norm(p[:, 0] - res.ref[:, 0, POS], axis=-1)
    assert whole["leader_tracking_rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)),
                                                            rel=1e-12)
    r = np.linalg.norm(p[:, 1:] - p[:, :1], axis=-1) - res.scenario.formation.radius
    assert whole["radius_error_worst_m"] == np.abs(r).max()
    assert whole["radius_error_rms_m"] == pytest.approx(np.sqrt(np.mean(r**2)), rel=1e-12)
    assert whole["min_altitude_m"] == res.state[..., Z].min()
    assert whole["max_tilt_deg"] == metrics.tilt_deg(res.state).max()
    assert whole["rotor_saturation_fraction"] == res.saturated.mean()


def test_a_window_over_many_pieces_fits_each_sample_as_at_once(monkeypatch):
    """Diverged samples (NaN, inf) and a huge scale inside a window of many pieces."""
    from test_metrics import hold, result
    from quadformation.geometry import polygon_offsets

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 4):
        p = hold(polygon_offsets(1.5, n), T=121) + rng.normal(0, 0.05, (121, n + 1, 3))
        p[60, -1], p[70, 0], p[100:] = np.nan, np.inf, p[100:] * 1e30
        res = result(p, n=n, window=10.0)
        whole = metrics.compute_metrics(res).as_dict()
        with monkeypatch.context() as m:
            m.setattr(metrics, "CHUNK", 13)
            assert_same_metrics(metrics.compute_metrics(res).as_dict(), whole)


def test_trajectory_npz_from_the_mapped_log_loads_back_equal(streamed, tmp_path):
    res = streamed
    res.save(tmp_path)  # trajectory.npz and scenario.toml
    back = SimResult.load(tmp_path)
    assert back.arrays().keys() == res.arrays().keys() >= {"measured", "wind"}
    for name, a in res.arrays().items():
        b = getattr(back, name)
        assert b.dtype == a.dtype and b.tobytes() == np.ascontiguousarray(a).tobytes(), name


def test_trajectory_npz_streams_a_mapped_array_without_holding_it(streamed, tmp_path):
    """np.savez writes an array 16 MiB at a time (numpy.lib.format.write_array into the
    zip member): a 128 MiB map costs about one such piece (16.3 MiB measured), not itself."""
    big = np.lib.format.open_memmap(tmp_path / "big.npy", mode="w+", dtype=float,
                                    shape=(2**21, 8))  # 128 MiB, sparse: zeros
    big[-1] = 1.0
    big.flush()
    res = dataclasses.replace(streamed, qpos=np.load(tmp_path / "big.npy", mmap_mode="r"))
    tracemalloc.start()
    try:
        write_npz(res, tmp_path / "trajectory.npz")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 40 * 2**20, peak
    with np.load(tmp_path / "trajectory.npz") as z:
        assert z["qpos"].shape == big.shape and z["qpos"][-1].sum() == 8.0


def reference_csv(res, path):
    """trajectory.csv as it was written before: the whole table at once."""
    T, N = res.state.shape[:2]
    table = np.concatenate([
        np.repeat(res.t, N)[:, None], np.tile(np.arange(N), T)[:, None],
        res.state.reshape(T * N, -1), res.ref.reshape(T * N, -1), res.u.reshape(T * N, -1),
        res.thrust.reshape(T * N, -1), res.rotor_speed.reshape(T * N, -1),
        res.saturated.reshape(T * N, -1).astype(float)], axis=1)
    fmt = ["%.4f", "%d"] + ["%.7g"] * (table.shape[1] - 6) + ["%d"] * 4
    np.savetxt(path, table, delimiter=",", header=",".join(outputs._csv_columns()),
               comments="", fmt=fmt)


def test_trajectory_csv_in_pieces_is_the_text_of_the_whole(streamed, tmp_path, monkeypatch):
    res = streamed
    reference_csv(res, tmp_path / "whole.csv")
    monkeypatch.setattr(outputs, "CSV_CHUNK_ROWS", 7)  # 1 time row (4 drones) per piece
    outputs.write_csv(res, tmp_path / "pieces.csv")
    text = (tmp_path / "pieces.csv").read_bytes()
    assert text == (tmp_path / "whole.csv").read_bytes()
    assert text.count(b"\n") == 1 + len(res.t) * res.n_drones


def test_a_run_too_large_for_an_npz_keeps_its_log_as_its_trajectory(tmp_path, monkeypatch,
                                                                   capsys):
    monkeypatch.setattr(outputs, "NPZ_MAX_BYTES", 0)
    monkeypatch.setattr(inputs, "INPUT_CHUNK", 100)  # the times are a file too
    out = tmp_path / "run"
    code = cli.main(["run", "x", "--no-video", "--no-progress", "--duration", "1", "--out",
                     str(out)])
    stdout = capsys.readouterr().out
    assert code == cli.EXIT_OK
    assert "note: trajectory.npz not written" in stdout and "stay in log/" in stdout
    assert "note: trajectory.csv not written" in stdout
    assert not (out / "trajectory.npz").exists() and not (out / "trajectory.csv").exists()
    assert (out / "trajectories.png").is_file() and (out / "metrics.json").is_file()
    back = SimResult.load(out)
    assert back.status == "completed" and len(back.t) == 251
    assert is_mapped(back.t) and is_mapped(back.state)
    assert back.t.tobytes() == (np.arange(251) * (1.0 / 250)).tobytes()
    saved = json.loads((out / "metrics.json").read_text())
    assert back.wall_time_s == saved["wall_time_s"] > 0
    again = metrics.compute_metrics(back).as_dict()
    assert again["leader_tracking_rmse_m"] == saved["leader_tracking_rmse_m"]
    assert again["max_tilt_deg"] == saved["max_tilt_deg"]


def test_the_streamed_inputs_folder_is_the_flights():
    assert STREAMED_INPUTS == inputs.INPUTS


def test_a_long_run_is_drawn_from_every_kth_sample_and_its_last(monkeypatch):
    from test_plots import fake_result

    res = fake_result()  # 401 samples at 100 Hz
    fig = plots.distances_figure(res)
    (line, *_) = fig.axes[0].get_lines()
    assert np.array_equal(line.get_xdata(), res.t)  # short: every sample, as before
    assert "drawn" not in fig.axes[0].get_title()
    monkeypatch.setattr(plots, "PLOT_MAX_SAMPLES", 50)
    view, every = plots.drawn_view(res)
    rows = np.r_[0:401:9, 400]
    assert every == 9 == -(-401 // 50) and np.array_equal(view.t, res.t[rows])
    assert np.array_equal(view.state, res.state[rows]) and len(view.qpos) == 0
    fig = plots.distances_figure(res)
    (line, *_) = fig.axes[0].get_lines()
    assert np.array_equal(line.get_xdata(), res.t[rows])
    assert len(line.get_xdata()) <= plots.PLOT_MAX_SAMPLES + 1
    assert "(1 sample in 9 drawn)" in fig.axes[0].get_title()
    fig = plots.trajectories_figure(res)
    assert "1 sample in 9 drawn" in fig.get_suptitle()
    end = [ln for ln in fig.axes[1].get_lines() if ln.get_marker() == "s"][0]
    assert np.array_equal(end.get_xydata()[0], res.positions[-1, 0, :2])  # the last sample
    # a result whose ref was not kept (a batch flown for its rows) carries the leader's
    # table: thinned with the rest, and the leader's error drawn as from ref itself
    import dataclasses

    lean = dataclasses.replace(res, ref=res.ref[:0], leader_ref=res.ref[:, 0].copy())
    view, _ = plots.drawn_view(lean)
    assert np.array_equal(view.leader_reference, res.ref[rows, 0]) and len(view.ref) == 0
    drawn = [plots.distances_figure(r).axes[-1].get_lines()[0].get_ydata() for r in (res, lean)]
    assert len(drawn[0]) == len(rows) and np.array_equal(drawn[0], drawn[1])


def test_rotor_lag_is_found_piece_by_piece(monkeypatch):
    from test_plots import fake_result

    res = fake_result()
    monkeypatch.setattr(plots, "COMPARE_BYTES", 1)  # one sample per piece
    assert not plots.has_disturbances(res)
    cmd = res.rotor_speed.copy()
    cmd[-1, 2, 3] += 1e-9
    assert plots.has_disturbances(dataclasses.replace(res, rotor_speed_cmd=cmd))
