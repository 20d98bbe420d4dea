"""The command line as a user meets it: outputs, summaries, and errors without tracebacks.

Error cases call ``quadformation.cli.main(argv)`` in this process (what the console script
runs, minus the interpreter start); a few tests run the real ``python -m quadformation`` in
a subprocess: listing, a full run and its re-run, and the OpenGL choices, which MuJoCo reads
once per process at import.
"""

import json
import os
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

import quadformation
from quadformation.cli import main


def cli(*args, cwd=None):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "quadformation", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


@dataclass(frozen=True)
class Outcome:
    """What one in-process ``main(argv)`` call returned and printed."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli_main(capsys):
    """Run ``quadformation.cli.main(argv)`` in-process and capture its output."""

    def run(*args) -> Outcome:
        capsys.readouterr()  # drop anything printed before
        code = main(list(args))
        out = capsys.readouterr()
        return Outcome(code, out.out, out.err)

    return run


def test_list_shows_the_four_cases():
    out = cli("list")
    assert out.returncode == 0
    for name in ("x", "xy", "xyz", "sine"):
        assert any(line.split()[0] == name for line in out.stdout.splitlines())


def test_version_is_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.split() == ["quadformation", quadformation.__version__]


@pytest.mark.slow
def test_run_writes_every_output(tmp_path):
    out = cli("run", "scenarios/x.toml", "--no-video", "--out", str(tmp_path / "r"),
              "--duration", "6", "--set", "sim.final_window=2", "--no-progress")
    assert out.returncode == 0, out.stderr
    r = tmp_path / "r"
    for f in ("trajectory.npz", "trajectory.csv", "scenario.toml", "metrics.json",
              "trajectories.png", "distances.png", "inputs.png"):
        assert (r / f).stat().st_size > 0, f
    metrics = json.loads((r / "metrics.json").read_text())
    for key in ("leader_final_error_m", "leader_tracking_rmse_m", "formation_radius_error_m",
                "neighbour_distance_error_m", "min_separation_m", "max_tilt_deg",
                "rotor_saturation_fraction", "final_window_s", "sim_time_s", "wall_time_s",
                "realtime_factor"):
        assert isinstance(metrics[key], (int, float)), key
    assert metrics["sim_time_s"] == pytest.approx(6.0)
    z = np.load(r / "trajectory.npz")
    assert z["state"].shape == (1501, 4, 12)  # time-major (T, N, 12) at 250 Hz
    assert z["qpos"].shape == (1501, 4, 7)
    assert "formation radius error" in out.stdout
    # the resolved scenario re-runs to the identical log, --duration included
    again = cli("run", str(r / "scenario.toml"), "--no-video", "--out", str(tmp_path / "r2"),
                "--no-progress")
    assert again.returncode == 0, again.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "r2" / "trajectory.npz")["state"], z["state"])
    csv_rows = (r / "trajectory.csv").read_text().count("\n")
    assert csv_rows == 1 + 1501 * 4


@pytest.mark.parametrize("args,fragment", [
    (["run", "nope.toml", "--no-video"], "no such scenario"),
    (["run", "x", "--no-video", "--set", "quadrotor.mass=-2"], "quadrotor.mass"),
    (["run", "x", "--no-video", "--set", "formation.bogus=1"], "bogus"),
    (["run", "x", "--no-video", "--duration", "-1"], "--duration"),
    (["run", "x", "--no-video", "--duration", "inf"], "--duration"),
    (["run", "x", "--no-video", "--set", "sim.duration=1e12"], "sim] duration"),
    (["run", "x", "--no-video", "--set", "sim.timestep=1e-300"], "timestep"),
    (["run", "x", "--no-video", "--set", "sim.control_rate=1e-300"], "control_rate"),
    (["run", "x", "--no-video", "--set", "lqr.thrust=1e-300"], "lqr.thrust"),
    (["run", "x", "--no-video", "--set", "lqr.pos_xy=0"], "stable closed loop"),
    (["run", "x", "--no-video", "--set", "quadrotor.arm_length=1e-300"], "[quadrotor]"),
    (["run", "x", "--no-video", "--set", "fuzzy.sigma_tilt_deg=1e-300"], "sigma_tilt_deg"),
    (["run", "x", "--no-video", "--set", "fuzzy.centres_deg=[[90, 0, 0]]",
      "--set", "fuzzy.rule_base=custom"], "80 deg"),
    (["run", "x", "--no-video", "--set", "name=.."], "plain name"),
    (["run", "x", "--no-video", "--set", "leader.yaw_deg=180"], "yaw_deg"),
    (["run", "sine", "--no-video", "--set", "leader.sine.phase=[0, 0, 0]"], "path starts"),
    (["run", "x", "--set", "video.width=321"], "even"),
    (["run", "x", "--set", "video.fps=1000"], "control rate"),
    (["run", "x", "--no-video", "--set", "sim.max_tilt_deg=nan"], "finite"),
])
def test_bad_input_exits_nonzero_without_traceback(cli_main, args, fragment):
    out = cli_main(*args)
    assert out.returncode == 2
    assert fragment in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("args,fragment", [
    (["run", "x", "--no-video", "--out", ""], "empty"),  # flew into renders/x/ before
    (["run", "x", "--video", "a\nb.mp4"], "control character"),
    (["sweep", "gains", "--out", ""], "empty"),
    (["sweep", "gains", "--out", "a\nb"], "control character"),  # made that folder
    (["render", "somewhere", "--out", ""], "empty"),
])
def test_an_empty_or_control_character_output_path_is_refused(capsys, tmp_path, monkeypatch,
                                                              args, fragment):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:  # argparse's usage error
        main(args)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and fragment in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []  # nothing flown, nothing made


def test_unwritable_output_is_refused_before_the_flight(cli_main, tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    for args in (["--out", str(blocker)], ["--out", str(blocker / "sub")],
                 ["--out", str(tmp_path / "ok" / "deep"), "--video", str(blocker / "v.mp4")]):
        out = cli_main("run", "x", "--duration", "1", "--no-progress", *args)
        assert out.returncode == 2, args
        assert "afile" in out.stderr and "Traceback" not in out.stderr
        assert "scenario x:" not in out.stdout  # refused before flying
    assert not (tmp_path / "ok").exists()  # "none written": not even the --out folders made


def test_malformed_file_names_the_file(cli_main, tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("[sim\n")
    out = cli_main("run", str(bad), "--no-video")
    assert out.returncode == 2 and "broken.toml" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_divergence_keeps_the_partial_results(tmp_path):
    out = cli("run", "x", "--no-video", "--out", str(tmp_path), "--no-progress",
              "--set", "formation.k_att=20", "--duration", "20")
    assert out.returncode == 3
    assert "diverged" in out.stderr and "Traceback" not in out.stderr
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "diverged"
    assert 0 < metrics["sim_time_s"] < 20
    z = np.load(tmp_path / "trajectory.npz")
    assert np.isfinite(z["state"]).all() and len(z["t"]) > 10


@pytest.mark.render
@pytest.mark.slow
def test_video_run_writes_an_mp4_and_leaves_the_physics_alone(tmp_path):
    import imageio.v3 as iio

    small = ["--set", "video.width=320", "--set", "video.height=240", "--set", "video.fps=10"]
    with_video = cli("run", "x", "--out", str(tmp_path / "v"), "--duration", "3",
                     "--set", "sim.final_window=1", "--no-progress", *small)
    assert with_video.returncode == 0, with_video.stderr
    mp4 = tmp_path / "v" / "x.mp4"  # the default <out>/<scenario>.mp4
    frames = iio.imread(mp4, index=None)
    assert frames.shape == (31, 240, 320, 3)  # 3 s at 10 fps, frame 0 included
    assert frames[-1].std() > 5 and np.abs(frames[-1].astype(float) - frames[0]).mean() > 0.5
    without = cli("run", "x", "--out", str(tmp_path / "n"), "--duration", "3",
                  "--set", "sim.final_window=1", "--no-progress", "--no-video", *small)
    assert without.returncode == 0
    assert not (tmp_path / "n" / "x.mp4").exists()
    a = np.load(tmp_path / "v" / "trajectory.npz")
    b = np.load(tmp_path / "n" / "trajectory.npz")
    for key in ("state", "qpos", "u", "thrust", "ref", "law_log", "qvel"):
        np.testing.assert_array_equal(a[key], b[key])
    explicit = cli("run", "x", "--out", str(tmp_path / "e"), "--duration", "1",
                   "--set", "sim.final_window=1", "--no-progress",
                   "--video", str(tmp_path / "elsewhere.mp4"), *small)
    assert explicit.returncode == 0 and (tmp_path / "elsewhere.mp4").stat().st_size > 0


def _cli_env(**env):
    e = dict(os.environ)
    e.pop("DISPLAY", None)
    e.update(env)
    return subprocess.run([sys.executable, "-m", "quadformation", "run", "x", "--duration", "1",
                           "--no-progress"], capture_output=True, text=True, env=e, timeout=300)


@pytest.mark.slow  # a fresh interpreter each: MuJoCo reads MUJOCO_GL once
def test_no_opengl_says_what_to_install_and_how_to_skip_video():
    out = _cli_env(MUJOCO_GL="glfw")  # no display: GLFW cannot make a context
    assert out.returncode == 2
    assert "libegl1" in out.stderr and "--no-video" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.slow  # a fresh interpreter each: MuJoCo reads MUJOCO_GL once
def test_broken_gl_backend_at_import_is_a_clear_error():
    import ctypes.util

    if ctypes.util.find_library("OSMesa"):
        pytest.skip("OSMesa is installed here, so MUJOCO_GL=osmesa works")
    out = _cli_env(MUJOCO_GL="osmesa")
    assert out.returncode == 2
    assert "MUJOCO_GL='osmesa'" in out.stderr and "libosmesa6" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("duration, whole", [(2.0, True), (6.0, False)])
def test_summary_gives_the_wall_time_in_all_and_a_short_flight_says_its_window(
        cli_main, tmp_path, duration, whole):
    """The first line gives the flight's wall time and the command's, set-up and outputs
    included; a --duration within sim.final_window (5 s) says the window is the whole flight."""
    out = cli_main("run", "x", "--no-video", "--no-progress", "--duration", str(duration),
                   "--set", "output.figures=false", "--set", "output.csv=false",
                   "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    first = out.stdout.splitlines()[0]
    flight = float(first.split(" simulated in ")[1].split(" s,")[0])
    total = float(first.split("; ")[1].split(" s in all with set-up and outputs")[0])
    assert total >= flight
    assert ("the whole 2 s flight" in out.stderr and "transient" in out.stderr) == whole, out.stderr


def test_a_design_that_fails_says_its_error_alone(cli_main, tmp_path):
    """A short flight whose controller cannot be designed (the pre-flight check refuses it)
    prints the error and nothing before it: the final window's note is for a flight that
    flies (found by tests/test_fuzz.py: the note came first)."""
    out = cli_main("run", "x", "--no-video", "--no-progress", "--duration", "0.1",
                   "--set", "lqr.yaw_rate=1e6", "--out", str(tmp_path / "run"))
    assert out.returncode == 2, out
    assert out.stderr.startswith("error: "), out.stderr
    assert "note:" not in out.stderr and "unstable or too slow" in out.stderr, out.stderr
    assert not (tmp_path / "run").exists()  # the folder made for it is gone again
