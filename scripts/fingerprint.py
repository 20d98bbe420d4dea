"""Fingerprints of the paper's cases, gusty and the bundled sweeps, to hold a restructuring
to the same bits: ``python scripts/fingerprint.py [--all] > fingerprints.json``.

A scenario's fingerprint is the SHA-256 of every array its flight logs (``SimResult``) and
its status; a sweep sample's is the SHA-256 of its row's metrics and status (the timing
columns left out), flown as a sweep flies it (batched worlds where batchable). Without ``--all``
every sweep contributes its first and last samples and every 25th (tests/test_identity.py
flies those); with it, every sample.

The last bits of a flight depend on the machine as well as the code: numpy computes sin,
cos, exp, tanh, arctan2 ... on the widest vector code path the processor has (on x86-64,
AVX-512 ``X86_V4`` or AVX2 ``X86_V3``), and those paths round differently. So the output
also names the paths of this machine (``platform``), and tests/data holds one recording per
kind of machine, each made from the same code.
"""

from __future__ import annotations

import hashlib
import json
import sys

from pathlib import Path

import numpy as np

SWEEP_DIR = Path(__file__).resolve().parents[1] / "sweeps"

SCENARIOS = ("x", "xy", "xyz", "sine", "gusty")
SWEEPS = ("aggressiveness", "gains", "robustness", "scatter")


#: numpy functions a flight calls whose code path depends on the processor.
MATH_FUNCTIONS = ("sin", "cos", "exp", "log", "tanh", "arctan2", "arcsin", "arccos")


def platform() -> dict:
    """The code paths numpy takes on this machine for :data:`MATH_FUNCTIONS` (float64)."""
    from numpy.lib.introspect import opt_func_info

    info = opt_func_info(func_name="^(" + "|".join(MATH_FUNCTIONS) + ")$",
                         signature="float64")
    return {name: " ".join(sorted({sig["current"] for sig in info[name].values()}))
            for name in sorted(info)}


def array_digest(res) -> str:
    from quadformation.results import ARRAYS

    # the recordings hash these names, absent arrays included; ``leader_ref`` (a batch's
    # result without ``ref``) came later and is ``ref[:, 0]``'s values where present
    h = hashlib.sha256()
    for name in (n for n in ARRAYS if n != "leader_ref"):
        a = getattr(res, name)
        h.update(name.encode())
        if a is not None:
            a = np.ascontiguousarray(a)
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
    h.update(res.status.encode())
    return h.hexdigest()


#: Columns of a sweep row that time the flight (they differ between any two runs).
TIMING = ("sample_wall_time_s", "wall_time_s", "realtime_factor")
#: Metrics added after the recordings (the formation-control literature's): a row's
#: digest covers the columns the recording had, so these are left out of it (their values
#: are tested on their own, tests/test_formation_metrics.py).
LATER = ("convergence_time_s", "hausdorff_m", "edge_length_error_max", "min_connectivity",
         "near_miss_s", "control_effort", "isolated_followers")


def row_digest(row: dict) -> str:
    kept = {k: v for k, v in row.items() if k not in TIMING and k not in LATER}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=repr).encode()).hexdigest()


def sweep_ids(n: int, every: int = 25) -> list[int]:
    return sorted({0, n - 1, *range(0, n, every)})


def scenario_fingerprints(names=SCENARIOS) -> dict:
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    return {name: array_digest(simulate(load_scenario(name), progress=False))
            for name in names}


def sweep_fingerprints(names=SWEEPS, *, everything: bool = False) -> dict:
    from quadformation.sweeps import Task, generate_samples, load_sweep, run_samples

    out = {}
    for name in names:
        spec = load_sweep(SWEEP_DIR / f"{name}.toml")
        samples = generate_samples(spec)
        ids = range(len(samples)) if everything else sweep_ids(len(samples))
        tasks = [Task(base=spec.base, sample=samples[i]) for i in ids]
        rows = []
        for k in range(0, len(tasks), 25):  # batches of the sweep's own size
            rows += run_samples(tasks[k:k + 25])
        out[name] = {str(r["sample_id"]): row_digest(r) for r in rows}
    return out


if __name__ == "__main__":
    everything = "--all" in sys.argv
    print(json.dumps({"platform": platform(), "scenarios": scenario_fingerprints(),
                      "sweeps": sweep_fingerprints(everything=everything)}, indent=1))
