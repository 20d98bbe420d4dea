"""Reliability: bad input never reaches a traceback and names its key, outputs are atomic,
a run never silently replaces another scenario's results (docs/reliability.md)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from quadformation import cli, files, outputs, results
from quadformation.errors import ScenarioError
from quadformation.scenario import load_scenario

QUICK = ["--no-video", "--no-progress", "--duration", "0.2", "--set", "output.figures=false",
         "--set", "output.csv=false"]


def run(capsys, *args):
    """cli.main in-process; any exception escaping it fails the test (argparse's usage
    errors exit through SystemExit: their code is returned)."""
    try:
        code = cli.main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


# --- class 1 and 3 of the fuzz findings: every rejection at load names its key(s) -------

@pytest.mark.parametrize("override,keys", [
    ("sim.max_distance=1" + "0" * 400, ["sim.max_distance", "finite"]),
    ("leader.step=1e-300", ["[leader] step"]),
    ("leader.goal=[1e300, 0, 2]", ["[leader] goal", "max_distance"]),
    ("quadrotor.max_rotor_speed=1e300", ["[quadrotor] max_rotor_speed"]),
    ("fuzzy.tilt_spacing_deg=1e-300", ["[fuzzy] tilt_spacing_deg"]),
    ("quadrotor.mass=1e-6", ["[quadrotor] mass"]),
    ("quadrotor.gravity=1e-300", ["[quadrotor] gravity"]),
    ("quadrotor.Kftx=1e300", ["[quadrotor] Kftx"]),
    ("quadrotor.mass=5", ["quadrotor.mass", "quadrotor.max_rotor_speed"]),
    ("formation.followers=[[1, 0, 2], [3, 3, 3]]", ["[formation] followers", "[leader] start"]),
    ("formation.radius=1e-300", ["[formation] radius"]),
    ("leader.move_time=1e-300", ["[leader] move_time"]),
    ("formation.k_att=1e300", ["[formation] k_att"]),
    ("leader.yaw_deg=1e300", ["[leader] yaw_deg"]),
])
def test_issue_examples_are_rejected_at_load_naming_the_key(capsys, override, keys):
    extra = ["--set", "formation.followers=[]"] if override.startswith("formation.radius") else []
    code, out, err = run(capsys, "run", "x", *QUICK, *extra, "--set", override)
    assert code == 2, err
    assert err.startswith("error: --set ")  # a --set error names --set, not the file
    for key in keys:
        assert key in err, (key, err)
    assert "scenario x:" not in out  # refused before flying


def test_text_after_a_set_value_is_an_error_not_dropped():
    with pytest.raises(ScenarioError, match="more than one value.*seed"):
        load_scenario("x", ["quadrotor.mass=0.5\nseed=-1"])
    with pytest.raises(ScenarioError, match="not one TOML value"):
        load_scenario("x", ['output.dir="a\nb'])
    # a multi-line array is still one value
    assert load_scenario("x", ["leader.goal=[5,\n 0, 2]"]).leader.goal == [5.0, 0.0, 2.0]
    assert load_scenario("x", ["sim.integrator=rk4"]).sim.integrator == "rk4"  # bare word


def test_deep_nesting_and_huge_files_are_refused_before_parsing(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")  # RecursionError in tomllib
    with pytest.raises(ScenarioError, match="deep.toml: arrays or tables nested 2000 deep"):
        load_scenario(deep)
    # brackets inside strings and comments do not count
    fine = tmp_path / "fine.toml"
    fine.write_text('description = "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["\n# {{{{{{{{{{{{{{{{'
                    "{{{{{{{{{{{{{{{{{{{{{\n")
    assert load_scenario(fine).description.startswith("[[[")
    big = tmp_path / "big.toml"
    big.write_text("#" * (2 * 2**20))
    with pytest.raises(ScenarioError, match="big.toml: larger than"):
        load_scenario(big)
    huge = tmp_path / "huge.toml"
    huge.write_text("seed = " + "7" * 5000 + "\n")  # ValueError in tomllib's int()
    with pytest.raises(ScenarioError, match="huge.toml: not valid TOML"):
        load_scenario(huge)
    with pytest.raises(ScenarioError, match="sim.max_distance.*expected a number"):
        load_scenario("x", ["sim.max_distance=" + "7" * 5000])
    with pytest.raises(ScenarioError, match="nested more than"):
        load_scenario("x", ["leader.goal=" + "[" * 100 + "]" * 100])


def test_unreadable_paths_are_reported(tmp_path, monkeypatch):
    folder = tmp_path / "afolder.toml"
    folder.mkdir()
    with pytest.raises(ScenarioError, match="afolder.toml: a folder"):
        load_scenario(folder)
    with pytest.raises(ScenarioError, match="NUL"):
        load_scenario("x\x00y")
    locked = tmp_path / "locked.toml"
    locked.write_text("")

    def refuse(self, *a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "open", refuse)  # as root, chmod 000 would not stop a read
    with pytest.raises(ScenarioError, match="locked.toml: cannot be read .Permission denied"):
        load_scenario(locked)


@pytest.mark.parametrize("args,fragment", [
    (["--set", 'output.dir="a\\u0000b"'], "[output] dir"),
    (["--out", "a\x00b"], "--out"),
    (["--out", "x" * 300], "--out"),
])
def test_bad_output_paths_are_refused_before_the_flight(capsys, tmp_path, monkeypatch, args,
                                                       fragment):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "run", "x", *QUICK, *args)
    assert code == 2 and fragment in err and "scenario x:" not in out, err


# --- class 5: a wrong shape cannot read as right; the pre-flight warning ------------------

def test_an_error_before_the_flight_removes_only_the_folders_it_made(tmp_path, monkeypatch):
    from quadformation.files import removed_if_empty

    monkeypatch.chdir(tmp_path)
    for name in ("alpha", "beta", "omega"):  # a user's empty folders beside the output
        (tmp_path / name / "empty_sub").mkdir(parents=True)
    with pytest.raises(RuntimeError):  # new/../run is ./run: ./new/.. is the folder itself
        with removed_if_empty(Path("new/../run")):
            Path("new/../run").mkdir(parents=True)
            raise RuntimeError("design failed")
    assert not (tmp_path / "run").exists()
    assert all((tmp_path / name / "empty_sub").is_dir() for name in ("alpha", "beta", "omega"))
    # a new parent holding another run's (still empty) folder keeps it, and stays
    with pytest.raises(RuntimeError):
        with removed_if_empty(Path("batch/a")):
            Path("batch/a/rows").mkdir(parents=True)
            Path("batch/b").mkdir()  # another run, started meanwhile
            raise RuntimeError("no scheduler")
    assert not (tmp_path / "batch" / "a").exists() and (tmp_path / "batch" / "b").is_dir()


def test_off_plane_start_of_four_followers_warns_before_the_flight(capsys, tmp_path):
    square = "[[2.5, 0, 2], [1, 1.5, 2], [-0.5, 0, 2], [1, -1.5, 2]]"
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", str(tmp_path / "a"),
                         "--set", f"formation.followers={square}")
    assert code == 0 and "warning" not in err
    off = square.replace("[1, -1.5, 2]", "[1, -1.2, 3]")
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", str(tmp_path / "b"),
                         "--set", f"formation.followers={off}")
    assert code == 0
    assert "warning:" in err and "plane through the leader" in err and "offsets" in err
    metrics = json.loads((tmp_path / "b" / "metrics.json").read_text())
    for key in ("shape_residual_max_m", "shape_residual_rms_m", "neighbour_spread_m",
                "radius_error_worst_m", "radius_error_rms_m", "neighbour_error_worst_m",
                "neighbour_error_rms_m"):
        assert isinstance(metrics[key], float), key


# --- CLI conventions ------------------------------------------------------------------------

def test_a_run_never_silently_replaces_another_scenarios_results(capsys, tmp_path):
    out_dir = str(tmp_path / "r")
    assert run(capsys, "run", "x", *QUICK, "--out", out_dir)[0] == 0
    first = (tmp_path / "r" / "scenario.toml").read_text()
    assert run(capsys, "run", "x", *QUICK, "--out", out_dir)[0] == 0  # same scenario: fine
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", out_dir,
                         "--set", "formation.k_att=0.5")
    assert code == 2
    assert "different scenario" in err and "formation.k_att" in err
    assert "--out" in err and "--force" in err
    assert (tmp_path / "r" / "scenario.toml").read_text() == first  # untouched
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", out_dir,
                         "--set", "formation.k_att=0.5", "--force")
    assert code == 0
    assert "k_att = 0.5" in (tmp_path / "r" / "scenario.toml").read_text()


def test_force_over_another_scenarios_run_leaves_no_file_of_it_behind(capsys, tmp_path):
    """--force over a different scenario's run: the files of the run layout it had and
    the new run does not write again (its video, figures of another format, a CSV) are
    removed once the new run is written, so none is taken for the new run's; a file of the
    user's own is kept. Re-running the same scenario removes nothing (its files are still
    its own)."""
    out = tmp_path / "r"
    assert run(capsys, "run", "x", "--no-video", "--no-progress", "--duration", "0.2",
               "--out", str(out))[0] == 0
    (out / "x.mp4").write_bytes(b"old video")  # as a run with its video leaves it
    (out / "disturbances.png").write_bytes(b"old figure")
    (out / "notes.txt").write_text("mine")
    assert run(capsys, "run", "x", "--no-video", "--no-progress", "--duration", "0.2",
               "--out", str(out))[0] == 0
    assert (out / "x.mp4").exists() and (out / "trajectory.csv").exists()  # same scenario
    code, _, err = run(capsys, "run", "x", *QUICK, "--out", str(out), "--set",
                       "formation.k_att=0.5", "--force", "--figure-format", "svg")
    assert code == 0, err
    left = sorted(p.name for p in out.iterdir())
    assert left == ["metrics.json", "notes.txt", "scenario.toml", "trajectory.npz"], left
    assert "note: removed the overwritten run's" in err and "x.mp4" in err


def test_a_folder_with_run_files_but_no_scenario_is_protected(capsys, tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", str(tmp_path))
    assert code == 2 and "no readable scenario.toml" in err


def test_the_log_of_a_killed_run_is_protected_too(capsys, tmp_path):
    import tomli_w

    log = tmp_path / "log"  # what a SIGKILLed flight leaves: its streamed log
    log.mkdir()
    (log / "progress.json").write_text("{}")
    other = load_scenario("x", ["formation.k_att=0.5", "sim.duration=0.2",
                                "sim.final_window=0.2", "output.figures=false",
                                "output.csv=false"])
    (log / "scenario.toml").write_text(tomli_w.dumps(other.resolved()))
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", str(tmp_path))
    assert code == 2 and "formation.k_att" in err and "--force" in err
    code, out, err = run(capsys, "run", "x", *QUICK, "--out", str(tmp_path),
                         "--set", "formation.k_att=0.5")
    assert code == 0, err  # the same scenario may overwrite its own killed run


def test_the_summary_reports_video_time_beside_flight_time():
    from quadformation.render import VideoInfo

    sc = load_scenario("x")

    class M:  # the fields _summary reads
        status, sim_time_s, wall_time_s, realtime_factor = "completed", 35.0, 0.5, 70.0
        leader_final_error_m = leader_tracking_rmse_m = formation_radius_error_m = 0.0
        neighbour_distance_error_m = shape_residual_max_m = neighbour_spread_m = 0.0
        min_separation_m, max_tilt_deg, rotor_saturation_fraction = 1.5, 5.0, 0.0
        final_window_s, radius_m, neighbour_distance_m, n_followers = 5.0, 1.5, 2.6, 3

    info = VideoInfo(path=Path("v.mp4"), frames=1051, width=1280, height=720, fps=30.0,
                     seconds_wall=31.8)
    text = cli._summary(sc, M, outputs.Written(), Path("v.mp4"), info)
    assert "35.0 s simulated in 0.5 s" in text.splitlines()[0]
    short = cli._summary(sc, type("Short", (M,), {"wall_time_s": 0.016})(), outputs.Written(),
                         Path("v.mp4"), info)
    assert "simulated in 0.016 s" in short.splitlines()[0]  # it read "simulated in 0.0 s"
    assert "video 1051 frames in 31.8 s" in text.splitlines()[0]


# --- atomic outputs ---------------------------------------------------------------------------

def test_a_writer_that_fails_half_way_leaves_the_previous_file(tmp_path):
    target = tmp_path / "trajectory.npz"
    target.write_bytes(b"previous complete file")

    def half(tmp):
        tmp.write_bytes(b"half of a new fi")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        files.write_atomic(target, half)
    assert target.read_bytes() == b"previous complete file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.npz"]  # no temp left
    files.write_atomic(target, lambda tmp: tmp.write_bytes(b"new"))
    assert target.read_bytes() == b"new"


def test_every_file_of_a_run_is_renamed_into_place(capsys, tmp_path, monkeypatch):
    replaced = []
    real = os.replace

    def spy(src, dst):
        assert Path(src).parent == Path(dst).parent and Path(src).name.startswith(".")
        if Path(dst).parent == tmp_path:  # not the streamed log's marks (log/, removed)
            replaced.append(Path(dst).name)
        return real(src, dst)

    monkeypatch.setattr(files.os, "replace", spy)  # the one atomic writer (files.py)
    code, out, err = run(capsys, "run", "x", "--no-video", "--no-progress", "--duration", "0.2",
                         "--out", str(tmp_path))
    assert code == 0, err
    written = sorted(p.name for p in tmp_path.iterdir())
    assert sorted(replaced) == written
    assert set(written) == {"trajectory.npz", "trajectory.csv", "scenario.toml", "metrics.json",
                            "trajectories.png", "distances.png", "inputs.png"}


def test_sigkill_mid_write_leaves_the_previous_file_or_none(tmp_path):
    """A child writes a large file through write_atomic; it is killed half-way through."""
    target = tmp_path / "trajectory.csv"
    script = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        from quadformation.files import write_atomic

        def slow(tmp):
            with open(tmp, "w") as fh:
                for i in range(10**6):
                    fh.write("%d,1.0,2.0,3.0\\n" % i)
                    if i % 1000 == 0:
                        fh.flush()
                        time.sleep(0.001)
        write_atomic(Path({str(target)!r}), slow)
    """)
    for previous in (b"t,x,y,z\n0,1.0,2.0,3.0\n", None):
        if previous is None:
            target.unlink()
        else:
            target.write_bytes(previous)
        child = subprocess.Popen([sys.executable, "-c", script])
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                temps = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
                if temps and temps[0].stat().st_size > 100_000:
                    break
                time.sleep(0.02)
            else:
                pytest.fail("the child never started writing")
            child.send_signal(signal.SIGKILL)
        finally:
            child.wait()
        assert child.returncode == -signal.SIGKILL
        if previous is None:
            assert not target.exists()
        else:
            assert target.read_bytes() == previous


def test_interrupted_npz_writer_leaves_no_truncated_file(tmp_path, monkeypatch):
    target = tmp_path / "trajectory.npz"
    target.write_bytes(b"old")
    real = np.savez_compressed

    def interrupted(path, **arrays):
        real(path, **arrays)
        raise KeyboardInterrupt  # Ctrl-C after the bytes, before the rename

    monkeypatch.setattr(outputs.np, "savez_compressed", interrupted)
    from test_metrics import hold, result  # a small hand-made run

    res = result(hold(np.eye(3) * 1.5), n=3)
    with pytest.raises(KeyboardInterrupt):
        results.write_npz(res, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["trajectory.npz"]
