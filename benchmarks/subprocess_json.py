"""What the benchmarks that run another simulator share: whether an interpreter finds a
module, and the JSON line a script run under it prints last.

The other simulators (crazyflow, gym-pybullet-drones) live in interpreters of their own;
their scripts in benchmarks/ import nothing from quadformation and print one JSON line.
"""

from __future__ import annotations

import json
import subprocess


def finds(python: str, module: str) -> bool:
    """Whether ``python`` runs and finds ``module`` (looked up, not imported: importing a
    simulator can take seconds)."""
    code = (f"import importlib.util, sys; "
            f"sys.exit(importlib.util.find_spec({module!r}) is None)")
    try:
        return subprocess.run([python, "-c", code], capture_output=True,
                              timeout=120).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def last_json(cmd: list[str]) -> tuple[dict | None, str]:
    """Run ``cmd``: (its last JSON line, "") or (None, why not). The simulators print
    notices on stdout; the result is the last line that starts with ``{``."""
    proc = subprocess.run(cmd, capture_output=True, text=True)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return None, f"exited with {proc.returncode}: {tail}"
    return json.loads(lines[-1]), ""
