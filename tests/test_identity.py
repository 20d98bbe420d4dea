"""The restructured code flies the paper's cases, gusty and the bundled sweeps to the same
bits as the code before it: fingerprints recorded from that code (scripts/fingerprint.py
run on the package at commit d4b81a4, before the configuration layer and the law registry)
in tests/data/fingerprints*.json.

The last bits of a flight depend on the machine too: numpy computes sin, cos, exp ... on
the widest vector code path the processor has, and the paths round differently
(scripts/fingerprint.py, ``platform``). So there is one recording per kind of machine, each
made from that same commit: fingerprints.json on the machine of the first recording (its
paths were not written down), fingerprints-x86-v3.json on an AVX2 machine without AVX-512
(numpy's X86_V3 paths), fingerprints-x86-v4.json on an AVX-512 machine where all eight
functions take X86_V4 paths, arccos, arcsin and arctan2 included. A run must equal one of
them in full; a change of the code's arithmetic matches none.
"""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import fingerprint  # noqa: E402

RECORDED = {p.name: json.loads(p.read_text())
            for p in sorted((ROOT / "tests" / "data").glob("fingerprints*.json"))}


def test_every_recording_covers_the_same_flights():
    names = {n: (sorted(r["scenarios"]), {k: sorted(v) for k, v in r["sweeps"].items()})
             for n, r in RECORDED.items()}
    assert len(RECORDED) >= 2 and len({json.dumps(v) for v in names.values()}) == 1
    digests = [r["scenarios"]["x"] for r in RECORDED.values()]
    assert len(set(digests)) == len(digests)  # each a machine of its own


@pytest.mark.slow
def test_paper_cases_and_gusty_fly_the_recorded_bits():
    got = fingerprint.scenario_fingerprints()
    matches = [n for n, r in RECORDED.items() if r["scenarios"] == got]
    assert matches, (f"the flights match no recording in tests/data (this machine's numpy "
                     f"paths: {fingerprint.platform()})")


@pytest.mark.slow
def test_bundled_sweeps_fly_the_recorded_rows():
    got = fingerprint.sweep_fingerprints()
    differ_by = {}
    for file, recorded in RECORDED.items():
        assert set(got) == set(recorded["sweeps"])
        differ_by[file] = {name: sorted(int(i) for i in rows if got[name].get(i) != rows[i])
                           for name, rows in recorded["sweeps"].items()}
    nearest = min(differ_by, key=lambda f: sum(map(len, differ_by[f].values())))
    differ = {name: ids for name, ids in differ_by[nearest].items() if ids}
    assert not differ, (f"samples that differ from the nearest recording ({nearest}): "
                        f"{differ}; this machine's numpy paths: {fingerprint.platform()}")
