"""The host path (plain-Python laws) against the compiled loop, side by side in one run.

    python benchmarks/bench_host.py [--duration 35] [--repeats 3]

On the paper's 4-drone x case, 250 Hz control, 1 kHz physics:

(a) the compiled PDC (``control.law = "pdc"``: the whole loop in numba);
(b) the host path with a plain NumPy law (examples/host_law_vs_pdc.py's cascaded PD,
    vectorized over the drones): Python is entered once per control update;
(c) the host path with the PDC's own NumPy ``command`` (the same flight as (a), bit for bit).

Prints each one's real-time factor (simulated s per wall s of the flight loop, set-up
apart) as the median of alternating repeats, and the per-update cost of the host path
beyond the compiled loop. No test asserts on these numbers.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation.scenario import load_scenario  # noqa: E402
from quadformation.sim import build_controller, simulate  # noqa: E402


def trivial_law(sc):
    """examples/host_law_vs_pdc.py's NumPy PD: a cascaded PD, vectorized over the drones."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples"))
    from host_law_vs_pdc import NumpyPD, NumpyPDGains

    return NumpyPD(sc.quadrotor, NumpyPDGains())


def pdc_via_host(sc):
    pdc = build_controller(sc)

    class PDCHost:
        name, log_name, log_size = "pdc-host", "mu", pdc.law().log_size

        def update(self, t, x, ref, thrust_ff):
            out = pdc.command(x, ref, thrust_ff=thrust_ff)
            return out.u, out.log
    return PDCHost()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=35.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario("x", [f"sim.duration={args.duration}",
                             f"sim.final_window={min(5.0, args.duration)}"])
    cases = {"compiled PDC": lambda: None, "host, a NumPy PD law": lambda: trivial_law(sc),
             "host, the PDC's NumPy command": lambda: pdc_via_host(sc)}
    for make in cases.values():  # compile everything before timing
        simulate(sc, law=make(), progress=False, duration=0.1)
    rtf: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, make in cases.items():
            res = simulate(sc, law=make(), progress=False)
            assert res.status == "completed", res.message
            rtf[name].append(sc.sim.duration / res.wall_time_s)
    updates = round(sc.sim.duration * sc.sim.control_rate) + 1
    base = statistics.median(rtf["compiled PDC"])
    print(f"x case, 4 drones, {args.duration:g} s, {updates} control updates; "
          f"median of {args.repeats} alternating runs")
    print("| loop | real-time factor | x compiled | us per update beyond compiled |")
    print("| --- | --- | --- | --- |")
    for name, values in rtf.items():
        r = statistics.median(values)
        extra = (args.duration / r - args.duration / base) / updates * 1e6
        print(f"| {name} | {r:.1f} | {r / base:.3f} | {extra:.1f} |")


if __name__ == "__main__":
    main()
