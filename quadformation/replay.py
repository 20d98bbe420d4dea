"""An interactive 3-D replay of a run: a Rerun recording (``.rrd``) to turn around in the
Rerun viewer (``quadformation replay RUN_DIR``, then ``rerun RUN_DIR/<name>.rrd``).

It needs the optional extra ``replay`` (``pip install 'quadformation[replay]'``: rerun-sdk,
which also installs the ``rerun`` viewer). The recording is written from a
:class:`~quadformation.results.SimResult` (flown now or read back with ``SimResult.load``),
on one timeline, ``sim_time`` (s of simulated time), in the world frame (m, z up), by a
sequence of layers, each a function ``layer(rec, run)`` of a Rerun ``RecordingStream`` and
the :class:`ReplayRun`:

================================ ==========================================================
entity                           what
================================ ==========================================================
``world``                        z up (static)
``world/drones/<name>``          the drone's pose over time (Transform3D); ``/body`` a box
                                 of arm-length half-width in the drone's colour (static)
``world/trails/<name>``          its path over the last :data:`TRAIL_SECONDS`, over time
``world/paths/<name>``           its whole flown path (static)
``world/reference/leader``       the leader's reference position over time
``world/reference/path``         the leader's whole reference path (static)
``world/reference/waypoints``    the waypoints, labelled 1..K in the order flown (static)
``world/links/<a>-<b>``          the segment between two drones over time: the leader to
                                 each follower; with a ``[graph]`` other than the default
                                 complete one, each of the graph's edges instead, present
                                 while the graph links the pair, its opacity the link's
                                 strength (:mod:`quadformation.rendering.graph_view`: a link
                                 lost to the range or to dropped packets fades out)
``graph/lambda2``                 with such a graph, its algebraic connectivity (leader
                                 pinned; 0 while a follower is cut off) and
                                 ``graph/edges`` the pairs it links, over time
``errors/...``                   formation radius error per follower and worst, neighbour
                                 error, the leader's tracking error (m)
``attitude/<name>/tilt_deg``     each drone's tilt, deg
``inputs/<name>/u1`` .. ``u4``   each drone's commands (u1-u3 N, u4 N m)
================================ ==========================================================

New things to show (a formation graph's edges, obstacles) are new layers: pass
``layers=DEFAULT_LAYERS + (my_layer,)`` to :func:`write_replay`; obstacles are static
(``rec.log("world/obstacles/<name>", rr.Boxes3D(...), static=True)``).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadformation.errors import OutputError, QuadformationError
from quadformation.layout import DRONE_COLOURS, PHI, POS, THETA

#: The one timeline, s of simulated time.
TIMELINE = "sim_time"
#: A trail shows the drone's last this many seconds; trails update at TRAIL_HZ.
TRAIL_SECONDS = 5.0
TRAIL_HZ = 10.0
#: Links (segments between drones) update at this rate, Hz: enough to watch, a fraction
#: of the 250 Hz log.
LINK_HZ = 30.0
#: Thickness of the drones' boxes, m (their half-width is the arm length).
BODY_HALF_HEIGHT_M = 0.03
#: The extra to install when rerun-sdk is missing.
EXTRA = "replay"


class ReplayError(QuadformationError):
    """A replay cannot be written: rerun-sdk missing, or no readable run."""


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise ReplayError(
            "the interactive replay needs rerun-sdk: pip install 'quadformation[replay]' "
            "(or pip install rerun-sdk)") from None
    return rr


@dataclass(frozen=True)
class ReplayRun:
    """What the layers draw, from a run's log.

    Attributes
    ----------
    t : (T,) s.  names : (N,) drone names, leader first.  colours : (N, 4) uint8 RGBA.
    pos : (T, N, 3) m, world frame.  quat_xyzw : (T, N, 4) Rerun's quaternion order.
    state : (T, N, 12) paper states.  u : (T, N, 4) commands (u1-u3 N, u4 N m).
    leader_ref : (T, 3) m, the leader's reference position.
    waypoints : (K, 3) m, or None (a path without waypoints).
    radius, neighbour_distance : m, R and d of the formation.
    arm_length : m.  title : the scenario's name and description.
    graph : the communication graph's edges and their strengths at every row
        (:class:`~quadformation.rendering.graph_view.GraphView`), or None (the default
        complete graph without ``[links]``).
    """

    t: np.ndarray
    names: tuple[str, ...]
    colours: np.ndarray
    pos: np.ndarray
    quat_xyzw: np.ndarray
    state: np.ndarray
    u: np.ndarray
    leader_ref: np.ndarray
    waypoints: np.ndarray | None
    radius: float
    neighbour_distance: float
    arm_length: float
    title: str
    graph: object | None = None

    @property
    def n_drones(self) -> int:
        return len(self.names)

    def rows_at(self, hz: float) -> np.ndarray:
        """Log rows about ``hz`` apart, the last one included."""
        dt = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 1.0
        step = max(1, int(round(1.0 / (hz * dt))))
        rows = np.arange(0, len(self.t), step)
        return rows if rows[-1] == len(self.t) - 1 else np.append(rows, len(self.t) - 1)


def replay_run(res) -> ReplayRun:
    """The :class:`ReplayRun` of a :class:`~quadformation.results.SimResult`."""
    sc = res.scenario
    n = res.qpos.shape[1]
    names = tuple(res.drone_names) or ("leader",) + tuple(f"follower{i}" for i in range(1, n))
    colours = np.round(255 * np.array([DRONE_COLOURS[i % len(DRONE_COLOURS)]
                                       for i in range(n)])).astype(np.uint8)
    try:
        waypoints = np.asarray(sc.leader_path().waypoints, dtype=float)
    except AttributeError:  # a sine path has none
        waypoints = None
    qpos = np.asarray(res.qpos, dtype=float)
    from quadformation.rendering.graph_view import graph_view

    return ReplayRun(t=np.asarray(res.t, float), names=names, colours=colours,
                     pos=qpos[..., :3],
                     # MuJoCo's free joint is (w, x, y, z) (quadformation.frames); Rerun's
                     # quaternion is (x, y, z, w)
                     quat_xyzw=qpos[..., [4, 5, 6, 3]],
                     state=np.asarray(res.state, float), u=np.asarray(res.u, float),
                     leader_ref=np.asarray(res.leader_reference[:, POS], float),
                     waypoints=waypoints, radius=float(sc.formation.radius),
                     neighbour_distance=float(sc.d), arm_length=float(sc.quadrotor.arm_length),
                     title=f"{sc.name}: {sc.description}",
                     graph=graph_view(sc, np.asarray(res.state)))


def _times(rr, t: np.ndarray):
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t, float))]


def drones_layer(rec, run: ReplayRun) -> None:
    """Each drone's pose over time and a box in its colour."""
    rr = _rerun()
    for i, name in enumerate(run.names):
        path = f"world/drones/{name}"
        rec.send_columns(path, indexes=_times(rr, run.t),
                         columns=rr.Transform3D.columns(translation=run.pos[:, i],
                                                        quaternion=run.quat_xyzw[:, i]))
        half = [run.arm_length, run.arm_length, BODY_HALF_HEIGHT_M]
        rec.log(f"{path}/body", rr.Boxes3D(half_sizes=[half], colors=[run.colours[i]],
                                           labels=[name]), static=True)


