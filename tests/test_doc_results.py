"""The docs agree with the bundled studies' results: what docs/sweeps.md and the sweep files'
headers state about a study is derived here from a fresh run of it.

The aggressiveness study's table in docs/sweeps.md is compared cell by cell with the sweep's
results (each number to the precision it is shown with), and the sentences of its prose and
of ``sweeps/aggressiveness.toml``'s header that summarize the table are rebuilt from the
results and looked up verbatim. Likewise the gains study's stable region. A text that no
longer matches its study fails here; either the study changed (re-run it and update the
text) or the text was wrong.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def flat(text: str) -> str:
    """Text with comment marks and line breaks folded away, for verbatim look-ups."""
    return re.sub(r"\s+", " ", re.sub(r"(?m)^#\s?", "", text))


def shown_equal(shown: str, value: float) -> bool:
    """``value`` rounds to ``shown`` (a number as printed: its decimals are its precision)."""
    decimals = len(shown.split(".")[1]) if "." in shown else 0
    return abs(value - float(shown)) <= 0.5 * 10 ** -decimals + 1e-9


def sweep_rows(name: str, tmp_path: Path):
    """The results table of the bundled sweep ``name``, flown into ``tmp_path``."""
    import pyarrow.parquet as pq

    from quadformation.cli import main

    out = tmp_path / name
    assert main(["sweep", name, "--out", str(out), "--no-progress"]) == 0
    return pq.read_table(out / "results.parquet").to_pylist()


def markdown_table(text: str, heading: str) -> list[list[str]]:
    """The cells of the first Markdown table after ``heading``."""
    body = text.split(heading, 1)[1]
    rows = [line for line in body.splitlines() if line.startswith("|")]
    first = body.splitlines().index(rows[0])
    lines = body.splitlines()[first:]
    rows = [line for line in lines[:next(i for i, line in enumerate(lines)
                                         if not line.startswith("|"))]]
    return [[c.strip() for c in row.strip("|").split("|")] for row in rows if "---" not in row]


def pace(t: float) -> str:
    return f"{t:g} s"


def aggressiveness_statements(rows) -> dict[str, str]:
    """The sentences the docs state about the aggressiveness study, from its results."""
    from quadformation.laws.pid.gains import PIDGains

    by = {(r["control.law"], r["leader.move_time"]): r for r in rows}
    times = sorted({t for _, t in by}, reverse=True)
    out = {}
    for law in ("pdc", "lqr", "pid"):
        lost = [t for t in times if by[law, t]["status"] != "completed"]
        out[law] = (f"{law} completes at every pace" if not lost else
                    f"{law} diverges at {', '.join(pace(t) for t in lost)} and completes at "
                    f"every other pace")
        if lost and any(t < min(lost) for t in times):
            out[law] += f", {pace(min(times))} included"
    cap = PIDGains().max_tilt_deg
    over = [t for t in times if by["pid", t]["max_tilt_deg"] > cap]
    assert over and over == times[-len(over):], over  # the cap is passed from one pace on
    out["pid cap"] = (f"its drones pass that cap at {pace(max(over))} and faster "
                      f"({max(by['pid', t]['max_tilt_deg'] for t in over):.0f}° at most)")
    fast = [t for t in times if t >= 1.0]
    ratios = [by["pdc", t]["leader_tracking_rmse_m"] / by["pid", t]["leader_tracking_rmse_m"]
              for t in fast]
    out["pid tracking"] = (f"tracks {math.floor(min(ratios))}–{math.ceil(max(ratios))}× better "
                           f"than the PDC down to {pace(min(fast))}")
    slowest = by["pid", min(times)]["leader_tracking_rmse_m"] * 100
    out["pid slowest"] = f"at {pace(min(times))} the cap costs it {slowest:.0f} cm of tracking"
    return out


@pytest.mark.slow
def test_the_aggressiveness_docs_match_the_study(tmp_path):
    rows = sweep_rows("aggressiveness", tmp_path)
    by = {(r["control.law"], r["leader.move_time"]): r for r in rows}
    doc = (REPO / "docs" / "sweeps.md").read_text(encoding="utf-8")
    table = markdown_table(doc, "### aggressiveness")
    times = [float(c) for c in table[0][1:]]
    assert sorted(times) == sorted({t for _, t in by})
    assert table[1][0].startswith("tilt for the peak acceleration 5.77/T²")
    for t, cell in zip(times, table[1][1:]):  # closed form: a minimum-jerk 1 m step in T s
        tilt = math.degrees(math.atan(5.7735 / t**2 / 9.81))
        assert shown_equal(cell.rstrip("°"), tilt), (t, cell, tilt)
    checked = 0
    for row in table[2:]:
        law = row[0]
        for t, cell in zip(times, row[1:]):
            r = by[law, t]
            numbers = re.findall(r"\d+(?:\.\d+)?", cell)
            if "diverged" in cell:
                assert r["status"] == "diverged", (law, t, r["status"])
                assert shown_equal(numbers[0], r["max_tilt_deg"]), (law, t, r["max_tilt_deg"])
            else:
                assert r["status"] == "completed", (law, t, r["status"])
                radius, rmse, tilt = numbers
                assert shown_equal(radius, 100 * r["formation_radius_error_m"]), (law, t)
                assert shown_equal(rmse, 100 * r["leader_tracking_rmse_m"]), (law, t)
                assert shown_equal(tilt, r["max_tilt_deg"]), (law, t, r["max_tilt_deg"])
            checked += 1
    assert checked == len(rows)
    header = (REPO / "sweeps" / "aggressiveness.toml").read_text(encoding="utf-8")
    statements = aggressiveness_statements(rows)
    for key in ("pdc", "lqr", "pid"):
        assert statements[key] in flat(header), (key, statements[key])
    for key in ("pid cap", "pid tracking", "pid slowest"):
        assert statements[key] in flat(doc), (key, statements[key])


def gains_statement(rows) -> str:
    """"the formation holds for k_att <= ... at k_rep = ...": the largest k_att up to which
    every flight holds (radius error under the study's 5 cm), per k_rep."""
    k_reps = sorted({r["formation.k_rep"] for r in rows})
    parts = []
    for k_rep in k_reps:
        flights = sorted((r["formation.k_att"], r["success"]) for r in rows
                         if r["formation.k_rep"] == k_rep)
        held = [k for k, ok in flights[:next((i for i, (_, ok) in enumerate(flights)
                                              if not ok), len(flights))]]
        parts.append((held[-1] if held else 0.0, k_rep))
    groups: list[tuple[float, list[float]]] = []
    for k_att, k_rep in parts:  # runs of k_rep with the same limit: "<= 1.5 at k_rep 8-12"
        if groups and groups[-1][0] == k_att:
            groups[-1][1].append(k_rep)
        else:
            groups.append((k_att, [k_rep]))
    said = []
    for k_att, reps in groups:
        at = (f"{reps[0]:g}" if len(reps) == 1 else f"k_rep {reps[0]:g}-{reps[-1]:g}")
        said.append(f"<= {k_att:g} at " + ("k_rep = " + at if not said and len(reps) == 1
                                            else at))
    return ("the formation holds for k_att " + ", ".join(said[:-1]) + " and " + said[-1]
            if len(said) > 1 else "the formation holds for k_att " + said[0])


@pytest.mark.slow
def test_the_gains_header_matches_the_study(tmp_path):
    rows = sweep_rows("gains", tmp_path)
    header = (REPO / "sweeps" / "gains.toml").read_text(encoding="utf-8")
    statement = gains_statement(rows)
    assert statement in flat(header), statement
    doc = (REPO / "docs" / "sweeps.md").read_text(encoding="utf-8")
    table = markdown_table(doc, "### gains")
    k_atts = [float(c) for c in table[0][1:]]
    by = {(r["formation.k_att"], r["formation.k_rep"]): r for r in rows}
    for row in table[1:]:
        k_rep = float(row[0])
        for k_att, cell in zip(k_atts, row[1:]):
            r = by[k_att, k_rep]
            if cell == "✗":  # a follower tipped over
                assert r["status"] == "diverged", (k_att, k_rep, r["status"])
                continue
            assert r["status"] == "completed", (k_att, k_rep, r["status"])
            assert shown_equal(cell.strip("*"), 100 * r["formation_radius_error_m"]), (
                k_att, k_rep, r["formation_radius_error_m"])
            assert cell.startswith("*") == (not r["success"]), (k_att, k_rep)  # italic: > 5 cm
    assert len(table) - 1 == len({k for _, k in by})


#: Pages still being rewritten (none: every page speaks of today); a page here is skipped.
DIARY_ALLOWED: set[str] = set()


def test_the_docs_speak_of_today_without_tracker_numbers():
    """A user cannot look up a tracker number or a work session: the README and docs/ give
    today's figures, methods and commands (history stays in git)."""
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    found = []
    for page in pages:
        if page.name in DIARY_ALLOWED:
            continue
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for pattern in (r"\bissues? #?\d+", r"\bsittings?\b", r"\bstop \d+"):
                if re.search(pattern, line, re.I):
                    found.append(f"{page.relative_to(REPO)}:{n}: {line.strip()[:80]}")
    assert found == []


@pytest.mark.slow
def test_the_scatter_figures_match_its_first_40_draws(tmp_path):
    """docs/sweeps.md gives the scatter study's figures over its first 40 draws (the same
    file with ``samples = 40``: the draws are those of the full study)."""
    import statistics

    import pyarrow.parquet as pq

    from quadformation.cli import main

    text = (REPO / "sweeps" / "scatter.toml").read_text(encoding="utf-8")
    assert "samples = 500" in text
    study = tmp_path / "scatter40.toml"
    study.write_text(text.replace("samples = 500", "samples = 40"), encoding="utf-8")
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    doc = flat((REPO / "docs" / "sweeps.md").read_text(encoding="utf-8"))
    said = re.search(r"all (\d+) hold the formation; radius error over the final 5 s "
                     r"([\d.]+)–([\d.]+) cm \(median ([\d.]+) cm, against ([\d.]+) cm from the "
                     r"case's own start\), neighbour error ≤ ([\d.]+) cm, smallest separation "
                     r"during the flight ([\d.]+) m, tilt ≤ (\d+)°", doc)
    assert said, "the scatter sentence of docs/sweeps.md changed: update this test with it"
    n, lo, hi, median, own, neighbour, separation, tilt = said.groups()
    assert int(n) == len(rows) == sum(bool(r["success"]) for r in rows)
    radius = [100 * r["formation_radius_error_m"] for r in rows]
    assert shown_equal(lo, min(radius)) and shown_equal(hi, max(radius)), (min(radius),
                                                                          max(radius))
    assert shown_equal(median, statistics.median(radius)), statistics.median(radius)
    assert 100 * max(r["neighbour_distance_error_m"] for r in rows) <= float(neighbour) + 0.05
    assert shown_equal(separation, min(r["min_separation_m"] for r in rows))
    assert max(r["max_tilt_deg"] for r in rows) <= float(tilt) + 0.5
    assert own == "0.66"  # the x-y-z case's own start: the README's table of the four cases


@pytest.mark.slow
def test_the_readmes_numbers_are_the_four_cases_flown():
    """The README's table of the four paper cases and its first run's summary are the
    bundled cases flown at full length, each number to the precision it is shown with."""
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    table = markdown_table(readme, "## The four paper cases")
    assert table[0][2:] == ["radius error", "neighbour error", "min separation", "max tilt",
                            "leader tracking RMSE"]
    names = {"x": "x", "x–y": "xy", "x–y–z": "xyz", "sine": "sine"}
    metrics = {}
    for row in table[1:]:
        name = names[row[0].split()[1]]
        m = metrics[name] = compute_metrics(simulate(load_scenario(name)))
        assert m.status == "completed", name
        shown = [re.match(r"[\d.]+", cell).group() for cell in row[2:]]
        for cell, value in zip(shown, (100 * m.formation_radius_error_m,
                                       100 * m.neighbour_distance_error_m, m.min_separation_m,
                                       m.max_tilt_deg, 100 * m.leader_tracking_rmse_m)):
            assert shown_equal(cell, value), (name, row, value)
    assert len(metrics) == 4
    summary = readme.split("```text\n", 1)[1].split("```", 1)[0]
    x = metrics["x"]
    for label, value in (("leader final error", 100 * x.leader_final_error_m),
                         ("leader tracking RMSE", 100 * x.leader_tracking_rmse_m),
                         ("formation radius error", 100 * x.formation_radius_error_m),
                         ("neighbour distance error", 100 * x.neighbour_distance_error_m),
                         ("min separation", x.min_separation_m),
                         ("max tilt", x.max_tilt_deg)):
        said = re.search(rf"{label}\s+([\d.]+)", summary)
        assert said and shown_equal(said.group(1), value), (label, value)


@pytest.mark.slow
def test_the_control_pages_aggressiveness_table_is_its_flights():
    """docs/control.md's table of single flights at faster moves (`run x --set
    leader.move_time=T --set control.law=L`): status, divergence time and every number."""
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    doc = (REPO / "docs" / "control.md").read_text(encoding="utf-8")
    table = markdown_table(doc, "### Aggressiveness: where each law stops holding the formation")
    assert table[0] == ["move_time", "law", "status", "tracking RMSE", "radius error",
                        "min separation", "max tilt"]
    for row in table[1:]:
        t, law = float(row[0].rstrip(" s")), row[1]
        res = simulate(load_scenario("x", [f"leader.move_time={t}", f"control.law={law}"]))
        m = compute_metrics(res)
        num = [re.match(r"[\d.]+", c).group() if re.match(r"[\d.]+", c) else None
               for c in row[3:]]
        assert shown_equal(num[0], 100 * m.leader_tracking_rmse_m), (row, m)
        assert shown_equal(num[3], m.max_tilt_deg), (row, m.max_tilt_deg)
        if "diverged" in row[2]:
            assert m.status == "diverged", row
            at = re.search(r"at ([\d.]+) s", row[2]).group(1)
            assert shown_equal(at, m.sim_time_s), (row, m.sim_time_s)
            continue
        assert m.status == row[2] == "completed", row
        assert shown_equal(num[1], 100 * m.formation_radius_error_m), (row, m)
        assert shown_equal(num[2], m.min_separation_m), (row, m)
