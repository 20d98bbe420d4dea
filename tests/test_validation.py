"""PRBS validation (Section 3.3, Fig. 4): T-S model and MuJoCo against the corrected Eq. (2).

Default run: level hover at (0, 0, 2) m, per-rotor PRBS w_eq (1 +- 0.005), bits of 50 ms,
seed 16, 2 s at dt = 1 ms. The bounds asserted are ``quadformation.validation.ACCEPT_*``;
docs/control.md lists the measured values. The computation (``validation``) and its report
(``validation_report``: figure, JSON, CLI) are tested apart.
"""

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadformation import frames as F
from quadformation import validation as V
from quadformation import validation_report as R
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.config.vehicle import QuadrotorParams


@pytest.fixture(scope="module")
def result():
    """The default run, without the PDC LMI test (test_report_carries_the_pdc_lmi_result)."""
    return V.run_validation(lmi=False)


def test_agreement_within_documented_bounds(result):
    assert V.within_bounds(result) == []
    # and the tighter figures measured for the default run (docs/control.md)
    for name in ("phi", "theta", "psi"):
        assert result.by_name(name).nrmse_ts < 0.01  # measured 1.3e-3, 4.6e-3, 1.6e-4
    for name in ("phi", "theta", "x", "y", "z"):
        assert result.by_name(name).nrmse_mujoco < 0.01  # measured <= 3.1e-3


def test_the_run_is_informative(result):
    """The PRBS really excites the attitude (else agreement would be trivial) and stays
    inside the T-S envelope (|tilt| < 30 deg)."""
    tilt = np.abs(result.x_nonlinear[:, [F.PHI, F.THETA]])
    assert 0.05 < tilt.max() < np.deg2rad(30)  # measured 0.19 rad
    assert result.by_name("x").range > 0.1 and result.by_name("y").range > 0.1
    w = result.rotor_speed / QuadrotorParams().hover_rotor_speed
    np.testing.assert_allclose(np.unique(w.round(12)), [0.995, 1.005])
    assert result.t[-1] == pytest.approx(2.0) and result.x_ts.shape == (2001, 12)


def test_ts_altitude_drift_is_the_blend_lift(result):
    """The T-S model's z runs away from Eq. (2)'s because of its spurious lift at level
    hover, a = sum_i mu_i(0) g (a_i tan a_i + cos a_i - 1) = 0.122 m/s^2: the gap at 2 s is
    within a factor 1.5 of a T^2 / 2 (0.245 m; measured 0.309 m)."""
    model = TSModel.build(RuleBase.make("paper"), QuadrotorParams())
    a = V.ts_hover_vertical_acceleration(model)
    tilt = np.deg2rad(30)
    expected = 4 * 2.0**-4 / (3 + 6 * 2.0**-4) * 9.81 * (tilt * np.tan(tilt) + np.cos(tilt) - 1)
    assert a == pytest.approx(expected, rel=1e-12)
    gap = result.x_ts[-1, F.Z] - result.x_nonlinear[-1, F.Z]
    assert 0.5 * a * 2.0**2 / 1.5 < gap < 1.5 * 0.5 * a * 2.0**2


def test_mujoco_yaw_gap_is_the_small_angle_kinematics(result):
    """Eq. (2) integrates body rates as Euler rates; MuJoCo is exact:
    psi_dot = (q sin phi + r cos phi) / cos theta. The rate gap is that term's size."""
    x = result.x_mujoco
    rates_body = F.euler_rates_to_body_rates(x[:, F.ANGLES], x[:, F.RATES])
    kinematic = np.abs(x[:, F.DPSI] - rates_body[:, 2]).max()
    assert 0.2 * kinematic < result.by_name("psi_dot").max_abs_mujoco < 2 * kinematic
    assert result.by_name("psi").max_abs_mujoco < V.ACCEPT_MAX_ABS_MUJOCO_PSI


