"""SIGTERM is handled like Ctrl-C: partial results kept, exit 143 (128 + SIGTERM)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from quadformation import cli, signals
from quadformation.results import STREAMED, SimResult
from streamed import wait_for_rows

REPO = Path(__file__).resolve().parent.parent


def test_sigterm_raises_terminated_inside_and_the_old_handler_comes_back():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(signals.Terminated) as info:
        with signals.sigterm_as_interrupt() as received:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises before this returns
    assert received.terminated and isinstance(info.value, KeyboardInterrupt)
    assert "SIGTERM" in str(info.value)
    assert signal.getsignal(signal.SIGTERM) is before
    assert (signals.EXIT_INTERRUPTED, signals.EXIT_TERMINATED) == (130, 143)


def test_only_the_first_sigterm_raises():
    """`timeout` signals its child and then the child's process group: the second SIGTERM
    must not interrupt the writing of what the first one kept."""
    kept = []
    with signals.sigterm_as_interrupt() as received:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except signals.Terminated:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives while the results are written
            time.sleep(0.2)
            kept.append("written")
    assert kept == ["written"] and received.terminated


def test_outside_the_main_thread_nothing_is_installed():
    seen = {}

    def body():
        with signals.sigterm_as_interrupt() as received:
            seen["handler"] = signal.getsignal(signal.SIGTERM)
            seen["received"] = received

    before = signal.getsignal(signal.SIGTERM)
    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen["handler"] is before and not seen["received"].terminated


@pytest.mark.parametrize("terminated", [False, True])
def test_cli_exit_code_tells_sigterm_from_ctrl_c(monkeypatch, capsys, terminated):
    """A KeyboardInterrupt out of a command exits 130; a SIGTERM's Terminated exits 143, and a
    command that returns 130 (it kept its partial results) after a SIGTERM exits 143 too."""
    def raising(_args):
        if terminated:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.sweep_cli.COMMANDS, "sweep-plot", raising)
    assert cli.main(["sweep-plot", "."]) == (143 if terminated else 130)
    err = capsys.readouterr().err
    assert ("SIGTERM" in err) == terminated and "Traceback" not in err

    def returning(_args):
        try:
            if terminated:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)
        except KeyboardInterrupt:
            return cli.EXIT_INTERRUPTED  # what cmd_run does once the partial run is written
        return cli.EXIT_OK

    monkeypatch.setitem(cli.sweep_cli.COMMANDS, "sweep-plot", returning)
    assert cli.main(["sweep-plot", "."]) == (143 if terminated else 0)


@pytest.mark.slow
def test_sigterm_mid_flight_writes_what_flew_and_exits_143(tmp_path):
    """SIGTERM a long CLI run (as `timeout` does): the summary, metrics, figures and the log
    of what flew are written, the streamed log is folded into trajectory.npz, exit 143."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "quadformation", "run", "x", "--no-video", "--no-progress",
           "--duration", "3000", "--set", "output.csv=false", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO)
    wait_for_rows(out, 1000)
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "terminated by SIGTERM" in err, err
    assert "scenario x: interrupted" in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and "SIGTERM" in metrics["message"]
    for name in ("trajectories.png", "distances.png", "inputs.png", "scenario.toml"):
        assert (out / name).stat().st_size > 0, name
    assert not (out / STREAMED).exists()  # trajectory.npz holds it all
    res = SimResult.load(out)
    rows = len(res.t)
    assert 1000 < rows < 3000 * 250 and res.status == "interrupted"
    assert metrics["sim_time_s"] == pytest.approx(res.t[-1])
    assert np.isfinite(res.state).all()
