"""The restructured code flies the paper's cases, gusty and the bundled sweeps to the same
bits as the code before it: fingerprints recorded from that code (scripts/fingerprint.py
at commit d4b81a4, before the configuration layer and the law registry) in
tests/data/fingerprints.json."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import fingerprint  # noqa: E402

RECORDED = json.loads((ROOT / "tests" / "data" / "fingerprints.json").read_text())


@pytest.mark.slow
def test_paper_cases_and_gusty_fly_the_recorded_bits():
    assert fingerprint.scenario_fingerprints() == RECORDED["scenarios"]


@pytest.mark.slow
def test_bundled_sweeps_fly_the_recorded_rows():
    got = fingerprint.sweep_fingerprints()
    assert set(got) == set(RECORDED["sweeps"])
    for name, rows in RECORDED["sweeps"].items():
        differ = sorted(int(i) for i in rows if got[name].get(i) != rows[i])
        assert not differ, f"sweep {name}: samples {differ} differ from the recorded rows"
