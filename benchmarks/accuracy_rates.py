"""What a lower physics rate costs in accuracy: the x case at 1 kHz and 500 Hz (semi-implicit
Euler, the batched worlds' settings) against RK4 at 1 kHz, the reference (contacts off, the
rotors as site motors and the damping implicit: what RK4 integrates to fourth order).

    python benchmarks/accuracy_rates.py [--duration 35] [--rates 1000,500]

The method of docs/performance.md ("Integrator"): the same scenario flown with each
integrator and physics step, the control updates at the same instants (250 Hz), and the
trajectories compared row by row: the largest position and attitude differences over every
drone and control update, and the metrics each gives. Prints a Markdown table. No test
asserts on these numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation.batch import BATCH_SETTINGS  # noqa: E402
from quadformation.layout import POS  # noqa: E402
from quadformation.metrics import compute_metrics  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from quadformation.sim import simulate  # noqa: E402


def fly(duration: float, hz: int, integrator: str):
    settings = [f"{k}={v}" for k, v in BATCH_SETTINGS.items()]
    if integrator == "rk4":  # RK4 takes the damping its own way, and the rotor forces as
        settings = ["sim.contacts=off"]  # site motors (the wrench is held over a step)
    sc = load_scenario("x", settings + [f"sim.duration={duration}",
                                        f"sim.final_window={min(5.0, duration)}",
                                        f"sim.timestep={1.0 / hz}",
                                        f"sim.integrator={integrator}"])
    return simulate(sc, progress=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=35.0)
    ap.add_argument("--rates", default="1000,500")
    args = ap.parse_args()
    rates = [int(v) for v in args.rates.split(",")]
    ref = fly(args.duration, 1000, "rk4")
    rows = [("RK4", 1000, ref)] + [("Euler", hz, fly(args.duration, hz, "euler"))
                                    for hz in rates]
    print(f"# accuracy_rates: x case, {args.duration:g} s, control 250 Hz, against RK4 at "
          "1 kHz")
    print("| integrator | physics | max position difference | max attitude difference | "
          "radius error | neighbour error | leader tracking RMSE |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, hz, res in rows:
        n = min(len(res.t), len(ref.t))
        dp = np.abs(res.state[:n][:, :, POS] - ref.state[:n][:, :, POS]).max()
        da = np.abs(res.state[:n][:, :, [0, 2, 4]] - ref.state[:n][:, :, [0, 2, 4]]).max()
        m = compute_metrics(res)
        print(f"| {name} | {hz} Hz | {dp * 1e3:.3f} mm | {da * 1e6:.1f} urad | "
              f"{m.formation_radius_error_m * 1e3:.3f} mm | "
              f"{m.neighbour_distance_error_m * 1e3:.3f} mm | "
              f"{m.leader_tracking_rmse_m * 1e2:.4f} cm |")


if __name__ == "__main__":
    main()
