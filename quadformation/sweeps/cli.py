"""Command line of sweeps: ``quadformation sweep SWEEP.toml`` and ``quadformation sweep-plot DIR``.

Imports nothing heavy at import time: :mod:`quadformation.cli` registers these parsers for
every command.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

from quadformation.errors import QuadformationError
from quadformation.files import path_arg
from quadformation.resources import names_for_help
from quadformation.signals import EXIT_INTERRUPTED

EXIT_OK, EXIT_INPUT = 0, 2
#: ``--figure-format`` choices of ``run``, ``sweep`` and ``sweep-plot`` (kept equal to
#: ``plots.FIGURE_FORMATS``, which imports matplotlib; the CLI imports nothing heavy).
FIGURE_FORMATS = ("png", "svg", "pdf")


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def add_parsers(sub) -> None:
    """Add ``sweep`` and ``sweep-plot`` to the CLI's subparsers."""
    sw = sub.add_parser("sweep", help="fly a sweep of many samples (local cores or Dask); "
                        "write a results table, summary and figures")
    sw.add_argument("sweep", nargs="?", help="a sweep TOML file, or a bundled study "
                    f"({names_for_help('sweeps')})")
    sw.add_argument("--out", metavar="DIR", type=path_arg,
                    help="results folder (default renders/sweeps/<name>/)")
    sw.add_argument("--workers", type=_positive_int, metavar="N",
                    help="local worker processes (default: every core)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask scheduler at "
                       "ADDRESS, e.g. tcp://127.0.0.1:8786 (needs quadformation[dask])")
    where.add_argument("--dask-local", type=_positive_int, metavar="N",
                       help="run on a new Dask LocalCluster of N worker processes")
    sw.add_argument("--batch", type=_positive_int, metavar="K",
                    help="samples flown as worlds of one MuJoCo model (default: the file's "
                         "`batch`, \"auto\"; 1 flies each sample alone, with contacts on)")
    sw.add_argument("--resume", action="store_true", help="continue a sweep in DIR: samples "
                    "already done are not flown again")
    sw.add_argument("--keep-logs", nargs="?", const="all", metavar="IDS",
                    help="keep each sample's trajectory.npz in DIR/logs (or only those of a "
                    "comma list of sample ids)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--replot", action="store_true", help="rewrite summary and figures of DIR "
                    "from its table; fly nothing")
    pl = sub.add_parser("sweep-plot", help="rewrite a sweep folder's summary.md and figures "
                        "from its results; fly nothing")
    pl.add_argument("dir", help="the results folder of a sweep")
    for parser in (sw, pl):
        parser.add_argument("--figure-format", choices=FIGURE_FORMATS, default="png",
                            help="file format of the sweep's figures (default png)")


def _default_out(spec) -> Path:
    return Path("renders") / "sweeps" / spec.name


def cmd_sweep(args) -> int:
    from quadformation import sweeps as sweep

    if args.sweep is None and args.replot and args.out and args.keep_logs is None:
        return _replot(Path(args.out), args.figure_format)  # the folder holds its sweep.toml
    if args.sweep is None:
        # `sweep --keep-logs FILE`: the flag's optional IDS took the sweep file
        if args.keep_logs is not None and not re.fullmatch(r"all|[0-9,\s]*", args.keep_logs):
            args.sweep, args.keep_logs = args.keep_logs, "all"
        else:
            raise QuadformationError("quadformation sweep: the sweep is missing: a sweep TOML "
                                     "file or a bundled study "
                                     f"({names_for_help('sweeps')})")
    spec = sweep.load_sweep(args.sweep)
    if args.batch is not None:
        spec = dataclasses.replace(spec, batch=args.batch)
    out = Path(args.out) if args.out else _default_out(spec)
    if args.replot:
        return _replot(out, args.figure_format)
    if args.workers and (args.scheduler or args.dask_local):
        raise QuadformationError("--workers is for the local pool; with Dask the cluster's "
                                 "workers run the samples (--dask-local N sets their number)")
    keep = sweep.keep_log_ids(args.keep_logs, spec.n_samples)
    fixed = sweep.fixed_overrides(spec)
    if args.scheduler or args.dask_local:
        def factory():
            return sweep.dask_executor(address=args.scheduler, local_workers=args.dask_local,
                                       base=spec.base, overrides=fixed, batch=spec.batch)
    else:
        def factory():
            return sweep.local_executor(args.workers, base=spec.base, overrides=fixed)
    if args.resume and not (out / "sweep.toml").is_file():  # a misspelt --out re-flies all
        print(f"note: --resume: {out} holds no sweep yet; every sample is flown",
              file=sys.stderr)
    outcome = sweep.run_sweep(spec, out, factory, resume=args.resume, keep_logs=keep,
                              progress=not args.no_progress, figure_format=args.figure_format)
    n_new = outcome.n_done - outcome.n_skipped
    flown = ("none left to fly" if outcome.n_skipped == outcome.n_samples else
             f"{n_new} flown now on {outcome.executor}")
    print(f"sweep {spec.name}: {outcome.n_done} of {outcome.n_samples} samples done "
          f"({flown}" + (f", {outcome.n_skipped} from before" if outcome.n_skipped else "")
          + "), " f"{outcome.n_failed} not completed")
    print(f"results in {outcome.out_dir}/: "
          + ", ".join(Path(p).name for p in outcome.files.values()))
    if outcome.errors:
        sid, msg = outcome.errors[0]
        print(f"warning: {len(outcome.errors)} sample{'s' * (len(outcome.errors) != 1)} "
              f"could not be flown (status error; see the message column of results.csv and "
              f"summary.md), e.g. sample {sid}: {msg}", file=sys.stderr)
    for sid, msg in outcome.lost[:5]:
        print(f"warning: sample {sid} was lost with its worker ({msg})", file=sys.stderr)
    if outcome.lost:
        print(f"{len(outcome.lost)} samples lost to failed workers; fly them with --resume "
              f"--out {outcome.out_dir}", file=sys.stderr)
    if outcome.interrupted:
        print(f"interrupted: every finished sample is written; continue with --resume "
              f"--out {outcome.out_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _replot(out: Path, fmt: str = "png") -> int:
    from quadformation import sweeps as sweep

    files = sweep.replot(out, figure_format=fmt)
    print(f"re-plotted {out}/: " + ", ".join(Path(p).name for p in files.values()))
    return EXIT_OK


def cmd_sweep_plot(args) -> int:
    return _replot(Path(args.dir), args.figure_format)


#: Command name -> handler, merged into the CLI's table.
COMMANDS = {"sweep": cmd_sweep, "sweep-plot": cmd_sweep_plot}
