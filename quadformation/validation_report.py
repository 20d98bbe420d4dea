"""The PRBS validation's figure, JSON report and command line (``quadformation validate``).

The computation is :func:`quadformation.validation.run_validation`; this module only
presents a :class:`~quadformation.validation.ValidationResult`. The figure is built on a
bare :class:`matplotlib.figure.Figure` (no pyplot, no ``matplotlib.use``), so drawing it
leaves the user's matplotlib backend and open figures alone. Files are written atomically
(a temporary file in the same folder, then a rename).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadformation.errors import OutputError
from quadformation.files import write_atomic
from quadformation.validation import (ValidationResult, checks, run_validation,
                                      within_bounds)

#: Default output directory of ``quadformation validate``.
DEFAULT_OUT_DIR = "renders/validation"
#: File names inside the output directory.
FIGURE_NAME, JSON_NAME = "validation.png", "validation.json"


@dataclass(frozen=True)
class ValidationFiles:
    """Where a validation report was written.

    Attributes
    ----------
    figure_path : the Fig. 4-like PNG (12 panels: each state vs time, three models).
    json_path : the agreement numbers, settings, PDC LMI and LQR results.
    """

    figure_path: Path
    json_path: Path


def validation_figure(result: ValidationResult, *, title: str | None = None) -> Figure:
    """Twelve panels like the paper's Fig. 4: each state vs time, three models.

    Parameters
    ----------
    result : the validation run.
    title : figure title; default names the PRBS, seed, rule base and integrator.

    Returns
    -------
    matplotlib.figure.Figure
        Not registered with pyplot: save it with ``fig.savefig`` or show it in a notebook.
    """
    if title is None:
        title = (f"PRBS validation: w_eq (1 +- {result.amplitude:g}), seed {result.seed}, "
                 f"rule base '{result.rule_base}' (r = {len(result.rule_centres)}), "
                 f"MuJoCo {result.integrator}")
    from quadformation.plots import validation_figure as figure

    return figure(result.t, result.x_nonlinear, result.x_ts, result.x_mujoco, title=title,
                  agreement=result.agreement)


def validation_document(result: ValidationResult) -> dict:
    """The JSON report of a validation run (every number finite or null)."""
    return {
        "description": "T-S model (Eq. 11) and MuJoCo against the corrected Eq. (2) under "
                       "the same per-rotor PRBS rotor speeds (Eq. 16), from level hover",
        "horizon_s": result.horizon_s, "dt_s": result.dt, "seed": result.seed,
        "amplitude": result.amplitude, "bit_time_s": result.bit_time,
        "rule_base": result.rule_base, "n_rules": len(result.rule_centres),
        "mujoco_integrator": result.integrator,
        "nrmse_definition": "RMSE(model - nonlinear) / (max - min of nonlinear); null if "
                            "the nonlinear signal is flat",
        "states": {a.name: asdict(a) for a in result.agreement},
        "verdict": "fail" if within_bounds(result) else "pass",
        "verdict_rule": "pass when every check with gates = true holds its bound "
                        "(validation.ACCEPT_*); the exit code of quadformation validate",
        "checks": [asdict(c) for c in checks(result)],
        "pdc_lmi": result.stability.as_dict(),
        "lqr_closed_loop_max_real_eig": [float(v) for v in result.lqr_max_real_eig],
        "rule_centres_deg": np.rad2deg(result.rule_centres).tolist(),
    }


def write_report(result: ValidationResult, out_dir: str | Path) -> ValidationFiles:
    """Write ``validation.png`` and ``validation.json`` into ``out_dir`` (created).

    Raises
    ------
    OutputError
        ``out_dir`` cannot be created or written.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fig = validation_figure(result)
        figure_path = write_atomic(out_dir / FIGURE_NAME,
                                    lambda p: fig.savefig(p, dpi=110, format="png"))
        text = json.dumps(validation_document(result), indent=2, allow_nan=False)
        json_path = write_atomic(out_dir / JSON_NAME,
                                  lambda p: p.write_text(text, encoding="utf-8"))
    except OSError as exc:
        raise OutputError(f"--out {out_dir}: cannot write the validation report ({exc}); "
                          "choose a writable folder") from None
    return ValidationFiles(figure_path=figure_path, json_path=json_path)