def trails_layer(rec, run: ReplayRun) -> None:
    """Each drone's last :data:`TRAIL_SECONDS` over time, and its whole path (static)."""
    rr = _rerun()
    rows = run.rows_at(TRAIL_HZ)
    for i, name in enumerate(run.names):
        strips = []
        for k in rows:
            lo = int(np.searchsorted(run.t, run.t[k] - TRAIL_SECONDS))
            keep = np.unique(np.append(np.linspace(lo, k, min(k - lo + 1, 100)).astype(int), k))
            strips.append(run.pos[keep, i])
        rec.send_columns(f"world/trails/{name}", indexes=_times(rr, run.t[rows]),
                         columns=rr.LineStrips3D.columns(strips=strips))
        rec.log(f"world/trails/{name}", rr.LineStrips3D.from_fields(
            colors=[run.colours[i]], radii=[0.015]), static=True)
        rec.log(f"world/paths/{name}", rr.LineStrips3D(
            [run.pos[run.rows_at(50.0), i]], colors=[run.colours[i] // 2 + 64],
            radii=[0.005]), static=True)


def reference_layer(rec, run: ReplayRun) -> None:
    """The leader's reference over time, its whole path and the waypoints (static)."""
    rr = _rerun()
    rows = run.rows_at(LINK_HZ)
    rec.send_columns("world/reference/leader", indexes=_times(rr, run.t[rows]),
                     columns=rr.Points3D.columns(positions=run.leader_ref[rows]))
    rec.log("world/reference/leader", rr.Points3D.from_fields(colors=[[40, 40, 40]],
                                                              radii=[0.04]), static=True)
    rec.log("world/reference/path", rr.LineStrips3D([run.leader_ref[run.rows_at(50.0)]],
                                                    colors=[[90, 90, 90]], radii=[0.004]),
            static=True)
    if run.waypoints is not None and len(run.waypoints):
        rec.log("world/reference/waypoints", rr.Points3D(
            run.waypoints, colors=[[140, 26, 26]], radii=[0.05],
            labels=[str(k + 1) for k in range(len(run.waypoints))]), static=True)


#: A link's colour in the replay, RGB; its opacity falls to EDGE_FADED_FRACTION of full as
#: its strength goes to 0 (as in the video).
LINK_RGB = (120, 120, 120)
EDGE_FADED_FRACTION = 0.12


def edges_layer(edges: Sequence[tuple[int, int]], *, root: str = "world/links",
                strength: np.ndarray | None = None) -> Callable[[object, ReplayRun], None]:
    """A layer of segments between drones over time, one entity per edge (a, b) of drone
    indices (leader 0): the leader-follower links, or a communication graph's edge list.

    ``strength`` : (T, E) in [0, 1] per log row and edge, or None (always drawn, opaque):
    an edge is drawn at the rows where it is > 0, its opacity rising with it, and cleared
    (an empty strip) where it is 0.
    """
    def layer(rec, run: ReplayRun) -> None:
        rr = _rerun()
        rows = run.rows_at(LINK_HZ)
        for e, (a, b) in enumerate(edges):
            seg = np.stack([run.pos[rows, a], run.pos[rows, b]], axis=1)  # (F, 2, 3)
            path = f"{root}/{run.names[a]}-{run.names[b]}"
            if strength is None:
                rec.send_columns(path, indexes=_times(rr, run.t[rows]),
                                 columns=rr.LineStrips3D.columns(strips=list(seg)))
                rec.log(path, rr.LineStrips3D.from_fields(colors=[LINK_RGB], radii=[0.006]),
                        static=True)
                continue
            s = np.asarray(strength[rows, e], float)
            on = s > 0
            alpha = np.round(255 * (EDGE_FADED_FRACTION + (1 - EDGE_FADED_FRACTION) * s[on]))
            colours = np.column_stack([np.tile(LINK_RGB, (int(on.sum()), 1)), alpha])
            # one strip at a row where the edge is drawn, none (cleared) where it is not;
            # the colour is per row, so none is logged static (static data would win)
            rec.send_columns(path, indexes=_times(rr, run.t[rows]),
                             columns=rr.LineStrips3D.columns(
                                 strips=list(seg[on]), colors=colours.astype(np.uint8)
                             ).partition(on.astype(np.int32)))
            rec.log(path, rr.LineStrips3D.from_fields(radii=[0.006]), static=True)
    return layer


def links_layer(rec, run: ReplayRun) -> None:
    """The leader's link to each follower, or a communication graph's edges (module
    docstring; :func:`edges_layer`)."""
    graph = run.graph
    if graph is None:
        edges_layer([(0, i) for i in range(1, run.n_drones)])(rec, run)
    else:
        edges_layer([tuple(map(int, p)) for p in graph.pairs],
                    strength=graph.strength)(rec, run)


def graph_layer(rec, run: ReplayRun) -> None:
    """A ``[graph]``'s lambda2 and edge count over time (none for the default graph)."""
    graph = run.graph
    if graph is None or not graph.shows_connectivity:
        return
    rr = _rerun()
    times = _times(rr, run.t)
    series = [("graph/lambda2", graph.connectivity)]
    if (graph.edges >= 0).all():  # counted (a formation small enough to draw)
        series.append(("graph/edges", graph.edges.astype(float)))
    for path, values in series:
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))
        rec.log(path, rr.SeriesLines(colors=[[0, 0, 0]], names=[path.rsplit("/", 1)[-1]]),
                static=True)


