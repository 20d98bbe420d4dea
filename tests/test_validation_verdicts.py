"""Verdicts of ``quadformation validate``: each check with its bound, its verdict, the reason
in one sentence and the docs section that explains it (quadformation.validation.checks), in
the terminal and in validation.json; the exit code set by the ACCEPT_* bounds only."""

import dataclasses
import json
import re
from pathlib import Path

import pytest

from quadformation import validation as V
from quadformation import validation_report as R

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def result():
    return V.run_validation(lmi=False)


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
    assert not cs["PDC LMI"].gates and not cs["LQR closed loop, max Re eig over rules"].gates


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
        return by_name(dataclasses.replace(result, stability=st))["PDC LMI"]

    no = lmi(False)
    assert no.verdict == "not certified" and "expected for the paper's rule base" in no.reason
    assert "section 7" in no.docs
    assert lmi(True).verdict == "certified"
    assert by_name(result)["PDC LMI"].verdict == "not run"       # lmi=False
    other = dataclasses.replace(result, rule_base="custom",
                                stability=dataclasses.replace(result.stability,
                                                              feasible=False))
    assert "paper" not in by_name(other)["PDC LMI"].reason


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
    assert R.run_validate_cli(str(tmp_path / "v")) == 1
