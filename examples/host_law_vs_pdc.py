"""A plain-NumPy control law compared with the paper's PDC in a small sweep.

No numba, no packaging: the law is a Python class, registered from this script with its
own scenario table, and swept against the PDC over the leader's pace with the testbed's
own sweep machinery (table, summary, figures). Run it from the repository:

    python examples/host_law_vs_pdc.py [--out DIR] [--duration S]

It also flies the law once directly (``simulate(scenario, law=...)``), with wind, sensor
noise and link delay from the bundled ``gusty`` scenario. docs/extending.md explains each
step.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadformation.config import Section, key
from quadformation.laws import HostLaw, Law, laws, register


@dataclass(frozen=True)
class NumpyPDGains(Section):
    """``[numpy_pd]``: gains of the plain-NumPy PD (accelerations per error)."""

    table = "numpy_pd"

    kp_xy: float = key(2.0, "1/s^2", "x and y position gain", gt=0)
    kd_xy: float = key(2.5, "1/s", "x and y velocity gain", gt=0)
    kp_z: float = key(4.0, "1/s^2", "z position gain", gt=0)
    kd_z: float = key(3.0, "1/s", "z velocity gain", gt=0)
    kp_att: float = key(60.0, "1/s^2", "roll and pitch gain: rad/s^2 per rad", gt=0)
    kd_att: float = key(12.0, "1/s", "roll and pitch rate gain", gt=0)


class NumpyPD(HostLaw):
    """Cascaded PD, vectorized over the drones: position errors -> tilt -> torques."""

    name = "numpy_pd"

    def __init__(self, quadrotor, gains: NumpyPDGains):
        self.p, self.k = quadrotor, gains

    def update(self, t, x, ref, thrust_ff):
        p, k = self.p, self.k
        e = ref - x  # (N, 12) errors, paper state order
        ax = k.kp_xy * e[:, 6] + k.kd_xy * e[:, 7]
        ay = k.kp_xy * e[:, 8] + k.kd_xy * e[:, 9]
        az = k.kp_z * e[:, 10] + k.kd_z * e[:, 11]
        c, s = np.cos(x[:, 4]), np.sin(x[:, 4])
        theta_d = np.clip((c * ax + s * ay) / p.gravity, -0.5, 0.5)
        phi_d = np.clip((s * ax - c * ay) / p.gravity, -0.5, 0.5)
        u = np.empty((len(x), 4))
        u[:, 0] = (p.mass * (p.gravity + az) + thrust_ff) / (np.cos(x[:, 0]) * np.cos(x[:, 2]))
        u[:, 1] = p.Ix * (k.kp_att * (phi_d - x[:, 0]) - k.kd_att * x[:, 1]) / p.arm_length
        u[:, 2] = p.Iy * (k.kp_att * (theta_d - x[:, 2]) - k.kd_att * x[:, 3]) / p.arm_length
        yaw_err = np.angle(np.exp(1j * e[:, 4]))
        u[:, 3] = p.Iz * (6.0 * yaw_err - 2.5 * x[:, 5])
        return u


LAW = Law(name="numpy_pd", build=lambda sc: NumpyPD(sc.quadrotor, sc.numpy_pd),
          sections={"numpy_pd": NumpyPDGains}, doc="example: a plain-NumPy cascaded PD")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="renders/examples/host_law_vs_pdc")
    ap.add_argument("--duration", type=float, default=35.0, help="s per flight")
    args = ap.parse_args(argv)
    if "numpy_pd" not in laws():
        register(LAW, package="examples/host_law_vs_pdc.py")

    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate
    from quadformation.sweep import ExecutorHandle, run_sweep, sweep_from_dict

    window = min(5.0, args.duration)
    # 1. one flight, the law object given directly, in the gusty scenario's disturbances
    sc = load_scenario("gusty", [f"sim.duration={args.duration}", f"sim.final_window={window}"])
    res = simulate(sc, law=NumpyPD(sc.quadrotor, NumpyPDGains()), progress=False)
    m = compute_metrics(res)
    print(f"gusty, numpy_pd: {res.status}, radius error {100 * m.formation_radius_error_m:.2f} "
          f"cm, tracking RMSE {100 * m.leader_tracking_rmse_m:.2f} cm")

    # 2. a sweep: control.law x the leader's pace, the law selected by its registered name
    spec = sweep_from_dict({
        "name": "host_law_vs_pdc", "base": "x", "seed": 7, "batch": 1,
        "set": {"sim.duration": args.duration, "sim.final_window": window},
        "grid": {"control.law": ["pdc", "numpy_pd"], "leader.move_time": [2.5, 1.5]},
        "success": {"formation_radius_error_m": 0.05}})
    pool = cf.ThreadPoolExecutor(1)  # in this process, where the law is registered
    handle = ExecutorHandle(pool, "in-process thread", 1, pool.shutdown)
    outcome = run_sweep(spec, Path(args.out), lambda: handle, progress=False)
    import pyarrow.parquet as pq

    rows = pq.read_table(outcome.files["parquet"]).to_pylist()
    print("| law | move_time s | status | radius error cm | leader tracking RMSE cm |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['control.law']} | {r['leader.move_time']} | {r['status']} | "
              f"{100 * r['formation_radius_error_m']:.2f} | "
              f"{100 * r['leader_tracking_rmse_m']:.2f} |")
    print(f"results in {outcome.out_dir}/")
    return {"single": m, "rows": rows}


if __name__ == "__main__":
    main()
