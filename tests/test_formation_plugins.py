"""Formation strategies from outside the package: the example plug-in
(examples/plugin_formation) registered from its source and flown alone and in batched
worlds, broken strategy plug-ins reported by name while the rest keep working, and the
registry that laws and strategies share."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
PLUGIN = REPO / "examples" / "plugin_formation"


@pytest.fixture(scope="module")
def spin():
    """The example plug-in's Formation, registered from its source folder (as its entry
    point would after installation)."""
    from quadformation.formations import formations, register, unregister

    sys.path.insert(0, str(PLUGIN))
    import quadformation_spin

    ours = "spin" not in formations()
    if ours:
        register(quadformation_spin.SPIN, package="quadformation-spin (source)")
    yield quadformation_spin.SPIN
    if ours:
        unregister("spin")
    sys.path.remove(str(PLUGIN))


@pytest.mark.slow  # a flight compiling the loop for a new kernel (~20 s)
def test_the_example_strategy_turns_the_polygon_at_its_rate(spin):
    """After T s each follower's bearing from the leader has turned by omega T (less the
    tracking lag of a 0.3 m/s slot), at the slot's radius."""
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    T, omega = 12.0, 0.2
    sc = load_scenario("x", ["formation.mode=spin", f"spin.omega={omega}",
                             "leader.goal=[1, 0, 2]", f"sim.duration={T}",
                             "sim.final_window=2"])
    res = simulate(sc, progress=False)
    assert res.status == "completed"
    rel0 = res.state[0, 1:, [6, 8]].T - res.state[0, 0, [6, 8]]
    rel = res.state[-1, 1:, [6, 8]].T - res.state[-1, 0, [6, 8]]
    turned = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0])
                                   - np.arctan2(rel0[:, 1], rel0[:, 0]))))
    np.testing.assert_allclose(turned, np.angle(np.exp(1j * omega * T)), atol=0.05)
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), 1.5, atol=0.05)


def test_the_plugin_table_is_validated_and_listed_like_ours(spin):
    from quadformation.errors import ScenarioError
    from quadformation.scenario import describe_schema, load_scenario

    assert load_scenario("x", ["formation.mode=spin", "spin.omega=0.5"]).spin.omega == 0.5
    with pytest.raises(ScenarioError, match=r"--set spin.radius: \[spin\] radius = -1.0: "
                                            r"must be > 0"):
        load_scenario("x", ["spin.radius=-1"])
    table = describe_schema()
    assert "| `spin.omega` | 0.2 | rad/s |" in table and "read by formation.mode = spin" in table
    assert "(one of: potential, offsets" in table and "spin" in table.split(
        "`formation.mode`")[1].split("\n")[0]
    assert "spin" not in load_scenario("x").resolved()
    assert "spin" in load_scenario("x", ["formation.mode=spin"]).resolved()


@pytest.mark.slow  # batched and single loops compiled for a new kernel
def test_plugin_strategy_flies_batched_worlds_bit_for_bit(spin):
    from quadformation.batch import BATCH_SETTINGS, simulate_batch
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate
    from quadformation.sweeps import toml_value

    fixed = [f"{k}={toml_value(v)}" for k, v in BATCH_SETTINGS.items()]
    scs = [load_scenario("x", fixed + ["formation.mode=spin", f"spin.omega={w}",
                                       "sim.duration=1.5", "sim.final_window=1.0"])
           for w in (0.1, 0.5)]
    batched = simulate_batch(scs)
    for sc, got in zip(scs, batched):
        alone = simulate(sc, progress=False)
        assert got.status == alone.status == "completed"
        for name in ("state", "ref", "u"):
            np.testing.assert_array_equal(getattr(got, name), getattr(alone, name))
    assert not np.array_equal(batched[0].ref, batched[1].ref)  # the rate matters


def test_a_strategy_whose_build_fails_or_returns_the_wrong_thing_is_named():
    from quadformation.errors import ScenarioError
    from quadformation.formations import Formation, register, unregister
    from quadformation.scenario import load_scenario
    from quadformation.sim import Loop

    def faulty(sc):
        raise ZeroDivisionError("slot angle divides by zero")

    register(Formation(name="faulty_shape", build=faulty), package="faulty-pkg")
    register(Formation(name="wrong_shape", build=lambda sc: 42), package="wrong-pkg")
    try:
        with pytest.raises(ScenarioError, match=r"formation.mode = 'faulty_shape' \(from "
                                                r"faulty-pkg\): building it raised "
                                                r"ZeroDivisionError: slot angle"):
            Loop.build(load_scenario("x", ["formation.mode=faulty_shape"]))
        with pytest.raises(ScenarioError, match=r"'wrong_shape' \(from wrong-pkg\): its "
                                                r"build\(\) returned int"):
            Loop.build(load_scenario("x", ["formation.mode=wrong_shape"]))
    finally:
        unregister("faulty_shape")
        unregister("wrong_shape")


