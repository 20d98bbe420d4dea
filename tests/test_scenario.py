"""Scenario files: the paper's cases, clear errors, overrides, reproducibility."""

import tomllib

import numpy as np
import pytest

from quadformation.errors import ScenarioError
from quadformation.scenario import (SCENARIO_DIR, bundled_scenarios, describe_schema,
                                    load_scenario, scenario_from_dict)

PAPER = {  # Section 6 (docs/model.md, Errata and readings)
    "x": ([1, 0, 2], [[0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], [7, 0, 2]),
    "xy": ([1, 0, 2], [[0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], [7, 6, 2]),
    "xyz": ([1, 0, 2], [[2.2, 0.8, 1.8], [-0.3, 0.7, 2.1], [1, -1.5, 1.7]], [7, 6, 8]),
    "sine": ([1, 0, 2], [[2.2, 0.8, 1.8], [-0.3, 0.7, 2.1], [1, -1.5, 1.7]], None),
}


def test_bundled_scenarios_are_the_papers_four():
    assert {p.stem for p in bundled_scenarios()} >= set(PAPER)


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_initial_conditions(name):
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    start, followers, goal = PAPER[name]
    np.testing.assert_allclose(sc.initial_positions[0], start)
    np.testing.assert_allclose(sc.follower_start, followers)
    assert sc.formation.radius == 1.5 and sc.n_followers == 3
    assert sc.d == pytest.approx(2.598, abs=5e-4)
    path = sc.leader_path()
    if goal is None:
        np.testing.assert_allclose(path.at(0.0).pos, start)  # the sine starts at the leader
        np.testing.assert_allclose(path.at(0.0).vel, 0.0, atol=1e-12)
    else:
        np.testing.assert_allclose(path.final_position, goal)
        assert len(path.waypoints) == 7  # "in steps of 1": six 1 m steps


def test_sine_stays_inside_the_ts_envelope():
    sc = load_scenario("sine")
    s = sc.leader.sine
    peak_acc = np.max(np.array(s.amplitude) * np.array(s.omega) ** 2)
    assert np.degrees(np.arctan(peak_acc / 9.81)) < 10.0  # "tilt well under 30 deg"


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,fragments", [
    ("[quadrotor]\nmasss = 1.0\n", ["case.toml", "[quadrotor]", "masss", "accepted", "mass"]),
    ("[leaderr]\nstart = [0, 0, 2]\n", ["case.toml", "leaderr", "accepted"]),
    ("[quadrotor]\nmass = -1.0\n", ["case.toml", "mass", "> 0"]),
    ("[quadrotor]\nmass = \"heavy\"\n", ["case.toml", "mass", "number"]),
    ("[sim]\nintegrator = \"verlet\"\n", ["case.toml", "integrator", "'euler'", "'rk4'"]),
    ("[formation]\nmode = \"flock\"\n", ["mode", "'potential'", "'offsets'"]),
    ("[leader]\nstart = [1, 2]\n", ["start", "three numbers"]),
    ("[sim]\ncontrol_rate = 300.0\n", ["control_rate", "whole number"]),
    ("[sim]\nduration = 0\n", ["duration", "> 0"]),
    ("[formation]\nfollowers = [[1.0, 0.0, 2.0]]\n", ["0.5 m"]),
    ("[lqr]\nthrust = 0.0\n", ["lqr.thrust", "R weights > 0"]),
    ("seed = -3\n", ["seed"]),
    ("[sim\nduration = 1\n", ["case.toml", "not valid TOML"]),
    ("[leader]\npath = \"waypoints\"\n", ["waypoints"]),
    ("[leader.sine]\nomegaa = [1, 1, 1]\n", ["[leader.sine]", "omegaa"]),
    ("[fuzzy]\ncentres_deg = [[0, 0, 0]]\n", ["centres_deg", "custom"]),
    ("[formation]\nn_followers = 5\nfollowers = [[0, 2, 2], [0, -2, 2]]\n", ["n_followers"]),
])
def test_bad_input_is_a_clear_error(tmp_path, text, fragments):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_missing_file_lists_the_bundled_ones():
    with pytest.raises(ScenarioError, match="no such scenario.*sine.*x"):
        load_scenario("no_such_case")


