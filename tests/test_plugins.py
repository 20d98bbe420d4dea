"""Laws from outside the package: an installed plug-in (examples/plugin_law, built as a
wheel and installed into a fresh environment), broken plug-ins reported by name, and a
plug-in's compiled kernel in batched worlds exactly as in single flights."""

import json
import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest
from wheels import build_wheel, fresh_venv

REPO = Path(__file__).resolve().parent.parent
PLUGIN = REPO / "examples" / "plugin_law"


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def pd_law():
    """The example plug-in's Law, registered from its source folder (as its entry point
    would after installation)."""
    from quadformation.laws import laws, register, unregister

    sys.path.insert(0, str(PLUGIN))
    import quadformation_pd

    ours = "pd" not in laws()
    if ours:
        register(quadformation_pd.LAW, package="quadformation-pd (source)")
    yield quadformation_pd.LAW
    if ours:  # the other tests see the registry as installed
        unregister("pd")
    sys.path.remove(str(PLUGIN))


def test_plugin_section_is_validated_and_named_like_ours(pd_law):
    from quadformation.errors import ScenarioError
    from quadformation.scenario import describe_schema, load_scenario

    sc = load_scenario("x", ["control.law=pd", "pd.kp_xy=1.5"])
    assert sc.pd.kp_xy == 1.5 and sc.law.name == "pd"
    with pytest.raises(ScenarioError, match=r"--set pd.kp_z: \[pd\] kp_z = -1.0: must be > 0"):
        load_scenario("x", ["pd.kp_z=-1"])
    with pytest.raises(ScenarioError, match=r"\[pd\]: unknown key\(s\) 'kpxy'.*did you mean "
                                            r"'kp_xy'\?"):
        load_scenario("x", ["pd.kpxy=1"])
    with pytest.raises(ScenarioError, match=r"kd_xy is too small"):
        load_scenario("x", ["pd.kd_xy=0.5"])
    table = describe_schema()
    assert "| `pd.kp_xy` | 2.0 | 1/s^2 |" in table and "read by control.law = pd" in table
    assert "(one of: pdc, lqr, pid, pd" in table  # control.law's choices include it
    # a scenario that does not select it writes no [pd] table
    assert "pd" not in load_scenario("x").resolved()
    assert "pd" in load_scenario("x", ["control.law=pd"]).resolved()


def test_a_section_registered_under_another_table_name_is_refused():
    from dataclasses import dataclass

    from quadformation.config import Section, key
    from quadformation.errors import QuadformationError
    from quadformation.laws import Law, laws, register, unregister

    @dataclass(frozen=True)
    class Gains(Section):
        table = "gx"
        k: float = key(1.0, "-", "a gain", gt=0)

    # accepted before, its errors then read "--set gy.k: [gy] [gx] k = -2.0: must be > 0"
    with pytest.raises(QuadformationError, match=r"section \[gy\] with Gains, whose table is "
                                                 r"'gx'; set table = 'gy'"):
        register(Law(name="gy_law", build=lambda sc: None, sections={"gy": Gains}))
    assert "gy_law" not in laws()

    @dataclass(frozen=True)
    class Untabled(Section):  # no table of its own: registered under its key, as before
        k: float = key(1.0, "-", "a gain", gt=0)

    register(Law(name="gz_law", build=lambda sc: None, sections={"gz": Untabled}))
    unregister("gz_law")


def test_plugin_kernel_flies_batched_worlds_bit_for_bit(pd_law):
    from quadformation.batch import BATCH_SETTINGS, simulate_batch
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate
    from quadformation.sweeps import toml_value

    fixed = [f"{k}={toml_value(v)}" for k, v in BATCH_SETTINGS.items()]
    scs = [load_scenario("x", fixed + ["control.law=pd", f"pd.kp_xy={kp}", "sim.duration=1.5",
                                       "sim.final_window=1.0"]) for kp in (1.5, 2.0, 2.5)]
    batched = simulate_batch(scs)
    for sc, got in zip(scs, batched):
        alone = simulate(sc, progress=False)
        assert got.status == alone.status == "completed" and got.law == "pd"
        for name in ("state", "u", "law_log", "rotor_speed"):
            np.testing.assert_array_equal(getattr(got, name), getattr(alone, name))
    assert not np.array_equal(batched[0].state, batched[2].state)  # the gains matter


def _fake_plugin(site: Path, dist: str, entry: str, module: str, source: str) -> None:
    """An installed distribution as importlib.metadata sees one: a dist-info folder with
    its entry points, and its module, in a folder on sys.path."""
    info = site / f"{dist}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[quadformation.laws]\n{entry}\n")
    (site / f"{module}.py").write_text(textwrap.dedent(source))


