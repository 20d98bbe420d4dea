"""Per-sample set-up outside the loop: the LQR gains and the MuJoCo scene.

    python benchmarks/bench_setup.py [--worlds 32] [--repeat 7]

(a) ``design_lqr`` for the paper's 9-rule base: python-control's ``lqr`` per rule (the
    previous path, run here for comparison), the fast path with an empty design cache (a
    new controller model every sample) and with a warm one (a sweep that varies only the
    flown plant); (b) ``build_scene`` for a batch of ``--worlds`` 4-drone worlds, wrench
    path, contacts off, no visuals (as ``batch.simulate_batch`` builds it), each world its
    own mass, and the paper's 4-drone rotor scene with visuals. Prints the minimum and median
    over ``--repeat`` runs; no test asserts on these numbers (timed tests only flake).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import control as ct
import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation import riccati  # noqa: E402
from quadformation.laws.pdc.law import LqrWeights, design_lqr  # noqa: E402
from quadformation.fuzzy import RuleBase, TSModel  # noqa: E402
from quadformation.config.vehicle import QuadrotorParams  # noqa: E402
from quadformation.scene import build_scene  # noqa: E402

PAPER_START = np.array([[1, 0, 2], [0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], float)


def timed(f, repeat: int) -> tuple[float, float]:
    f()  # warm-up: imports, first-call costs
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return min(ts), statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=32, help="4-drone worlds per batch")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

    model = TSModel.build(RuleBase.make("paper"), QuadrotorParams())
    w = LqrWeights()

    def python_control():
        for A, B in zip(model.local.A, model.local.B):
            ct.lqr(A, B, w.Q, w.R)

    def fresh():
        riccati.clear_cache()
        design_lqr(model, w)

    rows = [("design_lqr, python-control ct.lqr per rule", python_control),
            ("design_lqr, Schur path, cache empty", fresh),
            ("design_lqr, Schur path, cache warm", lambda: design_lqr(model, w))]
    per_drone = [QuadrotorParams(mass=0.486 * (1 + 0.01 * k)) for k in range(args.worlds)
                 for _ in range(4)]
    positions = np.vstack([PAPER_START + [10.0 * k, 0, 0] for k in range(args.worlds)])
    rows += [(f"build_scene, {args.worlds} worlds x 4 drones, wrench, no visuals",
              lambda: build_scene(per_drone, positions, actuation="wrench", contacts=False,
                                  visual=False, render_size=(64, 64))),
             ("build_scene, paper 4-drone rotor scene", lambda: build_scene(
                 QuadrotorParams(), PAPER_START))]
    print(f"{'stage':60s} {'min ms':>8s} {'median ms':>10s}")
    with threadpool_limits(1):  # as a sweep worker runs
        for name, f in rows:
            lo, med = timed(f, args.repeat)
            print(f"{name:60s} {lo * 1e3:8.2f} {med * 1e3:10.2f}")


if __name__ == "__main__":
    main()