def _fmt(v: float | None) -> str:
    return "   -    " if v is None or not math.isfinite(v) else f"{v:8.2e}"


#: How a verdict reads in the terminal table's cells (short) and lines.
_MARK = {"pass": "ok", "fail": "FAIL", "expected": "expected*", "info": "-"}


def verdict_lines(result: ValidationResult) -> list[str]:
    """The verdicts in words: the exit code's verdict first, then one line per check that
    is not a plain pass (expected, failed, or a design check), with its bound, its reason
    and the docs section that explains it."""
    cs = checks(result)
    gated = [c for c in cs if c.gates]
    bad = [c for c in gated if c.verdict == "fail"]
    lines = [f"Verdict: {'FAIL' if bad else 'PASS'}: {len(gated) - len(bad)} of {len(gated)} "
             "acceptance bounds hold (validation.ACCEPT_*; they set the exit code)"]
    shown = [c for c in cs if not (c.verdict == "info" or c.verdict == "pass"
                                   and c.name.endswith("NRMSE"))]
    said = set()
    for c in shown:
        key = (c.verdict, c.reason)
        if key in said:  # T-S z and z_dot share one explanation: say it once
            continue
        said.add(key)
        values = ", ".join(f"{d.name} {_num(d.value)}"
                           + (f" {d.unit}" if d.unit and d.bound is None else "")
                           for d in shown if (d.verdict, d.reason) == key)
        bound = f" (bound {c.bound:g}{' ' + c.unit if c.unit else ''})" if c.bound is not None \
            else ""
        lines.append(f"  {values}{bound}: {c.verdict}" + (f": {c.reason}" if c.reason else "")
                     + (f" ({c.docs})" if c.docs else "") + ".")
    return lines


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def summary_table(result: ValidationResult) -> str:
    """The terminal summary: per-state agreement with each bound and verdict, then the
    verdicts in words (:func:`verdict_lines`): the LQR loops and the PDC LMI among them."""
    by = {c.name: c for c in checks(result)}

    def cell(which: str, name: str, v: float | None) -> str:
        c = by[f"{which} {name} NRMSE"]
        bound = f"{c.bound:g}" if c.bound is not None else "-"
        return f"{_fmt(v):>9s} {bound:>5s} {_MARK[c.verdict]:9s}"

    lines = [f"PRBS validation over {result.horizon_s:g} s (dt {result.dt:g} s, seed "
             f"{result.seed}, amplitude {result.amplitude:g}); errors against the corrected "
             "Eq. (2)",
             f"{'state':10s} {'unit':6s} {'range':>9s} | {'T-S nrmse':>9s} {'bound':>5s} "
             f"{'verdict':9s} {'T-S max':>9s} | {'MJ nrmse':>9s} {'bound':>5s} "
             f"{'verdict':9s} {'MJ max':>9s}"]
    for a in result.agreement:
        lines.append(f"{a.name:10s} {a.unit:6s} {a.range:9.2e} | "
                     f"{cell('T-S', a.name, a.nrmse_ts)} {a.max_abs_ts:9.2e} | "
                     f"{cell('MuJoCo', a.name, a.nrmse_mujoco)} {a.max_abs_mujoco:9.2e}")
    lines.append("(* expected: explained below; -: a rate, not bounded)")
    lines.append("LQR closed loop, max Re eig per rule: "
                 f"{', '.join(f'{v:.3f}' for v in result.lqr_max_real_eig)} 1/s")
    lines.append(f"PDC LMI: {result.stability.message}")
    return "\n".join(lines + verdict_lines(result))


def run_validate_cli(out: str | None) -> int:
    """``quadformation validate [--out DIR]``: run the validation, write and print the report.

    Returns 0 if the attitude and position agreement is within the documented bounds
    (:func:`quadformation.validation.within_bounds`), 1 otherwise (the table and files are
    written either way).
    """
    out_dir = Path(out if out is not None else DEFAULT_OUT_DIR)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"--out {out_dir}: exists and is not a folder; choose a folder")
    result = run_validation(progress=True)
    files = write_report(result, out_dir)
    print(summary_table(result))
    print(f"wrote {files.figure_path} and {files.json_path}")
    bad = within_bounds(result)
    for b in bad:
        print(f"out of bounds: {b}")
    return 1 if bad else 0