def errors_layer(rec, run: ReplayRun) -> None:
    """Formation and tracking errors over time, m (the HUD's and the metrics' definitions:
    | |p_i - p_0| - R | per follower, |nearest-follower distance - d|; computed here: the
    metrics module's import brings scipy.signal, 3 s, for its wind models)."""
    rr = _rerun()
    times = _times(rr, run.t)

    def series(path: str, values: np.ndarray, colour) -> None:
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))
        rec.log(path, rr.SeriesLines(colors=[colour], names=[path.rsplit("/", 1)[-1]]),
                static=True)

    series("errors/leader_tracking_m", np.linalg.norm(run.pos[:, 0] - run.leader_ref,
                                                      axis=-1), run.colours[0])
    if run.n_drones > 1:
        f = run.pos[:, 1:]
        radial = np.abs(np.linalg.norm(f - run.pos[:, :1], axis=-1) - run.radius)  # (T, N-1)
        for i in range(1, run.n_drones):
            series(f"errors/radius_m/{run.names[i]}", radial[:, i - 1], run.colours[i])
        series("errors/radius_m/worst", radial.max(axis=1), [0, 0, 0])
    if run.n_drones > 2:
        gaps = np.linalg.norm(f[:, :, None] - f[:, None, :], axis=-1)   # (T, N-1, N-1)
        gaps[:, np.arange(f.shape[1]), np.arange(f.shape[1])] = np.inf
        near = np.abs(gaps.min(axis=2) - run.neighbour_distance)
        series("errors/neighbour_m/worst", near.max(axis=1), [0, 0, 0])


