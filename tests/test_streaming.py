"""The log streams to disk as it is flown: bounded by disk, and a killed run keeps its rows."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadformation import logstore
from quadformation.results import STREAMED, SimResult
from quadformation.scenario import load_scenario
from quadformation.sim import simulate
from streamed import wait_for_rows


def test_streamed_log_equals_the_in_memory_one(tmp_path):
    sc = load_scenario("gusty", ["sim.duration=1.5", "sim.final_window=1"])
    streamed = simulate(sc, progress=False, log_dir=tmp_path / STREAMED)
    memory = simulate(sc, progress=False)
    back = SimResult.load(tmp_path)  # no trajectory.npz: read from the streamed log
    for name, arr in memory.arrays().items():
        np.testing.assert_array_equal(getattr(streamed, name), arr, err_msg=name)
        np.testing.assert_array_equal(getattr(back, name), arr, err_msg=name)
    assert back.status == "completed" and back.law == "pdc"
    assert logstore.bytes_per_row(4, 9, measured=True) == sum(
        a[0].nbytes for name, a in logstore.allocate(1, 4, 9, measured=True).items())


@pytest.mark.slow
def test_sigkill_mid_flight_keeps_every_row_up_to_the_last_mark(tmp_path):
    """SIGKILL a long CLI run; what it flew reads back and equals the same flight's rows."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "quadformation", "run", "x", "--no-video", "--no-progress",
           "--duration", "3000", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wait_for_rows(out, 2000, poll=0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "trajectory.npz").exists()
    res = SimResult.load(out)
    rows = len(res.t)
    assert rows > 2000 and rows % logstore.MARK_EVERY == 0 and res.status == "flying"
    assert np.isfinite(res.state).all()
    again = simulate(load_scenario("x", ["sim.duration=12", "sim.final_window=5"]),
                     progress=False)
    k = min(rows, len(again.t))
    np.testing.assert_array_equal(res.state[:k], again.state[:k])


def test_log_size_comes_from_the_logs_layout_and_the_flight_that_runs():
    from quadformation.errors import ParameterError
    from quadformation.scenario import log_bytes
    from quadformation.sim import Loop, prepare_run

    for extra in ([], ["sensors.position_noise=0.01", "control.law=pid"], ["control.law=lqr"]):
        sc = load_scenario("x", extra, duration=0.2)
        run, _ = prepare_run(sc, Loop.build(sc))
        assert log_bytes(sc) == sum({id(a): a.nbytes for a in run.log}.values())
    # a day-long file flown for --duration 1 is checked as the 1 s it flies
    day = ["sim.duration=86400"]
    short = load_scenario("x", day, duration=1.0)
    assert (short.sim.duration, short.sim.final_window) == (1.0, 1.0)
    assert simulate(short, progress=False).status == "completed"
    with pytest.raises(ParameterError, match="log_dir"):  # 43 GB will not fit in memory
        simulate(load_scenario("x", day), progress=False)


def test_a_log_folder_reused_by_a_new_flight_holds_only_that_flight(tmp_path):
    """A second flight streamed into the folder of an earlier one (``run --force`` into the
    same --out after a killed run) reads back as itself alone: the earlier flight's wind
    table, measured states and long-flight times, which the new one does not write, are
    gone instead of being read as the new flight's."""
    log_dir = tmp_path / STREAMED
    simulate(load_scenario("gusty", ["sim.duration=0.5", "sim.final_window=0.5"]),
             progress=False, log_dir=log_dir)
    (log_dir / "inputs").mkdir(exist_ok=True)
    np.save(log_dir / "inputs" / "t.npy", np.full(1000, 7.0))  # as a long flight leaves
    calm = load_scenario("x", ["sim.duration=0.5", "sim.final_window=0.5"])
    memory = simulate(calm, progress=False)
    simulate(calm, progress=False, log_dir=log_dir)
    back = SimResult.from_log(log_dir)
    assert back.wind is None and back.measured is None
    np.testing.assert_array_equal(back.t, memory.t)
    for name, arr in memory.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), arr, err_msg=name)
    assert sorted(p.name for p in log_dir.rglob("*.npy")) == sorted(
        f"{name}.npy" for name in logstore.LAYOUT if name != "measured")  # x: no sensors
