"""Command line: ``quadformation run | render | list | validate | keys | laws | formations |
sweep | sweep-plot``."""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from pathlib import Path

from quadformation import __version__, files, signals
from quadformation import replay as replay_cli
from quadformation.sweeps import cli as sweep_cli
from quadformation.errors import DivergenceError, QuadformationError
from quadformation.resources import names_for_help

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_DIVERGED = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_TERMINATED = signals.EXIT_INTERRUPTED, signals.EXIT_TERMINATED  # 130, 143


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadformation",
        description="Leader-follower quadrotor formations under T-S fuzzy PDC/LQR control, "
                    "simulated in MuJoCo (Saif et al.).")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a scenario; write logs, metrics, figures and video")
    run.add_argument("scenario", help="a scenario TOML file, or a bundled name ("
                     f"{names_for_help('scenarios')})")
    run.add_argument("--out", metavar="DIR", type=files.path_arg,
                     help="output folder (default renders/<name>/, and "
                     "renders/<name>--KEY=VALUE.../ with --set or --duration)")
    run.add_argument("--duration", type=float, metavar="S", help="simulated seconds (sets "
                     "sim.duration, and shortens sim.final_window to fit)")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="override a scenario key by its dotted path, "
                     "e.g. --set quadrotor.mass=0.5 (repeatable)")
    vid = run.add_mutually_exclusive_group()
    vid.add_argument("--video", metavar="PATH", type=files.path_arg, help="where to write the MP4 "
                     "(default <out>/<name>.mp4)")
    vid.add_argument("--no-video", action="store_true", help="skip rendering")
    run.add_argument("--no-progress", action="store_true", help="no progress bars")
    run.add_argument("--force", action="store_true", help="write into an output folder even "
                     "if it holds the results of a different scenario")
    run.add_argument("--figure-format", choices=sweep_cli.FIGURE_FORMATS, default="png",
                     help="file format of the run's figures (default png)")
    ren = sub.add_parser("render", help="re-render a saved run's video from its "
                         "trajectory.npz and scenario.toml, without flying it")
    ren.add_argument("run_dir", metavar="RUN_DIR", help="output folder of a run")
    ren.add_argument("--camera", help="composite, chase, tracking, overview or top "
                     "(default: the scenario's video.camera)")
    ren.add_argument("--out", metavar="PATH", type=files.path_arg, help="the MP4 to write (default "
                     "RUN_DIR/<name>.mp4, or RUN_DIR/<name>-<camera>.mp4 with --camera)")
    ren.add_argument("--no-progress", action="store_true", help="no progress bar")
    sub.add_parser("list", help="list the bundled scenarios")
    val = sub.add_parser("validate", help="T-S model vs nonlinear model vs MuJoCo under PRBS "
                         "inputs (paper Fig. 4)")
    val.add_argument("--out", metavar="DIR", type=files.path_arg,
                     help="output folder (default renders/validation/)")
    keys = sub.add_parser("keys", help="print every scenario key (or one table's) with its "
                          "default, unit and meaning")
    keys.add_argument("table", nargs="?", metavar="TABLE", help="only this table's keys, e.g. "
                      "sim, formation, wind or a law's table such as pid ('top' for name, "
                      "seed, ...)")
    keys.add_argument("--markdown", action="store_true", help="as the Markdown table of "
                      "scenarios/README.md")
    sub.add_parser("laws", help="list the control laws (built in and from installed plug-ins), "
                   "their packages and scenario tables; and plug-ins that failed to load")
    sub.add_parser("formations", help="list the formation strategies (formation.mode: built in "
                   "and from installed plug-ins), their packages and scenario tables; and "
                   "plug-ins that failed to load")
    sweep_cli.add_parsers(sub)
    replay_cli.add_parser(sub)
    return p


def _progress(args) -> bool:
    """Progress bars where a person watches: stderr is a terminal and no --no-progress (a
    log file or a CI job gets the summary alone)."""
    return not args.no_progress and sys.stderr.isatty()


def _seconds(s: float) -> str:
    """Wall seconds to one decimal, or to two significant digits under 0.1 s (a short
    flight's 0.016 s read '0.0 s' beside its real-time factor)."""
    return f"{s:.1f}" if s >= 0.1 or s == 0 else f"{s:.2g}"


