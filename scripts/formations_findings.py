"""The tables and figure of docs/findings.md's formation-strategy section from the table of
``sweeps/formations.toml``:
``python scripts/formations_findings.py renders/sweeps/formations/results.parquet [FIGURE_DIR]``.

Every strategy flew the same draws (scenario seeds) on every graph, follower count and
condition (common random numbers), so strategies are compared pair by pair: a pair is one
block (graph, N, draw) flown by both, d = m(strategy, block) - m(reference, block), and the
mean's 95 % interval is the percentile bootstrap of scripts/findings.py over the blocks. In
the clean condition nothing random flies, so the draws of a cell are one flight repeated:
only the first draw counts there (8 blocks, not 16). The metric is the shape residual
(``shape_residual_max_m``: the largest, over the final 5 s, of the RMS distance of the
followers from the best-fitted leader-centred polygon) unless said otherwise; flights that did
not complete are counted, and the differences are over blocks both completed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
from findings import bootstrap, mcnemar_p  # noqa: E402  (the same interval and test)

STRATEGIES = ["potential", "offsets", "consensus", "distance", "bearing", "flocking", "virtual"]
CONDITIONS = ["clean", "gusty", "loss20"]
SUCCESS_SHAPE = 0.05  # m, the sweep's success bound on shape_residual_max_m
METRIC = "shape_residual_max_m"
WHOLE = "radius_error_rms_m"  # m, RMS over the whole flight and every follower of r_0i - R


def load(path: str) -> list[dict]:
    t = pq.read_table(path).to_pydict()
    keep = ("status", METRIC, "shape_residual_rms_m", "radius_error_rms_m", "hausdorff_m",
            "edge_length_error_max", "min_separation_m", "max_tilt_deg", "control_effort")
    rows = []
    for i in range(len(t["sample_id"])):
        r = dict(mode=t["formation.mode"][i], graph=t["graph.topology"][i],
                 n=t["formation.n_followers"][i], cond=t["description"][i], seed=t["seed"][i])
        r.update({k: t[k][i] for k in keep})
        rows.append(r)
    # the first draw's seed (sample ids run over draws innermost); clean keeps that one only
    first_seed = t["seed"][0] if rows else None
    return [r for r in rows if r["cond"] != "clean" or r["seed"] == first_seed]


def blocks(rows, mode: str, cond: str, *, n: int | None = None) -> dict:
    """(graph, N, seed) -> row for one strategy under one condition (one N if given)."""
    return {(r["graph"], r["n"], r["seed"]): r for r in rows
            if r["mode"] == mode and r["cond"] == cond and (n is None or r["n"] == n)}


def ok(r, metric: str = METRIC) -> bool:
    return r["status"] == "completed" and r[metric] is not None and np.isfinite(r[metric])


def cm(x: float) -> str:
    return f"{100 * x:.2f}" if np.isfinite(x) else "–"


def summary_table(rows) -> str:
    """Per condition and strategy: completed, success, median shape residual per N."""
    ns = sorted({r["n"] for r in rows})
    out = ["| condition | strategy | completed | success (≤ 5 cm) | "
           + " | ".join(f"shape residual, N = {n}: median [max] cm" for n in ns)
           + " | min separation | max tilt |", "| --- " * (6 + len(ns)) + "|"]
    for cond in CONDITIONS:
        for mode in STRATEGIES:
            c = list(blocks(rows, mode, cond).values())
            if not c:
                continue
            done = [r for r in c if ok(r)]
            per_n = []
            for n in ns:
                v = [r[METRIC] for r in done if r["n"] == n]
                per_n.append(f"{cm(np.median(v))} [{cm(max(v))}]" if v else "–")
            sep = min((r["min_separation_m"] for r in done), default=float("nan"))
            tilt = max((r["max_tilt_deg"] for r in done), default=float("nan"))
            out.append(f"| {cond} | {mode} | {len(done)}/{len(c)} | "
                       f"{sum(r[METRIC] <= SUCCESS_SHAPE for r in done)}/{len(c)} | "
                       + " | ".join(per_n) + f" | {sep:.2f} m | {tilt:.0f}° |")
    return "\n".join(out)


def paired(rows, a: str, b: str, cond: str, *, metric: str = METRIC, n: int | None = None):
    """Strategy b against a under one condition over the blocks both flew: (pairs both
    completed, only a completed, only b completed, (mean, 2.5 %, 97.5 %) of b - a)."""
    A, B = blocks(rows, a, cond, n=n), blocks(rows, b, cond, n=n)
    keys = sorted(set(A) & set(B))
    both = [k for k in keys if ok(A[k], metric) and ok(B[k], metric)]
    only_a = sum(ok(A[k]) and not ok(B[k]) for k in keys)
    only_b = sum(ok(B[k]) and not ok(A[k]) for k in keys)
    d = np.array([B[k][metric] - A[k][metric] for k in both])
    return len(both), only_a, only_b, bootstrap(d)


def ci(m, lo, hi) -> str:
    return "–" if not np.isfinite(m) else f"{100 * m:+.2f} [{100 * lo:+.2f}, {100 * hi:+.2f}]"


def against(rows, ref: str = "potential", metric: str = METRIC,
            conditions: tuple = tuple(CONDITIONS)) -> tuple[str, list]:
    """Each strategy against a reference (the paper's potential fields), per condition and N."""
    ns = sorted({r["n"] for r in rows})
    out = ["| condition | strategy | " + " | ".join(
        f"N = {n}: pairs (only one completed) | N = {n}: it − {ref}, cm [95 % CI]"
        for n in ns) + " |", "| --- " * (2 + 2 * len(ns)) + "|"]
    fig = []
    for cond in conditions:
        for mode in [m for m in STRATEGIES if m != ref]:
            cells = []
            for n in ns:
                k, oa, ob, (m, lo, hi) = paired(rows, ref, mode, cond, n=n,
                                             metric=metric)
                fig.append((cond, mode, n, m, lo, hi))
                disc = f" ({oa}–{ob}, p = {mcnemar_p(oa, ob):.2g})" if oa or ob else ""
                cells += [f"{k}{disc}", ci(m, lo, hi)]
            out.append(f"| {cond} | {mode} | " + " | ".join(cells) + " |")
    return "\n".join(out), fig


def against_clean(rows, metric: str = METRIC) -> str:
    """What each condition costs each strategy: the condition's flight minus the clean one on
    the same (graph, N), over its blocks (graph, N, draw)."""
    out = ["| strategy | gusty − clean, cm [95 % CI] | loss20 − clean, cm [95 % CI] |",
           "| --- | --- | --- |"]
    for mode in STRATEGIES:
        cells = []
        for cond in CONDITIONS[1:]:
            clean = {k[:2]: v for k, v in blocks(rows, mode, "clean").items()}
            other = blocks(rows, mode, cond)
            d = np.array([r[metric] - clean[k[:2]][metric] for k, r in other.items()
                          if k[:2] in clean and ok(r, metric) and ok(clean[k[:2]], metric)])
            cells.append(ci(*bootstrap(d)) + f" (n = {len(d)})")
        out.append(f"| {mode} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def graph_table(rows, cond: str) -> str:
    """Median shape residual (cm) per strategy and graph under one condition, per N."""
    ns, graphs = sorted({r["n"] for r in rows}), ["complete", "ring", "knn", "range"]
    out = ["| strategy | " + " | ".join(f"{g}, N = {n}" for n in ns for g in graphs) + " |",
           "| --- " * (1 + len(ns) * len(graphs)) + "|"]
    for mode in STRATEGIES:
        cells = []
        for n in ns:
            for g in graphs:
                v = [r[METRIC] for k, r in blocks(rows, mode, cond, n=n).items()
                     if k[0] == g and ok(r)]
                cells.append(cm(np.median(v)) if v else "–")
        out.append(f"| {mode} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def ranking(rows, cond: str, n: int) -> str:
    """Strategies by their median shape residual under one condition and N."""
    med = []
    for mode in STRATEGIES:
        v = [r[METRIC] for r in blocks(rows, mode, cond, n=n).values() if ok(r)]
        med.append((np.median(v) if v else np.inf, mode))
    return ", ".join(f"{m} {cm(x)}" for x, m in sorted(med))


def figure(fig_rows, path: Path) -> None:
    from matplotlib.figure import Figure

    f = Figure(figsize=(9.5, 4.4))
    axes = f.subplots(1, len(CONDITIONS), sharey=True)
    for ax, cond in zip(axes, CONDITIONS):
        sel = [r for r in fig_rows if r[0] == cond and np.isfinite(r[3])]
        modes = STRATEGIES[1:]
        for (_, mode, n, m, lo, hi) in sel:
            x = modes.index(mode) + (-0.15 if n == min(r[2] for r in sel) else 0.15)
            # symlog keeps centimetre gaps and metre-scale flocking on one axis
            ax.errorbar([x], [100 * m], yerr=[[100 * (m - lo)], [100 * (hi - m)]], fmt="o",
                        ms=4, capsize=2, color="C0" if n == min(r[2] for r in sel) else "C3")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xticks(range(len(modes)), modes, rotation=60, fontsize=8)
        ax.set_title(cond, fontsize=9)
    axes[0].set_ylabel("shape residual, final 5 s: strategy − potential (cm)\n< 0: holds the "
                       "polygon better than the paper's")
    f.suptitle("Paired differences with the potential fields over common blocks (graph × draw), "
               "mean and 95 % bootstrap CI; blue N = 4, red N = 10", fontsize=9)
    f.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    f.savefig(path, dpi=110)


def main(argv: list[str]) -> None:
    rows = load(argv[0])
    print(summary_table(rows))
    print()
    table, fig = against(rows)
    print(table)
    print()
    print(against_clean(rows))
    print()
    # the whole flight (the gust comes at 12 s, the final window is hover at the goal)
    print(f"### {WHOLE}: whole flight")
    print(against(rows, metric=WHOLE)[0])
    print()
    print(against_clean(rows, WHOLE))
    print()
    print("### under gusts, against the best median (bearing)")
    print(against(rows, "bearing", conditions=("gusty",))[0])
    print()
    print(f"### {METRIC} under gusts, median per graph (cm)")
    print(graph_table(rows, "gusty"))
    print()
    for cond in CONDITIONS:
        for n in sorted({r["n"] for r in rows}):
            print(f"{cond}, N = {n}: {ranking(rows, cond, n)}")
    if len(argv) > 1:
        figure(fig, Path(argv[1]) / "formations_paired.png")


if __name__ == "__main__":
    main(sys.argv[1:])