def test_set_overrides_any_key_by_dotted_path():
    sc = load_scenario("x", ["quadrotor.mass=0.5", "formation.k_att=0.7", "sim.integrator=rk4",
                             "leader.goal=[5, 0, 2]", "video.shadows=true"])
    assert sc.quadrotor.mass == 0.5
    assert sc.formation.k_att == 0.7
    assert sc.sim.integrator == "rk4"
    np.testing.assert_allclose(sc.leader_path().final_position, [5, 0, 2])
    assert sc.video.shadows is True
    with pytest.raises(ScenarioError, match="massive"):
        load_scenario("x", ["quadrotor.massive=1"])
    with pytest.raises(ScenarioError, match="KEY=VALUE"):
        load_scenario("x", ["quadrotor.mass"])


def test_resolved_scenario_reloads_to_the_same_scenario(tmp_path):
    import tomli_w

    sc = load_scenario("xyz", ["formation.k_rep=2.0"])
    resolved = sc.resolved()
    p = write(tmp_path, tomli_w.dumps(resolved), "again.toml")
    again = load_scenario(p)
    assert again.resolved() == resolved
    np.testing.assert_allclose(again.initial_positions, sc.initial_positions)


def test_defaults_fill_a_minimal_scenario():
    sc = scenario_from_dict({}, source="<empty>")
    assert sc.n_followers == 3
    np.testing.assert_allclose(np.linalg.norm(sc.follower_start - sc.leader.start, axis=1), 1.5)


def test_scenarios_readme_documents_every_key():
    readme = (SCENARIO_DIR / "README.md").read_text()
    for line in describe_schema().splitlines()[2:]:
        key = line.split("|")[1].strip()
        assert key in readme, f"{key} is not documented in scenarios/README.md"
    # the whole table, defaults and units included, is the schema's
    assert describe_schema() in readme, (
        "scenarios/README.md is stale: python -m quadformation.scenario --write-readme")


def test_every_bundled_file_parses_as_toml():
    for p in bundled_scenarios():
        tomllib.loads(p.read_text())


def test_video_section_is_the_renderer_options():
    from quadformation.render import VideoOptions
    from quadformation.scenario import SECTIONS

    assert SECTIONS["video"] is VideoOptions  # one schema: no hand-kept copy to drift


def test_unknown_keys_get_a_did_you_mean(tmp_path):
    with pytest.raises(ScenarioError, match=r"--set sim.durration: \[sim\]: unknown key\(s\) "
                                            r"'durration'; accepted: .*did you mean 'duration'\?"):
        load_scenario("x", ["sim.durration=3"])
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) or table\(s\) 'formaton'.*did "
                                            r"you mean 'formation'\?"):
        load_scenario("x", ["formaton.radius=2"])
    with pytest.raises(ScenarioError, match=r"no such scenario file .*did you mean 'gusty'\?"):
        load_scenario("gustty")
    # nothing close: no guess
    with pytest.raises(ScenarioError) as err:
        load_scenario("x", ["sim.qqqq=1"])
    assert "did you mean" not in str(err.value)


@pytest.mark.parametrize("text", ["duration = nan", "final_window = " + "9" * 400,
                                  'duration = "long"'])