def _summary(sc, metrics, written, video_path, video_info=None, total_wall_s=None) -> str:
    """The run's one-screen summary; ``total_wall_s``: s from the command's start to the
    summary (scenario, gains, compiled kernels, flight, outputs, video)."""
    m = metrics
    video_txt = (f"; video {video_info.frames} frames in {video_info.seconds_wall:.1f} s"
                 if video_info is not None else "")
    total_txt = (f"; {total_wall_s:.1f} s in all with set-up and outputs"
                 if total_wall_s is not None else "")
    lines = [
        f"scenario {sc.name}: {m.status}  ({m.sim_time_s:.1f} s simulated in "
        f"{_seconds(m.wall_time_s)} s, {m.realtime_factor:.1f}x real time{video_txt}{total_txt})",
        f"  leader final error        {m.leader_final_error_m * 100:8.2f} cm",
        f"  leader tracking RMSE      {m.leader_tracking_rmse_m * 100:8.2f} cm",
        f"  formation radius error    {m.formation_radius_error_m * 100:8.2f} cm   "
        f"(max |r_0i - R| over the last {m.final_window_s:g} s, R = {m.radius_m:g} m)",
        (f"  neighbour distance error  {m.neighbour_distance_error_m * 100:8.2f} cm   "
         f"(d = {m.neighbour_distance_m:.3f} m)" if m.n_followers > 1 else
         "  neighbour distance error       n/a   (one follower)"),
        *((f"  shape residual            {m.shape_residual_max_m * 100:8.2f} cm   (best "
           f"rigid fit onto the regular polygon, max over the last {m.final_window_s:g} s)",
           f"  neighbour spread          {m.neighbour_spread_m * 100:8.2f} cm   (max - min "
           "of neighbour distances)") if m.n_followers > 2 else ()),
        f"  min separation            {m.min_separation_m:8.3f} m",
        f"  max tilt                  {m.max_tilt_deg:8.2f} deg",
        f"  rotor saturation          {m.rotor_saturation_fraction * 100:8.3f} % of commands",
    ]
    out_dir = next(iter(written.files.values())).parent if written.files else None
    if out_dir is not None:
        lines.append(f"outputs in {out_dir}/: " + ", ".join(p.name for p in written.files.values()))
    if video_path is not None:
        lines.append(f"video: {video_path}")
    for note in written.notes.values():
        lines.append(f"note: {note}")
    for kind, err in written.errors.items():
        lines.append(f"warning: could not write {kind}: {err}")
    return "\n".join(lines)


#: Bytes per control update of the leader's table: its 12-state reference and thrust
#: feedforward (sim.flight_inputs).
LEADER_BYTES_PER_UPDATE = 12 * 8 + 8
#: Bytes per control update held in memory ahead of the loop, besides the disturbance
#: tables: the time t and the leader's table twice (sim's per-process cache of the table and
#: the flight's own copy).
HELD_BYTES_PER_UPDATE = 8 + 2 * LEADER_BYTES_PER_UPDATE
#: The same as files beside a streamed log (sim.INPUTS): the time and the table, once.
STREAMED_BYTES_PER_UPDATE = 8 + LEADER_BYTES_PER_UPDATE


def _streams_inputs(sc, streamed: bool) -> bool:
    from quadformation.scenario import control_updates
    from quadformation.sim import INPUT_CHUNK

    return streamed and control_updates(sc) > INPUT_CHUNK


def held_bytes(sc, *, streamed: bool = False) -> int:
    """Memory a flight of ``sc`` holds ahead of the loop, bytes: the disturbance tables, and
    the time and leader tables unless ``streamed`` and longer than ``sim.INPUT_CHUNK``
    updates (then they are files beside the streamed log, as the log itself is)."""
    from quadformation.scenario import control_updates, input_table_bytes

    inputs = 0 if _streams_inputs(sc, streamed) else control_updates(sc) * HELD_BYTES_PER_UPDATE
    return inputs + input_table_bytes(sc)


def mapped_bytes(sc) -> int:
    """Address space of a streamed flight's files, bytes: the log, and the time and leader
    tables when they are files too."""
    from quadformation.scenario import control_updates, log_bytes

    inputs = control_updates(sc) * STREAMED_BYTES_PER_UPDATE if _streams_inputs(sc, True) else 0
    return log_bytes(sc) + inputs


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:.1f} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:.0f} MiB"


def _out_of_memory(sc, exc: BaseException) -> str:
    """One line for a flight whose arrays cannot be allocated: what it needed, what to do."""
    detail = str(exc).strip() or type(exc).__name__
    return (f"{sc.source}: not enough memory for the flight of {sc.sim.duration:g} s at "
            f"{sc.sim.control_rate:g} Hz for {1 + sc.n_followers} drones: it holds "
            f"{_size(held_bytes(sc, streamed=True))} of tables in memory and maps "
            f"{_size(mapped_bytes(sc))} of files from disk (its log, streamed), and an "
            f"allocation failed ({detail}). Shorten --duration ([sim] duration), lower [sim] "
            "control_rate, or raise the memory limit (`ulimit -v`, the job's memory request)")


def _is_out_of_memory(exc: BaseException) -> bool:
    """MemoryError, or an mmap / allocation the system refused (ENOMEM)."""
    import errno

    return isinstance(exc, MemoryError) or (isinstance(exc, OSError)
                                            and exc.errno == errno.ENOMEM)