def test_files_are_written_and_parse(result, tmp_path):
    files = R.write_report(result, tmp_path / "v")
    assert files.figure_path == tmp_path / "v" / "validation.png"
    assert files.figure_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert files.figure_path.stat().st_size > 20_000
    assert sorted(p.name for p in (tmp_path / "v").iterdir()) == ["validation.json",
                                                                  "validation.png"]
    doc = json.loads(files.json_path.read_text())
    assert doc["horizon_s"] == 2.0 and doc["seed"] == 16 and doc["amplitude"] == 0.005
    assert list(doc["states"]) == list(F.STATE_NAMES)
    for name, entry in doc["states"].items():
        a = result.by_name(name)
        assert entry["nrmse_ts"] == pytest.approx(a.nrmse_ts)
        assert entry["max_abs_mujoco"] == pytest.approx(a.max_abs_mujoco)
        assert entry["unit"] == F.STATE_UNITS[F.STATE_NAMES.index(name)]
    assert doc["pdc_lmi"]["feasible"] is None  # not requested by the fixture
    eig = doc["lqr_closed_loop_max_real_eig"]
    assert len(eig) == 9 and max(eig) < -1.0
    assert doc["rule_base"] == "paper" and doc["n_rules"] == 9
    np.testing.assert_allclose(doc["rule_centres_deg"][2], [30.0, 0.0, 0.0])


@pytest.mark.slow
def test_report_carries_the_pdc_lmi_result(tmp_path):
    """The LMI result reaches the JSON (its numbers: tests/test_stability.py)."""
    pytest.importorskip("cvxpy")
    res = V.run_validation(horizon_s=0.1, lmi=True)
    lmi = json.loads(R.write_report(res, tmp_path).json_path.read_text())["pdc_lmi"]
    assert lmi["feasible"] is False and lmi["n_rules"] == 7 and lmi["decay_rate"] < 0


@pytest.mark.slow  # a fresh interpreter (5 s)
def test_figure_leaves_the_users_backend_alone(tmp_path):
    """A notebook user's backend survives: the report never calls matplotlib.use, and its
    figure is a bare Figure that pyplot does not know (a fresh interpreter, since other
    tests and plots.py switch the backend; python-control imports pyplot itself)."""
    code = ("import sys, matplotlib\n"
            "matplotlib.use('svg')\n"
            "from quadformation import validation as V, validation_report as R\n"
            "R.write_report(V.run_validation(horizon_s=0.05, lmi=False), sys.argv[1])\n"
            "import matplotlib.pyplot as plt\n"
            "print(matplotlib.get_backend(), plt.get_fignums())\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["svg", "[]"]
    assert (tmp_path / "validation.png").stat().st_size > 0


def test_same_seed_same_run():
    a = V.run_validation(horizon_s=0.1, lmi=False)
    b = V.run_validation(horizon_s=0.1, lmi=False)
    c = V.run_validation(horizon_s=0.1, lmi=False, seed=17)
    np.testing.assert_array_equal(a.x_mujoco, b.x_mujoco)
    assert not np.array_equal(a.rotor_speed, c.rotor_speed)


def test_cli_helper_prints_a_table_and_returns_zero(tmp_path, capsys, monkeypatch):
    calls = {}
    real = V.run_validation

    def short(**kw):  # the CLI's own defaults, but a short horizon and no LMI
        calls.update(kw)
        return real(horizon_s=0.5, lmi=False)

    monkeypatch.setattr(R, "run_validation", short)
    assert R.run_validate_cli(str(tmp_path / "v")) == 0
    text = capsys.readouterr().out
    assert calls == {"progress": True}
    for name in F.STATE_NAMES:
        assert f"\n{name} " in text
    assert f"wrote {tmp_path / 'v' / 'validation.png'}" in text
    assert (tmp_path / "v" / "validation.json").exists()


def test_unwritable_report_folder_is_an_output_error(tmp_path, result):
    from quadformation.errors import OutputError
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="afile"):
        R.write_report(result, blocker / "sub")
    with pytest.raises(OutputError, match="afile"):
        R.run_validate_cli(str(blocker))


def test_bad_settings_are_rejected():
    from quadformation.errors import ParameterError
    with pytest.raises(ParameterError, match="amplitude"):
        V.run_validation(amplitude=1.5)
    with pytest.raises(ParameterError, match="horizon"):
        V.run_validation(horizon_s=0.0)


# --- verdicts: each check with its bound, a verdict, the reason and the docs section -----
ROOT = Path(__file__).resolve().parents[1]


def by_name(result):
    return {c.name: c for c in V.checks(result)}


