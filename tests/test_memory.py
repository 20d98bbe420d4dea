"""A flight whose arrays cannot be allocated ends with one line naming the size and what to do."""

import resource
import subprocess
import sys
from pathlib import Path

import pytest

from quadformation import cli, inputs, sim
from quadformation.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", ["x", "gusty"])
def test_the_memory_a_flight_holds_ahead_of_the_loop_is_what_the_error_names(name):
    """cli.held_bytes counts exactly the arrays prepare_run holds: the time vector, the
    leader's table and its cached copy, and the disturbance tables that are on."""
    sc = load_scenario(name, duration=0.5)
    inputs._LEADER_TABLES.clear()
    run, t = sim.prepare_run(sc, sim.Loop.build(sc))
    tables = run.tables
    held = t.nbytes + tables.leader_ref.nbytes + tables.thrust_ff.nbytes
    held += sum(a.nbytes for hit in inputs._LEADER_TABLES.values() for a in hit)
    for feature, table in ((sc.sensors, tables.sensor_error), (sc.links, tables.links),
                           (sc.wind, tables.wind)):
        held += table.nbytes if feature.active else 0
    assert cli.held_bytes(sc) == held
    assert (name == "gusty") == (held > 2 * len(t) * cli.HELD_BYTES_PER_UPDATE)


def _limit_address_space():
    six_gib = 6 * 2**30
    resource.setrlimit(resource.RLIMIT_AS, (six_gib, six_gib))


#: `python -m quadformation` on a disk that reports 1 TiB free: the address space, not the
#: disk, is what a test of the memory error limits (the log's files are sparse until written,
#: so they need no free disk to be mapped).
_ON_AN_AMPLE_DISK = """
import shutil, sys
_usage = shutil.disk_usage
def _ample(path):
    return _usage(path)._replace(free=2**40)
shutil.disk_usage = _ample
from quadformation.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_day_long_flight_under_a_6_gib_limit_is_one_line_not_a_traceback(tmp_path):
    """`--duration 86400` under a 6 GiB address-space limit (as `ulimit -v`): its 42 GiB of
    files (the log, the time and the leader's table) cannot be mapped; exit 2, one line
    naming the sizes and what to change. The disk reports room for them whatever this
    machine has free (a fuller disk is refused first, as the next test checks)."""
    proc = subprocess.run([sys.executable, "-c", _ON_AN_AMPLE_DISK, "run", "x", "--no-video",
                           "--no-progress", "--duration", "86400", "--out",
                           str(tmp_path / "day")], capture_output=True, text=True, cwd=REPO,
                          preexec_fn=_limit_address_space, timeout=600)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    (line,) = lines
    assert line.startswith("error: ") and "not enough memory" in line
    sc = load_scenario("x", duration=86400)
    assert cli.held_bytes(sc, streamed=True) == 0  # the x case has no disturbance tables
    assert "holds 0 MiB of tables in memory" in line
    assert f"maps {cli.mapped_bytes(sc) / 2**30:.1f} GiB of files" in line
    for advice in ("--duration", "control_rate", "ulimit -v"):
        assert advice in line, advice
    assert not (tmp_path / "day" / "metrics.json").exists()


def test_a_log_the_output_folders_disk_cannot_hold_is_refused_before_the_flight(
        tmp_path, monkeypatch, capsys):
    """A day-long x flight logs 40.2 GiB. It is refused, before anything flies or is
    written, when that is over 0.9 of what the output folder's disk has free: on a disk with
    40 GiB free (36 GiB), not on one with 45 GiB (40.5 GiB). The line names the size, the
    nearest folder that exists (the run makes its output folder first, to check it can write
    there), its free space and what to change."""
    import shutil
    from collections import namedtuple

    from quadformation.scenario import log_bytes

    sc = load_scenario("x", duration=86400)
    log_size = sim.Loop.build(sc).controller.law().log_size
    assert f"{log_bytes(sc, log_size) / 2**30:.1f}" == "40.2"
    usage = namedtuple("usage", "total used free")
    free = {"GiB": 45.0}
    seen = []

    def disk(path):
        seen.append(Path(path))
        return usage(2**42, 0, int(free["GiB"] * 2**30))

    monkeypatch.setattr(shutil, "disk_usage", disk)
    out = tmp_path / "new" / "day"
    sim._check_log_room(sc, out, log_size)  # fits: no error
    assert seen == [tmp_path]
    free["GiB"] = 40.0
    code = cli.main(["run", "x", "--no-video", "--no-progress", "--duration", "86400", "--out",
                     str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("error: ") and "[sim] duration" in line
    assert f"would take 40.2 GiB and {out} has 40.0 GiB free" in line
    assert "--out" in line and seen[-1] == out
    assert not (tmp_path / "new").exists()  # nothing flown, nothing written: not a folder


def test_metrics_that_do_not_fit_keep_the_flight_on_disk_and_say_so(tmp_path, monkeypatch,
                                                                    capsys):
    from quadformation import metrics
    from quadformation.results import STREAMED, SimResult

    def no_memory(_res):
        raise MemoryError("Unable to allocate 40.2 GiB")

    monkeypatch.setattr(metrics, "compute_metrics", no_memory)
    out = tmp_path / "run"
    code = cli.main(["run", "x", "--no-video", "--no-progress", "--duration", "1", "--out",
                     str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    (line,) = [x for x in err.splitlines() if not x.startswith("note:")]
    assert line.startswith("error: ") and "40.2 GiB" in line and str(out / STREAMED) in line
    back = SimResult.load(out)  # what flew is on disk, complete
    assert back.status == "completed" and len(back.t) == 251


def test_a_long_streamed_flight_keeps_its_time_and_leader_table_on_disk(tmp_path):
    """Longer than inputs.INPUT_CHUNK updates, a streamed flight's time and leader table are
    files beside its log, computed piece by piece: the same bits as in memory."""
    import numpy as np

    from quadformation.results import STREAMED

    sc = load_scenario("x", duration=1.2 * inputs.INPUT_CHUNK / 250)
    loop = sim.Loop.build(sc)
    streamed, t_disk = sim.prepare_run(sc, loop, log_dir=tmp_path / STREAMED)
    memory, t_mem = sim.prepare_run(sc, loop)
    files = {p.name for p in (tmp_path / STREAMED / inputs.INPUTS).iterdir()}
    assert files == {"t.npy", "leader_ref.npy", "thrust_ff.npy"}
    for disk, mem in ((t_disk, t_mem), (streamed.tables.leader_ref, memory.tables.leader_ref),
                      (streamed.tables.thrust_ff, memory.tables.thrust_ff)):
        assert isinstance(disk.base, np.memmap) and not isinstance(mem.base, np.memmap)
        assert disk.tobytes() == mem.tobytes()
    assert len(t_disk) > inputs.INPUT_CHUNK
    assert cli.held_bytes(sc, streamed=True) == 0 < cli.held_bytes(sc)
    assert cli.mapped_bytes(sc) == sum(
        p.stat().st_size - 128 for p in (tmp_path / STREAMED).rglob("*.npy"))
