"""The command line and the API as a newcomer meets them: the default output folder per
resolved scenario, ``list`` and ``keys`` that read in a terminal, and progress bars only
where a person watches."""

import re
from pathlib import Path

import pytest

from quadformation.cli import main
from quadformation.outputs import RUN_DIR_MAX_CHARS, default_run_dir

#: A flight short enough for the default suite, no figures or CSV (not what is tested here).
QUICK = ["--duration", "0.5", "--no-video", "--set", "output.figures=false",
         "--set", "output.csv=false"]


def test_the_default_folder_names_the_overrides_in_order():
    assert default_run_dir("x") == Path("renders/x")
    assert default_run_dir("x", ["control.law=lqr"]) == Path("renders/x--control.law=lqr")
    assert default_run_dir("x", [" formation.k_att = 2", "quadrotor.mass=0.55"],
                           duration=20.0) == Path(
        "renders/x--formation.k_att=2--quadrotor.mass=0.55--duration=20")
    assert default_run_dir("mine", ["name=mine", "seed=3"]) == Path("renders/mine--seed=3")


def test_a_default_folder_name_is_safe_and_unique_when_a_value_is_not_plain():
    """Slashes, brackets and spaces become "_" and the name then ends in a hash of the
    overrides as given: two lists that read alike never share a folder; a long name is cut."""
    a = default_run_dir("x", ["leader.waypoints=[[1, 0, 2], [3, 0, 2]]"])
    b = default_run_dir("x", ["leader.waypoints=[[1,0,2],[3,0,2]]"])
    c = default_run_dir("x", ["vehicle=../vehicles/mine.toml"])
    for p in (a, b, c):
        assert p.parent == Path("renders") and re.fullmatch(r"[A-Za-z0-9._=+,-]+", p.name), p
        assert re.search(r"-[0-9a-f]{8}$", p.name)
    assert a != b
    long = default_run_dir("x", [f"wind.mean=[{i}.0, 0, 0]" for i in range(40)])
    assert len(long.name) <= RUN_DIR_MAX_CHARS


def test_readme_order_runs_each_into_its_own_folder_and_the_protection_holds(
        capsys, tmp_path, monkeypatch):
    """`run x`, then `run x --set ...`, then `run x` again all exit 0 (they used to stop at
    the second: "holds the results of a different scenario"); a run of an edited file into
    its old folder is still refused."""
    monkeypatch.chdir(tmp_path)
    assert main(["run", "x", "--no-progress", *QUICK]) == 0
    assert main(["run", "x", "--no-progress", *QUICK, "--set", "control.law=lqr"]) == 0
    assert main(["run", "x", "--no-progress", *QUICK]) == 0  # its own folder again
    assert sorted(p.name for p in (tmp_path / "renders").iterdir()) == [
        "x--output.figures=false--output.csv=false--control.law=lqr--duration=0.5",
        "x--output.figures=false--output.csv=false--duration=0.5"]
    mine = tmp_path / "mine.toml"
    mine.write_text('name = "mine"\n[formation]\nk_att = 1.0\n')
    capsys.readouterr()
    assert main(["run", str(mine), "--no-progress", *QUICK]) == 0
    mine.write_text('name = "mine"\n[formation]\nk_att = 2.0\n')
    capsys.readouterr()
    assert main(["run", str(mine), "--no-progress", *QUICK]) == 2
    err = capsys.readouterr().err
    assert "holds the results of a different scenario" in err and "formation.k_att" in err


def test_list_aligns_its_descriptions(capsys):
    assert main(["list"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line and line[0] != "("]
    names = {"x", "xy", "xyz", "sine", "gusty"}
    assert names <= {line.split()[0] for line in lines if not line.startswith(" ")}
    starts = {len(line) - len(line.split(None, 1)[1]) if not line.startswith(" ") else
              len(line) - len(line.lstrip()) for line in lines}
    assert len(starts) == 1, lines  # every description (and its wrapped lines) in one column


def test_keys_filters_by_table_and_keeps_the_markdown_of_the_docs(capsys):
    from quadformation.scenario import describe_schema

    assert main(["keys", "formation"]) == 0
    out = capsys.readouterr().out
    keys = re.findall(r"^  (\S+)", out, re.M)
    assert keys and all(k.startswith("formation.") for k in keys)
    assert "formation.k_att" in keys and "|" not in out
    assert max(len(line) for line in out.splitlines()) <= 120
    assert main(["keys", "--markdown"]) == 0
    assert capsys.readouterr().out.strip() == describe_schema().strip()  # scenarios/README.md
    assert main(["keys", "pid", "--markdown"]) == 0
    rows = capsys.readouterr().out.splitlines()[2:]
    assert rows and all(r.startswith("| `pid.") for r in rows)
    assert main(["keys", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "nosuch" in err and "formation" in err and "sim" in err


def test_simulate_draws_no_bar_unless_asked_and_the_bar_shows_the_end(capsys):
    from quadformation import load_scenario, simulate

    sc = load_scenario("x", ["sim.duration=0.2", "sim.final_window=0.2"])
    capsys.readouterr()
    simulate(sc)
    assert "flying" not in capsys.readouterr().err  # a script or notebook stays quiet
    simulate(sc, progress=True)
    err = capsys.readouterr().err
    assert "x: flying" in err and "50/50" in err, err  # left at its end, not cleared


@pytest.mark.parametrize("terminal, flag, bar", [(False, [], False), (True, [], True),
                                               (True, ["--no-progress"], False)])
def test_the_cli_draws_its_bar_in_a_terminal_only(capsys, monkeypatch, tmp_path, terminal,
                                                  flag, bar):
    """In a terminal the flying bar is drawn and left at its end (125 of 125 updates of
    0.5 s); into a log file or a CI job (stderr not a terminal), or with --no-progress, none."""
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    assert main(["run", "x", *QUICK, "--out", str(tmp_path / "r"), *flag]) == 0
    err = capsys.readouterr().err
    assert ("x: flying" in err and "125/125" in err) == bar, err