def test_laws_and_strategies_cannot_declare_one_table_with_two_classes():
    from dataclasses import dataclass

    from quadformation.config import Section, key
    from quadformation.errors import QuadformationError
    from quadformation.formations import Formation, register

    @dataclass(frozen=True)
    class NotPid(Section):
        table = "pid"
        k: float = key(1.0, "-", "a gain", gt=0)

    with pytest.raises(QuadformationError, match=r"declares section \[pid\], already "
                                                 r"declared by law 'pid'"):
        register(Formation(name="pidlike", build=lambda sc: None, sections={"pid": NotPid}))
    with pytest.raises(QuadformationError, match="'potential' is built in"):
        from quadformation.formations import unregister
        unregister("potential")


def _fake_plugin(site: Path, dist: str, entry: str, module: str, source: str) -> None:
    info = site / f"{dist}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[quadformation.formations]\n{entry}\n")
    (site / f"{module}.py").write_text(textwrap.dedent(source))


@pytest.mark.slow  # several CLI processes
def test_broken_strategy_plugins_are_reported_by_name_and_the_rest_keep_working(tmp_path):
    site = tmp_path / "site"
    _fake_plugin(site, "broken-import", "broken = broken_mod:SHAPE", "broken_mod",
                 "raise ImportError('needs a library that is not installed')\n")
    _fake_plugin(site, "greedy", "potential = greedy_mod:SHAPE", "greedy_mod", """
        from quadformation.formations import Formation
        SHAPE = Formation(name="potential", build=lambda sc: None)
        """)
    _fake_plugin(site, "not-a-formation", "notone = notone_mod:SHAPE", "notone_mod",
                 "SHAPE = 42\n")
    _fake_plugin(site, "misnamed", "alias = alias_mod:SHAPE", "alias_mod", """
        from quadformation.formations import Formation
        SHAPE = Formation(name="aliased", build=lambda sc: None)
        """)
    _fake_plugin(site, "good", "wedge = wedge_mod:SHAPE", "wedge_mod", """
        from quadformation.formations import Formation
        SHAPE = Formation(name="wedge", build=lambda sc: None, doc="a wedge")
        """)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(REPO)])

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "quadformation", *args],
                              capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)

    listed = cli("formations")
    assert listed.returncode == 0, listed.stderr
    names = [line.split()[0] for line in listed.stdout.splitlines()]
    assert names[:2] == ["potential", "offsets"] and names[-1] == "wedge"
    assert "broken" not in names and "aliased" not in names
    err = listed.stderr
    assert "'broken'" in err and "needs a library" in err
    assert f"(raised at {site / 'broken_mod.py'}:1)" in err, err
    assert "'potential' is already taken by quadformation" in err and "greedy" in err
    assert "expected a quadformation.formations.Formation, got int" in err
    assert ("the entry point is named 'alias' but its formation is 'aliased'; name it as the "
            "formation") in err
    run = cli("run", "x", "--set", "formation.mode=broken", "--no-video", "--duration", "0.1")
    assert run.returncode == 2 and "needs a library that is not installed" in run.stderr
    assert "Traceback" not in run.stderr
    laws = cli("laws")  # the laws' registry is untouched by the strategies' plug-ins
    assert [line.split()[0] for line in laws.stdout.splitlines()] == ["pdc", "lqr", "pid"]


def test_quadformation_formations_lists_the_builtins_with_their_docs(capsys):
    from quadformation import cli

    assert cli.main(["formations"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[:2] for line in lines[:2]] == [["potential", "quadformation"],
                                                         ["offsets", "quadformation"]]
    assert "Eq. 30-36" in lines[0] and "Eq. 27" in lines[1]


def test_extending_md_shows_the_example_plugins_own_code():
    """The page's declaration and kernel are the example plug-in's lines (comments aside)."""
    import re

    text = (REPO / "docs" / "extending.md").read_text(encoding="utf-8")
    section = text.split("## A formation strategy")[1].split("\n## ")[0]
    source = "\n".join((PLUGIN / "quadformation_spin" / f).read_text(encoding="utf-8")
                       for f in ("__init__.py", "kernel.py"))
    own = {" ".join(line.split("#")[0].split()) for line in source.splitlines()}
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 2
    for block in blocks:
        for line in block.splitlines():
            code = " ".join(line.split("#")[0].split())
            if code:
                assert code in own, line