def test_a_files_own_values_are_checked_even_where_an_option_replaces_them(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(f"[sim]\n{text}\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: \[sim\] (duration|final_window) = .*"
                                            r"\(the file's value, replaced by a command-line "
                                            r"option, must still be valid\)"):
        load_scenario(path, duration=2.0)
    with pytest.raises(ScenarioError, match="must still be valid"):
        load_scenario(path, ["sim.duration=3", "sim.final_window=1"])
    # a valid file value replaced by an option is fine
    path.write_text("[sim]\nduration = 10.0\n")
    assert load_scenario(path, duration=2.0).sim.duration == 2.0


def test_the_configuration_layer_imports_neither_mujoco_numba_nor_control():
    """In a fresh interpreter: importing quadformation.config, and loading, validating and
    resolving a scenario (with a vehicle file and a law's table), leave MuJoCo, numba,
    python-control and SciPy unimported."""
    import subprocess
    import sys

    code = ("import sys\n"
            "import quadformation.config, quadformation.config.loader\n"
            "heavy = ('mujoco', 'numba', 'control', 'scipy')\n"
            "print(sorted(m for m in heavy if m in sys.modules))\n"
            "from quadformation.scenario import load_scenario\n"
            "sc = load_scenario('x_crazyflie', ['control.law=pid', 'pid.att_p=7'])\n"
            "sc.resolved(); load_scenario('gusty').resolved()\n"
            "print(sorted(m for m in heavy if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.splitlines() == ["[]", "[]"], out.stdout + out.stderr


def test_a_folder_named_like_a_bundled_scenario_does_not_hide_it(tmp_path, monkeypatch):
    """`quadformation run x --out x` makes a folder x; `run x` after it is still the
    bundled x (a file of that name would win, a folder does not). A folder that is not a
    bundled name is refused, pointing at its scenario.toml when it is a run folder."""
    from quadformation.errors import ScenarioError

    monkeypatch.chdir(tmp_path)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "scenario.toml").write_text('name = "other"\n')
    sc = load_scenario("x")
    assert sc.name == "x" and sc.source == str(SCENARIO_DIR / "x.toml")
    (tmp_path / "run1").mkdir()
    (tmp_path / "run1" / "scenario.toml").write_text('name = "run1"\n')
    with pytest.raises(ScenarioError, match=r"^run1: a folder, not a scenario file .*did you "
                                            r"mean 'run1/scenario.toml'"):
        load_scenario("run1")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ScenarioError, match=r"^empty: a folder, not a scenario file \(bundled"
                                            r": [^)]*\)$"):
        load_scenario("empty")
    (tmp_path / "x.toml").write_text('name = "mine"\n')  # a file named so is taken as given
    assert load_scenario("x.toml").name == "mine"


def test_a_duration_shorter_than_the_final_window_says_how_to_fit_both():
    with pytest.raises(ScenarioError, match=r"^--set sim.duration: \[sim\] final_window = 5.0 s "
                                            r"is longer than duration = 2.0 s; set "
                                            r"final_window too .*--duration"):
        load_scenario("x", ["sim.duration=2"])
    sc = load_scenario("x", ["sim.duration=2", "sim.final_window=1"])  # as it says
    assert (sc.sim.duration, sc.sim.final_window) == (2.0, 1.0)


def test_a_top_level_key_written_under_a_table_says_where_it_belongs(tmp_path):
    """TOML reads every key after a [table] header as that table's: `vehicle = ...` (or
    `seed`) below [sim] is refused as [sim]'s unknown key, with where it belongs."""
    f = tmp_path / "s.toml"
    f.write_text('[sim]\nduration = 1.0\nfinal_window = 0.5\nvehicle = "crazyflie2"\n')
    with pytest.raises(ScenarioError, match=r"\[sim\]: unknown key\(s\) 'vehicle'; accepted: "
                                            r".*'vehicle' is a top-level key: write it above "
                                            r"the first \[table\]"):
        load_scenario(f)
    with pytest.raises(ScenarioError) as other:  # a key that is no top-level one: no such hint
        load_scenario("x", ["sim.vehicles=1"])
    assert "top-level" not in str(other.value)


def test_a_law_table_no_flown_law_reads_is_warned_about():
    from quadformation.config.checks import preflight_warnings

    def warned(*sets):
        return [w for w in preflight_warnings(load_scenario("x", list(sets)))
                if "is set, but only" in w]

    (only,) = warned("pid.pos_p_xy=9.0")
    assert only.endswith("with --set pid.pos_p_xy: [pid] is set, but only control.law = "
                         "'pid' reads it; this flight's law is 'pdc', which does not use "
                         "those values")
    assert warned("control.law=pid", "pid.pos_p_xy=9.0") == []      # read by the law flown
    assert warned("lqr.pos_xy=2.0") == []      # [lqr] is the PDC's too
    (only,) = warned("control.law=pid", "lqr.pos_xy=2.0")
    assert "[lqr] is set, but only control.law = 'pdc' or 'lqr' reads it" in only
    for name in bundled_scenarios():      # the bundled files set no table they do not read
        assert [w for w in preflight_warnings(load_scenario(name)) if "is set" in w] == []