def cmd_run(args) -> int:
    from quadformation import outputs
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario, preflight_warnings
    from quadformation.results import STREAMED
    from quadformation.sim import Loop, simulate

    started = time.perf_counter()
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise QuadformationError(f"--duration must be a finite number > 0 s, got "
                                 f"{args.duration}")
    # --duration is applied before any check, and lands in the resolved scenario.toml
    sc = load_scenario(args.scenario, list(args.overrides), duration=args.duration)
    # --video PATH asks for a video even where the scenario turns it off
    video = (sc.output.video or args.video is not None) and not args.no_video
    # without --out or [output] dir, a folder per resolved scenario: renders/x, and
    # renders/x--control.law=lqr for `--set control.law=lqr` (outputs.default_run_dir)
    out_dir = (sc.output_dir(args.out) if args.out or sc.output.dir else
               outputs.default_run_dir(sc.name, args.overrides, duration=args.duration))
    video_path = Path(args.video) if args.video else out_dir / f"{sc.name}.mp4"
    if video and video_path.suffix.lower() != ".mp4":
        raise QuadformationError(f"--video {args.video}: the video is an H.264 MP4; give a "
                                 "path ending in .mp4")
    # Everything that can fail before the flight fails before it; a folder made for it
    # that stays empty (an error before the flight has written anything) is removed again.
    with files.removed_if_empty(out_dir, video_path.parent if video else out_dir):
        files.prepare_dir(out_dir)
        stale = outputs.check_overwrite(out_dir, sc, force=args.force)
        if video:
            from quadformation.render import check_gl

            files.prepare_dir(video_path.parent, flag="--video")
            check_gl()  # EGL missing: say so now, not after the flight
        progress = _progress(args)
        try:
            loop = Loop.build(sc)
            # notes and warnings only for a flight that will fly: a design that fails (e.g. the
            # pre-flight check) says its error alone
            if sc.sim.final_window >= sc.sim.duration:
                print(f"note: the final window ({sc.sim.final_window:g} s) is the whole "
                      f"{sc.sim.duration:g} s flight: its metrics (radius, neighbour and shape "
                      "errors) include the transient from the start", file=sys.stderr)
            for warning in preflight_warnings(sc):
                print(f"warning: {warning}", file=sys.stderr)
            # the log streams to disk as it is flown: a killed run keeps what it flew
            log_dir = out_dir / STREAMED
            res = simulate(sc, progress=progress, loop=loop, log_dir=log_dir)
        except (MemoryError, OSError) as exc:
            if not _is_out_of_memory(exc):
                raise
            raise QuadformationError(_out_of_memory(sc, exc)) from None
    try:
        metrics = compute_metrics(res)
    except MemoryError as exc:  # the metrics read the log piece by piece; the flight is on disk
        print(f"error: {sc.source}: the flight ({res.status}, {len(res.t)} control updates) is "
              f"kept in {log_dir}/ (SimResult.load reads it), but its metrics need more memory "
              f"than there is ({str(exc) or 'MemoryError'}); raise the memory limit or fly a "
              "shorter --duration", file=sys.stderr)
        return EXIT_ERROR
    written = outputs.write_run(res, metrics, out_dir, csv=sc.output.csv,
                                figures=sc.output.figures, figure_format=args.figure_format,
                                log_dir=log_dir)
    if "npz" in written.files:  # trajectory.npz holds it all now
        shutil.rmtree(log_dir, ignore_errors=True)
    video_info = None
    if video and len(res.t) > 1:
        try:
            video_info = outputs.write_video(res, loop.scene, video_path, progress=progress)
        except (QuadformationError, OSError) as exc:
            written.errors["video"] = str(exc)
            video_path = None
    else:
        if video:
            written.errors["video"] = "the run stopped before a second sample; nothing to render"
        video_path = None
    print(_summary(sc, metrics, written, video_path, video_info,
                   total_wall_s=time.perf_counter() - started))
    removed = outputs.remove_stale(stale, [*written.files.values(), video_path])
    if removed:
        print(f"note: removed the overwritten run's {', '.join(p.name for p in removed)}, "
              "which this run did not write again", file=sys.stderr)
    if res.status == "diverged":
        print(f"error: the simulation diverged: {res.message}", file=sys.stderr)
        return EXIT_DIVERGED
    if res.status == "interrupted":
        print(f"interrupted: {res.message}; partial results written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_ERROR if written.errors else EXIT_OK


def cmd_render(args) -> int:
    from quadformation.render import render_saved_run

    info = render_saved_run(args.run_dir, camera=args.camera, out=args.out,
                            progress=_progress(args))
    print(f"video: {info.path}  ({info.frames} frames, {info.width}x{info.height}, "
          f"{info.fps:g} fps, rendered in {info.seconds_wall:.1f} s)")
    return EXIT_OK


def _terminal_width() -> int:
    return max(60, min(shutil.get_terminal_size((100, 24)).columns, 120))


def cmd_list(_args) -> int:
    import textwrap

    from quadformation.resources import scenario_dir
    from quadformation.scenario import bundled_scenarios, load_scenario

    scenarios = [load_scenario(path) for path in bundled_scenarios()]
    width = max(len(sc.name) for sc in scenarios)
    indent = " " * (width + 2)
    for sc in scenarios:  # descriptions in one column, wrapped under themselves
        print(textwrap.fill(sc.description, _terminal_width(), initial_indent=indent,
                            subsequent_indent=indent).replace(indent, f"{sc.name:{width}s}  ", 1))
    print(f"\n(files in {scenario_dir()}/; fly one with `quadformation run NAME`)")
    return EXIT_OK


def cmd_validate(args) -> int:
    from quadformation.validation_report import run_validate_cli

    return run_validate_cli(args.out)


def cmd_keys(args) -> int:
    """Every scenario key (or one table's): a listing for the terminal, grouped by table, or
    the Markdown table of scenarios/README.md with --markdown."""
    import textwrap

    from quadformation.config.keys import describe_schema, key_rows

    rows = key_rows()
    if args.table:
        wanted = args.table.strip("[]")
        rows = [r for r in rows if r.key.startswith(wanted + ".") or r.key == wanted
                or (wanted == "top" and not r.table)]
        if not rows:
            tables = ", ".join(dict.fromkeys(r.key.split(".")[0] for r in key_rows()
                                             if r.table))
            raise QuadformationError(f"keys {args.table}: no scenario key in that table; the "
                                     f"tables are: top (name, seed, ...), {tables}")
    if args.markdown:
        print(describe_schema(rows))
        return EXIT_OK
    width = _terminal_width()
    table = None
    for r in rows:
        if r.table != table:
            table = r.table
            head = f"[{table}]" if table else "top level (above any table)"
            print(("\n" if r is not rows[0] else "") + head + r.owner)
        unit = f"  [{r.unit}]" if r.unit not in ("", "-") else ""
        print(f"  {r.key}" + (f" = {r.default}" if r.default else "") + unit)
        print(textwrap.fill(r.doc, width, initial_indent="      ", subsequent_indent="      "))
    return EXIT_OK


def cmd_laws(_args) -> int:
    from quadformation.config.registry import LAWS

    return _print_registered(LAWS)


def cmd_formations(_args) -> int:
    from quadformation.config.strategies import FORMATIONS

    return _print_registered(FORMATIONS)


def _print_registered(registry) -> int:
    """One line per registered law or strategy: name, package, tables, doc; the plug-ins
    that failed to load on stderr."""
    rows = [(item.name, item.package, ", ".join(f"[{t}]" for t in item.sections)
             or "no table of its own", item.doc) for item in registry.all().values()]
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    for row in rows:  # columns as wide as their longest entry (a plug-in's long name)
        print("  ".join(f"{v:{w}s}" for v, w in zip(row, widths)) + "  " + row[3])
    for name, why in registry.problems().items():
        print(f"warning: plug-in {name!r} is not available: {why}", file=sys.stderr)
    return EXIT_OK


def _import_mujoco() -> str | None:
    """Import MuJoCo once, up front: a broken OpenGL backend choice fails at import."""
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure gets the same advice
        gl = os.environ.get("MUJOCO_GL", "")
        return (f"MuJoCo failed to import with MUJOCO_GL={gl!r} ({type(exc).__name__}: {exc}). "
                "Unset MUJOCO_GL (quadformation then renders through EGL: `apt-get install "
                "libegl1 libegl-mesa0 libgl1-mesa-dri`) or install that backend's library "
                "(osmesa: `apt-get install libosmesa6`).")
    return None


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit code (docs/reliability.md). SIGTERM is handled like
    Ctrl-C (partial results kept) and exits 143 instead of 130."""
    args = _parser().parse_args(argv)
    with signals.sigterm_as_interrupt() as received:
        code = _dispatch(args)
    if code == EXIT_INTERRUPTED and received.terminated:
        return EXIT_TERMINATED
    return code


def _dispatch(args) -> int:
    problem = _import_mujoco()
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_INPUT
    handler = {"run": cmd_run, "render": cmd_render, "list": cmd_list, "validate": cmd_validate,
               "keys": cmd_keys, "laws": cmd_laws, "formations": cmd_formations,
               **sweep_cli.COMMANDS, **replay_cli.COMMANDS}[args.command]
    try:
        return handler(args)
    except DivergenceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except QuadformationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as exc:
        print(str(exc) or "interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED  # main() makes it EXIT_TERMINATED after a SIGTERM
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