def inputs_layer(rec, run: ReplayRun) -> None:
    """Each drone's commands u1..u4 and tilt over time."""
    rr = _rerun()
    times = _times(rr, run.t)
    tilt = np.degrees(np.arccos(np.clip(np.cos(run.state[..., PHI]) *
                                        np.cos(run.state[..., THETA]), -1.0, 1.0)))
    for i, name in enumerate(run.names):
        rec.send_columns(f"attitude/{name}/tilt_deg", indexes=times,
                         columns=rr.Scalars.columns(scalars=tilt[:, i]))
        for j in range(4):
            rec.send_columns(f"inputs/{name}/u{j + 1}", indexes=times,
                             columns=rr.Scalars.columns(scalars=run.u[:, i, j]))


DEFAULT_LAYERS: tuple[Callable[[object, ReplayRun], None], ...] = (
    drones_layer, trails_layer, reference_layer, links_layer, graph_layer, errors_layer,
    inputs_layer)


def write_replay(res, path: str | os.PathLike, *,
                 layers: Sequence[Callable[[object, ReplayRun], None]] = DEFAULT_LAYERS
                 ) -> Path:
    """Write the Rerun recording of a run to ``path`` (``.rrd``), atomically.

    Parameters
    ----------
    res : the run (``qf.simulate``'s result, or ``SimResult.load(run_dir)``).
    path : the file to write.
    layers : what to draw (:data:`DEFAULT_LAYERS`, module docstring).

    Raises
    ------
    ReplayError
        rerun-sdk is not installed.
    OutputError
        ``path`` cannot be written.
    """
    from quadformation.files import write_atomic

    rr = _rerun()
    run = replay_run(res)
    path = Path(path)

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream("quadformation", recording_id=uuid.uuid4())
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("title", rr.TextDocument(run.title), static=True)
        for layer in layers:
            layer(rec, run)
        rec.flush()
        rec.disconnect()

    try:
        return write_atomic(path, write)
    except OSError as exc:
        raise OutputError(f"--out {path}: cannot write the replay ({exc}); choose a "
                          "writable path") from None


def replay_saved_run(run_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """``quadformation replay RUN_DIR [--out FILE]``: the recording of a saved run, by
    default ``RUN_DIR/<scenario name>.rrd``."""
    from quadformation.results import SimResult

    _rerun()  # say what to install before reading anything
    run_dir = Path(run_dir)
    try:
        res = SimResult.load(run_dir)
    except QuadformationError as err:
        raise ReplayError(f"{err}; give the output folder of a run (`quadformation run ...` "
                          "writes trajectory.npz and scenario.toml into it)") from None
    target = Path(out) if out is not None else run_dir / f"{res.scenario.name}.rrd"
    return write_replay(res, target)


def add_parser(sub) -> None:
    """The ``replay`` command's parser, on the CLI's subparsers."""
    from quadformation import files

    rep = sub.add_parser("replay", help="write an interactive 3-D replay of a saved run (a "
                         "Rerun recording; needs the 'replay' extra)")
    rep.add_argument("run_dir", metavar="RUN_DIR", help="output folder of a run")
    rep.add_argument("--out", metavar="FILE", type=files.path_arg,
                     help="the .rrd to write (default RUN_DIR/<name>.rrd)")


def cmd_replay(args) -> int:
    """``quadformation replay RUN_DIR [--out FILE]``: write the recording, say how to open it."""
    import shlex

    path = replay_saved_run(args.run_dir, args.out)
    print(f"replay: {path}  (open it with `rerun {shlex.quote(str(path))}`; the viewer comes "
          "with rerun-sdk)")
    return 0


#: The CLI's handlers of this module's commands.
COMMANDS = {"replay": cmd_replay}