@pytest.mark.slow  # several CLI processes, each compiling the loop (~3 s)
def test_broken_plugins_are_reported_by_name_and_the_rest_keep_working(tmp_path):
    site = tmp_path / "site"
    _fake_plugin(site, "broken-import", "broken = broken_mod:LAW", "broken_mod",
                 "raise ImportError('needs a library that is not installed')\n")
    _fake_plugin(site, "greedy", "pdc = greedy_mod:LAW", "greedy_mod", """
        from quadformation.laws import Law
        LAW = Law(name="pdc", build=lambda sc: None)
        """)
    _fake_plugin(site, "faulty-design", "faulty = faulty_mod:LAW", "faulty_mod", """
        from quadformation.laws import Law
        def build(sc):
            raise ZeroDivisionError("gain schedule divides by zero")
        LAW = Law(name="faulty", build=build, log_size=0)
        """)
    _fake_plugin(site, "not-a-law", "notalaw = notalaw_mod:LAW", "notalaw_mod", "LAW = 42\n")
    _fake_plugin(site, "misnamed", "alias = alias_mod:LAW", "alias_mod", """
        from quadformation.laws import Law
        LAW = Law(name="aliased", build=lambda sc: None)
        """)
    _fake_plugin(site, "bad-defaults", "baddef = baddef_mod:LAW", "baddef_mod", """
        from dataclasses import dataclass
        from quadformation.config import Section, key
        from quadformation.laws import Law
        @dataclass(frozen=True)
        class Gains(Section):
            table = "baddef"
            gain: float = key(-1.0, "-", "a gain whose default its own bound refuses", gt=0)
        LAW = Law(name="baddef", build=lambda sc: None, sections={"baddef": Gains})
        """)
    env = _env(PYTHONPATH=str(site))

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "quadformation", *args],
                              capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)

    listed = cli("laws")
    assert listed.returncode == 0, listed.stderr
    names = [line.split()[0] for line in listed.stdout.splitlines()]
    assert names == ["pdc", "lqr", "pid", "faulty"]  # ours first, untouched by 'greedy'
    err = listed.stderr
    assert "'broken'" in err and "broken-import" in err and "needs a library" in err
    assert f"(raised at {site / 'broken_mod.py'}:1)" in err, err  # the plug-in's own line
    assert "'pdc' is already taken by quadformation" in err and "greedy" in err
    assert "'notalaw'" in err and "expected a quadformation.laws.Law, got int" in err
    assert ("plug-in 'alias' (alias_mod:LAW, from misnamed): the entry point is named 'alias' "
            "but its law is 'aliased'") in err
    assert ("law 'baddef': section [baddef] refuses its own defaults ([baddef] gain = -1.0: "
            "must be > 0") in err
    # selecting a broken plug-in says why it is missing; a faulty design names its package
    run = cli("run", "x", "--set", "control.law=broken", "--no-video", "--duration", "0.1")
    assert run.returncode == 2 and "needs a library that is not installed" in run.stderr
    assert "Traceback" not in run.stderr
    run = cli("run", "x", "--set", "control.law=faulty", "--no-video", "--duration", "0.1")
    assert run.returncode == 2, run.stderr
    assert ("control.law = 'faulty' (from faulty-design): designing its gains raised "
            "ZeroDivisionError: gain schedule divides by zero") in run.stderr
    assert "Traceback" not in run.stderr
    # and the built-ins still fly
    out = tmp_path / "out"
    run = cli("run", "x", "--no-video", "--duration", "0.2", "--no-progress", "--out", str(out))
    assert run.returncode == 0, run.stderr


@pytest.mark.slow
def test_plugin_package_installs_into_a_fresh_environment_and_flies(tmp_path):
    """Build examples/plugin_law as a wheel, install it into a new venv that sees this
    environment's packages (quadformation included) through a .pth file, and use it from
    the command line: listed, documented, flown, refused with our errors, swept batched."""
    import shutil

    src = tmp_path / "src"  # built from a copy: no build/ or egg-info left in the checkout
    shutil.copytree(PLUGIN, src, ignore=shutil.ignore_patterns("__pycache__", "build",
                                                               "*.egg-info"))
    wheel = build_wheel(src, tmp_path / "wheels", "quadformation_pd-*.whl")
    py, site = fresh_venv(tmp_path / "venv", wheel)
    ours = sysconfig.get_paths()["purelib"]  # addsitedir: the editable install's hook too
    (site / "_ours.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    work = tmp_path / "work"
    work.mkdir()

    def cli(*args):
        return subprocess.run([str(py), "-m", "quadformation", *args], capture_output=True,
                              text=True, env=_env(), cwd=work, timeout=600)

    listed = cli("laws")
    assert listed.returncode == 0, listed.stderr
    assert any(line.split()[:2] == ["pd", "quadformation-pd"] for line in
               listed.stdout.splitlines()), listed.stdout
    keys = cli("keys", "--markdown")  # the key table as scenarios/README.md prints it
    assert "| `pd.kd_att` | 12.0 | 1/s |" in keys.stdout
    out = work / "run"
    flown = cli("run", "x", "--set", "control.law=pd", "--no-video", "--duration", "4",
                "--no-progress", "--out", str(out))
    assert flown.returncode == 0, flown.stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
    assert "[pd]" in (out / "scenario.toml").read_text()
    bad = cli("run", "x", "--set", "control.law=pd", "--set", "pd.kp_att=0", "--no-video")
    assert bad.returncode == 2
    assert "--set pd.kp_att: [pd] kp_att = 0.0: must be > 0" in bad.stderr
    (work / "pd.toml").write_text(textwrap.dedent("""
        name = "pd_gains"
        base = "x"
        batch = 2
        [set]
        "control.law" = "pd"
        "sim.duration" = 3.0
        "sim.final_window" = 1.0
        [grid]
        "pd.kp_xy" = [1.5, 2.5]
        """))
    swept = cli("sweep", "pd.toml", "--workers", "1", "--no-progress", "--out", str(work / "sw"))
    assert swept.returncode == 0, swept.stderr
    import pyarrow.parquet as pq

    table = pq.read_table(next((work / "sw").glob("*.parquet"))).to_pylist()
    assert [r["status"] for r in table] == ["completed", "completed"]
    assert {r["pd.kp_xy"] for r in table} == {1.5, 2.5}


def test_extending_md_lists_every_key_kind():
    import re

    from quadformation.config.fields import KINDS

    text = (REPO / "docs" / "extending.md").read_text()
    para = text.split("`kind` is a name, one of", 1)[1].split("(`kind=", 1)[0]
    assert tuple(re.findall(r'`"(\w+)"`', para)) == KINDS
