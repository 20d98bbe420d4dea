"""The tables and figure of docs/findings.md from the table of ``sweeps/multimodel.toml``:
``python scripts/findings.py renders/sweeps/multimodel/results.parquet [FIGURE_DIR]``.

Every law met the same 12 draws (common random numbers) in each (heading, pace) cell, so
the comparisons are paired by draw: for a metric m, d_j = m(baseline, draw j) -
m(pdc, draw j), and its mean's 95 % interval is a percentile bootstrap over the draws
(10 000 resamples, seed 0). Flights that did not complete have no comparable RMSE; they
are counted (completed / success) and the RMSE is compared over draws both completed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

#: The zip positions of the sweep: (label, law, frame, integral, pid integrators on).
VARIANTS = {("pdc", "world", False, True): "pdc", ("pdc", "world", True, True): "pdc+I",
            ("lqr", "world", False, True): "lqr", ("lqr", "world", True, True): "lqr+I",
            ("lqr", "heading", False, True): "lqr-h", ("lqr", "heading", True, True): "lqr-h+I",
            ("pid", "world", False, True): "pid", ("pid", "world", False, False): "pid-noI"}
SUCCESS_RADIUS = 0.05  # m, the sweep's success bound


def load(path: str) -> dict:
    t = pq.read_table(path).to_pydict()
    rows = []
    for i in range(len(t["sample_id"])):
        key = (t["control.law"][i], t["control.frame"][i], bool(t["control.integral"][i]),
               t["pid.pos_i_xy"][i] > 0)
        rows.append(dict(variant=VARIANTS[key], yaw=t["leader.yaw_deg"][i],
                         pace=t["leader.move_time"][i], seed=t["seed"][i],
                         status=t["status"][i], rmse=t["leader_tracking_rmse_m"][i],
                         radius=t["formation_radius_error_m"][i],
                         shape=t["shape_residual_max_m"][i],
                         eig=t.get("preflight_max_eig", [None] * len(t["sample_id"]))[i]))
    return rows


def cell(rows, variant, yaw, pace):
    got = {r["seed"]: r for r in rows if (r["variant"], r["yaw"], r["pace"]) == (variant, yaw, pace)}
    return got


def ok(r) -> bool:
    return r["status"] == "completed"


def success(r) -> bool:
    return ok(r) and r["radius"] is not None and r["radius"] <= SUCCESS_RADIUS


def bootstrap(d: np.ndarray, n: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """(mean, 2.5 %, 97.5 %) of the mean of d over a percentile bootstrap."""
    if len(d) == 0:
        return (float("nan"),) * 3
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), (n, len(d)))].mean(axis=1)
    return float(d.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def summary_table(rows) -> str:
    yaws = sorted({r["yaw"] for r in rows})
    paces = sorted({r["pace"] for r in rows}, reverse=True)
    out = ["| heading | move time | law | completed | success | tracking RMSE, median | "
           "radius error, median | preflight max eig |", "| --- " * 8 + "|"]
    for yaw in yaws:
        for pace in paces:
            for v in VARIANTS.values():
                c = list(cell(rows, v, yaw, pace).values())
                done = [r for r in c if ok(r)]
                med = lambda k: (f"{100 * np.median([r[k] for r in done]):.2f} cm"  # noqa: E731
                                 if done else "–")
                eig = c[0]["eig"] if c else None
                out.append(f"| {yaw:g}° | {pace:g} s | {v} | {len(done)}/{len(c)} | "
                           f"{sum(success(r) for r in c)}/{len(c)} | {med('rmse')} | "
                           f"{med('radius')} | {'' if eig is None else f'{eig:+.2f}'} |")
    return "\n".join(out)


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p-value of the discordant pairs (completed by one law only)."""
    from math import comb

    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2 ** n)


def paired_table(rows, pairs) -> tuple[str, list]:
    yaws = sorted({r["yaw"] for r in rows})
    paces = sorted({r["pace"] for r in rows}, reverse=True)
    out = ["| heading | move time | pdc vs | both completed | only pdc completed | only it "
           "completed (McNemar p) | RMSE: it − pdc, mean [95 % CI] | radius error: it − pdc, mean "
           "[95 % CI] |", "| --- " * 8 + "|"]
    fig = []
    for pdc, other in pairs:
        for yaw in yaws:
            for pace in paces:
                a, b = cell(rows, pdc, yaw, pace), cell(rows, other, yaw, pace)
                seeds = sorted(set(a) & set(b))
                both = [s for s in seeds if ok(a[s]) and ok(b[s])]
                only_a = sum(ok(a[s]) and not ok(b[s]) for s in seeds)
                only_b = sum(ok(b[s]) and not ok(a[s]) for s in seeds)
                d = np.array([b[s]["rmse"] - a[s]["rmse"] for s in both])
                dr = np.array([b[s]["radius"] - a[s]["radius"] for s in both])
                m, lo, hi = bootstrap(d)
                mr, lor, hir = bootstrap(dr)
                fig.append((pdc, other, yaw, pace, m, lo, hi))
                f = lambda m, lo, hi: ("–" if not np.isfinite(m) else  # noqa: E731
                                       f"{100 * m:+.2f} cm [{100 * lo:+.2f}, {100 * hi:+.2f}]")
                out.append(f"| {yaw:g}° | {pace:g} s | {other} (pdc = {pdc}) | {len(both)} | "
                           f"{only_a} | {only_b} ({mcnemar_p(only_a, only_b):.2g}) | {f(m, lo, hi)} | "
                           f"{f(mr, lor, hir)} |")
    return "\n".join(out), fig


def figure(fig_rows, path: Path, n_draws: int) -> None:
    from matplotlib.figure import Figure

    f = Figure(figsize=(9, 4.2))
    ax = f.add_subplot()
    labels, xs = [], []
    for k, (pdc, other, yaw, pace, m, lo, hi) in enumerate(fig_rows):
        if not np.isfinite(m):
            continue
        ax.errorbar([k], [100 * m], yerr=[[100 * (m - lo)], [100 * (hi - m)]], fmt="o",
                    color="C0" if pace > 1 else "C3", capsize=3)
        labels.append(f"{other}\n{yaw:g}°, {pace:g}s")
        xs.append(k)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(xs, labels, fontsize=6, rotation=90)
    ax.set_ylabel("tracking RMSE: baseline − pdc (cm)\n> 0: the PDC is better")
    ax.set_title(f"Paired differences over {n_draws} common draws, mean and 95 % bootstrap CI "
                 "(blue 2.5 s moves, red 0.8 s)", fontsize=9)
    f.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    f.savefig(path, dpi=110)


def main(argv: list[str]) -> None:
    rows = load(argv[0])
    print(summary_table(rows))
    print()
    table, fig = paired_table(rows, [("pdc", "lqr"), ("pdc", "lqr-h"), ("pdc", "pid"),
                                     ("pdc+I", "lqr+I"), ("pdc+I", "lqr-h+I")])
    print(table)
    if len(argv) > 1:
        figure(fig, Path(argv[1]) / "multimodel_paired.png", len({r["seed"] for r in rows}))


if __name__ == "__main__":
    main(sys.argv[1:])