def test_each_bounded_check_carries_its_bound_and_sets_the_exit_code(result):
    cs = by_name(result)
    for bounds, which in ((V.ACCEPT_NRMSE_TS, "T-S"), (V.ACCEPT_NRMSE_MUJOCO, "MuJoCo")):
        for name, bound in bounds.items():
            c = cs[f"{which} {name} NRMSE"]
            assert c.bound == bound and c.gates and c.verdict == "pass"
    assert [c.name for c in V.checks(result) if c.gates] == [
        *(f"T-S {n} NRMSE" for n in ("phi", "theta", "psi", "x", "y")),
        *(f"MuJoCo {n} NRMSE" for n in ("phi", "theta", "x", "y", "z")),
        "MuJoCo psi max |error|"]
    assert not cs[V.LMI_CHECK].gates and not cs["LQR closed loop, max Re eig over rules"].gates


def test_the_large_unbounded_errors_are_expected_and_point_to_the_docs(result):
    cs = by_name(result)
    z = cs["T-S z NRMSE"]
    assert z.value > 1 and z.bound is None and z.verdict == "expected"     # 2.76 measured
    assert "0.122" in z.reason and "section 2" in z.docs
    assert cs["MuJoCo psi NRMSE"].verdict == "expected"
    assert cs["T-S phi_dot NRMSE"].verdict == "info"
    # every docs section a verdict names exists, and says what the verdict says
    control = (ROOT / "docs" / "control.md").read_text(encoding="utf-8")
    for c in V.checks(result):
        if not c.docs:
            continue
        path, _, where = c.docs.partition(", ")
        text = (ROOT / path).read_text(encoding="utf-8")
        for n in re.findall(r"section (\d+)", where):
            assert re.search(rf"^## {n}\. ", text, re.M), (c.name, c.docs)
    sec2 = control.split("\n## 2. ")[1].split("\n## 3. ")[0]
    assert "A property of the blend" in sec2 and "+0.122 m/s²" in sec2
    sec7 = control.split("\n## 7. ")[1].split("\n## 8. ")[0]
    assert "infeasible" in sec7 and "sufficient" in sec7 and "yaw rules" in sec7


def test_the_pdc_lmi_gets_a_verdict_not_a_bare_infeasible(result):
    def lmi(feasible):
        st = dataclasses.replace(result.stability, feasible=feasible, decay_rate=-0.448,
                                 message="infeasible: ...")
        return by_name(dataclasses.replace(result, stability=st))[V.LMI_CHECK]

    no = lmi(False)
    assert no.verdict == "not certified" and "expected for the paper's rule base" in no.reason
    assert "section 7" in no.docs
    assert lmi(True).verdict == "certified"
    assert by_name(result)[V.LMI_CHECK].verdict == "not run"       # lmi=False
    other = dataclasses.replace(result, rule_base="custom",
                                stability=dataclasses.replace(result.stability,
                                                              feasible=False))
    assert "paper" not in by_name(other)[V.LMI_CHECK].reason


def test_terminal_and_json_say_the_verdicts(result, tmp_path):
    text = R.summary_table(result)
    assert "Verdict: PASS: 11 of 11 acceptance bounds hold" in text
    z_row = next(x for x in text.splitlines() if x.startswith("z "))
    assert "expected*" in z_row and " 0.02 ok " in z_row         # T-S expected, MuJoCo ok
    # T-S z and z_dot share one explanation, said once
    assert text.count("spurious +0.122 m/s^2") == 1
    assert "T-S z NRMSE 2.76, T-S z_dot NRMSE 1.3: expected:" in text
    doc = json.loads(json.dumps(R.validation_document(result)))
    assert doc["verdict"] == "pass"
    z = next(c for c in doc["checks"] if c["name"] == "T-S z NRMSE")
    assert z["verdict"] == "expected" and z["bound"] is None and "docs/control.md" in z["docs"]


def test_a_violated_bound_fails_with_its_bound_and_exit_code_1(result, tmp_path, monkeypatch):
    bad = tuple(dataclasses.replace(a, nrmse_ts=0.05) if a.name == "phi" else a
                for a in result.agreement)
    worse = dataclasses.replace(result, agreement=bad)
    assert V.within_bounds(worse) == ["T-S phi NRMSE 0.05 > 0.02"]
    assert "Verdict: FAIL: 10 of 11" in R.summary_table(worse)
    assert R.validation_document(worse)["verdict"] == "fail"
    monkeypatch.setattr(R, "run_validation", lambda **kw: worse)
    # the files are test_files_are_written_and_parse's: here only the exit code
    monkeypatch.setattr(R, "write_report", lambda res, out: R.ValidationFiles(
        figure_path=tmp_path / "v.png", json_path=tmp_path / "v.json"))
    assert R.run_validate_cli(str(tmp_path / "v")) == 1
