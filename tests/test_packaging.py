"""The installable library: bundled data found through importlib.resources, a light
``import quadformation`` with a lazy public API, and a built wheel that flies from a fresh
environment outside the checkout."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest
from wheels import build_wheel, fresh_venv

import quadformation
from quadformation import resources
from quadformation.errors import ParameterError

REPO = Path(__file__).resolve().parent.parent
PAPER_CASES = {"x", "xy", "xyz", "sine"}


def pyproject_version() -> str:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]


# --- resources in the checkout (editable install) ---------------------------------------

def test_resources_resolve_to_the_checkouts_top_level_folders():
    assert Path(quadformation.__file__).resolve().parent == REPO / "quadformation"
    assert resources.model_path() == REPO / "models" / "quadrotor.xml"
    assert resources.scenario_dir() == REPO / "scenarios"
    assert {p.stem for p in resources.bundled_scenarios()} == PAPER_CASES | {
        "gusty", "x_crazyflie", "forest", "swap", "window"}
    assert all(p.parent == REPO / "scenarios" for p in resources.bundled_scenarios())
    # the modules that read them use the same paths
    from quadformation.scenario import SCENARIO_DIR
    from quadformation.scene import QUADROTOR_XML
    assert QUADROTOR_XML == resources.model_path() and SCENARIO_DIR == resources.scenario_dir()


def test_bundled_sweeps_resolve_to_the_checkouts_folder_and_the_help_lists_the_data(capsys):
    from quadformation import cli
    from quadformation import sweeps as sweep

    assert resources.sweep_dir() == REPO / "sweeps" == sweep.SWEEP_DIR
    names = sorted(p.stem for p in (REPO / "sweeps").glob("*.toml"))
    assert resources.bundled_names("sweeps") == names and "gains" in names
    assert [p.name for p in resources.bundled_sweeps()] == [f"{n}.toml" for n in names]
    # --help lists what the data holds, every scenario (gusty too) and every study
    for argv, kind in ((["run", "--help"], "scenarios"), (["sweep", "--help"], "sweeps")):
        with pytest.raises(SystemExit):
            cli.main(argv)
        text = " ".join(capsys.readouterr().out.split())
        expected = resources.bundled_names(kind)
        assert ", ".join(expected) in text, (kind, text)
    assert "gusty" in resources.bundled_names("scenarios")


def test_unknown_resources_name_the_accepted_ones():
    with pytest.raises(ParameterError, match=r"no bundled model 'drone'.*bundled: quadrotor"):
        resources.model_path("drone")
    with pytest.raises(ParameterError, match="accepted: models, scenarios, sweeps"):
        resources.data_dir("textures")


def test_packaged_data_mapping_covers_every_data_file():
    """The wheel's data patterns ([tool.quadformation.wheel-data], copied in by setup.py)
    match every file of models/, scenarios/ and sweeps/, every data kind has them, and
    MANIFEST.in puts each folder in an sdist."""
    import fnmatch

    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["quadformation"][
        "wheel-data"]
    assert set(data) == set(resources.DATA_KINDS)
    manifest = (REPO / "MANIFEST.in").read_text().splitlines()
    for folder, patterns in data.items():
        tracked = [p.name for p in (REPO / folder).iterdir() if p.is_file()]
        assert tracked, folder
        for name in tracked:
            assert any(fnmatch.fnmatch(name, pat) for pat in patterns), (folder, name)
        assert f"graft {folder}" in manifest, folder


def test_one_package_from_the_checkouts_root():
    """package-dir {"": "."} and the quadformation package with its subpackages found in
    place: setuptools installs it editable as a plain path entry, which prints no warning
    (a package mapped to another folder gets a meta-path finder and 'Please be careful with
    folders in your working directory...'; the slow wheel test installs it editable and
    reads pip's output, and flies the wheel, every subpackage included)."""
    tool = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert tool["package-dir"] == {"": "."}
    assert tool["packages"]["find"] == {"where": ["."],
                                        "include": ["quadformation", "quadformation.*"]}


# --- self-contained repository -------------------------------------------------------------

def test_no_tracked_file_cites_outside_the_repository():
    """Docs, code and tests cite only what the repository holds (the paper's errata and
    readings live in docs/model.md)."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True)
    if files.returncode != 0:
        pytest.skip("not a git checkout: no list of tracked files")
    outside = ("interpretation" + ".md", "../" + "shared", "paper" + ".md")
    offenders = []
    for name in files.stdout.decode().split("\0"):
        path = REPO / name
        if not name or not path.is_file() or path.suffix in (".png", ".mp4", ".npz"):
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        offenders += [f"{name}: {word}" for word in outside if word in text]
    assert offenders == []


# --- the public API ------------------------------------------------------------------------

def test_import_is_light_and_the_api_is_lazy():
    """``import quadformation`` loads neither MuJoCo, numba nor matplotlib; the first access
    of a public name imports its module."""
    code = ("import sys, quadformation as q\n"
            "heavy = ('mujoco', 'numba', 'matplotlib', 'quadformation.sim')\n"
            "print(sorted(m for m in heavy if m in sys.modules))\n"
            "q.QuadrotorParams\n"
            "print('quadformation.config.vehicle' in sys.modules, 'mujoco' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, cwd=REPO)
    assert out.stdout.splitlines() == ["[]", "True False"]


def test_public_api_names_the_defining_objects():
    from quadformation import metrics, scenario, sim
    from quadformation.config import vehicle as params

    assert quadformation.load_scenario is scenario.load_scenario
    assert quadformation.Scenario is scenario.Scenario
    assert quadformation.simulate is sim.simulate
    assert quadformation.SimResult is sim.SimResult
    assert quadformation.compute_metrics is metrics.compute_metrics
    assert quadformation.Metrics is metrics.Metrics
    assert quadformation.QuadrotorParams is params.QuadrotorParams
    assert set(quadformation.__all__) <= set(dir(quadformation))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        quadformation.nope  # noqa: B018


def test_version_comes_from_pyproject():
    assert quadformation.__version__ == pyproject_version()


def test_mujoco_gl_default_is_kept_and_a_users_choice_wins():
    code = "import os, quadformation; print(os.environ['MUJOCO_GL'])"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    run = [sys.executable, "-c", code]
    assert subprocess.run(run, capture_output=True, text=True, env=env,
                          check=True).stdout.strip() == "egl"
    assert subprocess.run(run, capture_output=True, text=True, env={**env, "MUJOCO_GL": "osmesa"},
                          check=True).stdout.strip() == "osmesa"


# --- a wheel in a fresh environment ---------------------------------------------------------

#: The bundled scenarios as run --help lists them (every scenarios/*.toml of the checkout).
SCENARIOS = ", ".join(sorted(p.stem for p in (REPO / "scenarios").glob("*.toml")))
#: The bundled studies as sweep --help lists them (every sweeps/*.toml of the checkout).
STUDIES = ", ".join(sorted(p.stem for p in (REPO / "sweeps").glob("*.toml")))


def _source_copy(dest: Path) -> Path:
    """The files a build reads, copied so the build leaves the checkout untouched (no
    build/ folder whose stale files could leak into the wheel)."""
    dest.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, dest / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("quadformation", "models", "scenarios", "sweeps", "vehicles"):
        shutil.copytree(REPO / name, dest / name, ignore=ignore)
    return dest


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_flies_from_elsewhere(tmp_path):
    """Build a wheel, install it (without dependencies) into a new venv whose dependencies
    come from this environment's site-packages (a .pth file, so nothing is downloaded; the
    .pth files there, among them the editable install's hook, are not processed), and run
    the CLI from a folder outside the checkout. Measured on a busy 2-core machine (70 s in
    all): 18 s to build (pip's isolated build environment), 4 s to install, 8 s to list,
    30 s to fly 2 s of the x case (numba compiles the kernels afresh in the new install)."""
    src = _source_copy(tmp_path / "src")
    wheel = build_wheel(src, tmp_path / "wheels", "quadformation-*.whl")
    assert wheel.name.startswith(f"quadformation-{pyproject_version()}-")

    venv = tmp_path / "venv"
    py, site = fresh_venv(venv, wheel)
    (site / "_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}

    def run(*args):
        return subprocess.run(list(args), capture_output=True, text=True, cwd=elsewhere,
                              env=env, timeout=600)

    where = run(str(py), "-c", "import quadformation, quadformation.resources as r; "
                "print(quadformation.__file__); print(r.model_path()); print(r.scenario_dir())")
    assert where.returncode == 0, where.stderr
    for line in where.stdout.splitlines():  # the wheel's copies, not the checkout's
        assert Path(line).resolve().is_relative_to(venv.resolve()), line
    exe = str(venv / "bin" / "quadformation")
    version = run(exe, "--version")
    assert version.returncode == 0 and version.stdout.split() == ["quadformation",
                                                                   pyproject_version()]
    listed = run(exe, "list")
    assert listed.returncode == 0, listed.stderr
    names = {line.split()[0] for line in listed.stdout.splitlines()  # a name starts a line;
             if line[:1].strip() and not line.startswith("(")}  # not a wrapped line, the footer
    assert names == PAPER_CASES | {"gusty", "x_crazyflie", "forest", "swap", "window"}
    out = tmp_path / "out"
    flown = run(exe, "run", "x", "--no-video", "--duration", "2", "--no-progress",
                "--out", str(out))
    assert flown.returncode == 0, flown.stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
    assert not (elsewhere / "renders").exists()  # --out was honoured

    # the bundled studies travel too: found by name, from the wheel's copy
    gains = run(str(py), "-c", "from quadformation import sweeps as sweep; s = sweep.load_sweep('gains'); "
                "print(s.source); print(s.n_samples)")
    assert gains.returncode == 0, gains.stderr
    source, n = gains.stdout.split()
    assert Path(source).resolve().is_relative_to(venv.resolve()) and int(n) == 66
    helped = run(exe, "sweep", "gains", "--help")
    assert helped.returncode == 0 and STUDIES in " ".join(
        helped.stdout.split())
    assert SCENARIOS in " ".join(run(exe, "run", "--help").stdout.split())
    # a tiny sweep on a local pool, from the folder outside the checkout
    (elsewhere / "tiny.toml").write_text('base = "x"\n[set]\n"sim.duration" = 0.5\n'
                                         '"sim.final_window" = 0.5\n[grid]\n'
                                         '"formation.k_att" = [1.0]\n')
    swept = run(exe, "sweep", "tiny.toml", "--workers", "1", "--no-progress", "--out",
                str(tmp_path / "swept"))
    assert swept.returncode == 0, swept.stderr
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "swept" / "results.parquet")
    assert table.column("status").to_pylist() == ["completed"]

    # an editable install of the same source prints no setuptools warning
    editable = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install",
                               "--no-deps", "-e", str(src)], capture_output=True, text=True)
    assert editable.returncode == 0, editable.stderr
    said = editable.stdout + editable.stderr
    for warning in ("BuildBackendWarning", "SetuptoolsDeprecationWarning", "careful"):
        assert warning not in said, said
    where = run(str(py), "-c", "import quadformation; print(quadformation.__file__)")
    assert Path(where.stdout.strip()).resolve() == (src / "quadformation" / "__init__.py").resolve()
