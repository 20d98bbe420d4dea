"""What a video says about its run beyond the drones' motion: :class:`Annotation`, and the
run's status at each frame's time (:func:`status_at`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from quadformation.rendering.graph_view import GraphView, graph_view


@dataclass(frozen=True)
class Annotation:
    """What a video says about its run, beyond the drones' motion (HUD, legend, guides).

    Attributes
    ----------
    title : str, scenario name (HUD, first line).
    case : str, one line saying what the run is (the scenario's description).
    names : tuple of str, drone names, leader first (legend).
    radius : float, m, the formation radius R (target circle; nan: none drawn).
    neighbour_distance : float, m, d between adjacent followers (nan: not shown).
    status : str, the run's status (``completed``, ``diverged``, ``interrupted``).
    leader_ref : (T, 3) m, world frame, the leader's reference position at each logged
        time, or None (no path ahead).
    waypoints : (K, 3) m, world frame, waypoints of the leader's path, or None.
    wind : (T, N, 3) m/s, world frame, wind at each drone at each logged time, or None
        (the HUD then has no wind field).
    stop_time : float, s, when a run that did not complete stopped (nan: it completed, or
        the time is unknown; the stop is then placed at the last logged time).
    failed_drone : int, index of the drone that diverged (-1: none, or not known).
    reason : str, why it stopped, e.g. ``tilted beyond sim.max_tilt_deg``.
    graph : GraphView, the communication graph's edges at each logged time and its
        lambda2 (:func:`graph_view.graph_view`), or None: the leader-follower links as
        they are (the default complete graph without ``[links]``).
    target_slots : (T, N - 1, 3) m, world frame, the target shape's slots at each logged
        time (:func:`target_slots`), or None: the regular polygon of radius R, fitted to
        the followers' bearings, as the inset map draws it.
    """

    title: str = ""
    case: str = ""
    names: tuple[str, ...] = ()
    radius: float = math.nan
    neighbour_distance: float = math.nan
    status: str = ""
    leader_ref: np.ndarray | None = None
    waypoints: np.ndarray | None = None
    wind: np.ndarray | None = None
    stop_time: float = math.nan
    failed_drone: int = -1
    reason: str = ""
    graph: GraphView | None = None
    target_slots: np.ndarray | None = None


def target_slots(scenario, state: np.ndarray) -> np.ndarray | None:
    """(T, n, 3) m, world frame: the slots of the target shape a formation strategy declares
    (its ``Formation.target``, e.g. the offsets), about the leader at each logged time and
    turned about it to fit the followers best, with each follower matched to a slot as at
    the end of the flight: the shape the formation metrics measure the followers against
    (:func:`quadformation.formation_metrics.slot_fit`). None for a strategy that declares
    none (potential fields: the regular polygon of radius R). Rows with a non-finite state
    are nan.

    Parameters
    ----------
    scenario : the run's resolved scenario.  state : (T, N, 12) the logged true states.
    """
    declared = getattr(getattr(scenario, "strategy", None), "target", None)
    state = np.asarray(state, dtype=float)
    T, N = state.shape[:2]
    if declared is None or N < 2 or T < 1:
        return None
    from types import SimpleNamespace

    from quadformation.formation_metrics import slot_fit
    from quadformation.layout import POS

    finite = np.flatnonzero(np.isfinite(state[:, :, POS]).all(axis=(1, 2)))
    if not len(finite):
        return None
    end = int(finite[-1]) + 1  # matched as at the last finite sample (a diverged run's)
    target = np.asarray(declared(scenario), dtype=float).reshape(-1, 3)
    log = SimpleNamespace(state=state[:end], n_drones=N, t=np.zeros(end))  # slot_fit reads
    _, rows_of = slot_fit(log, target)
    _, slots, _ = rows_of(slice(0, end))  # (3, n, end) about the leader
    out = np.full((T, N - 1, 3), np.nan)
    out[:end] = slots.transpose(2, 1, 0) + state[:end, :1, POS]
    return out


#: What the simulation's stop message says (``sim._divergence_message``, the interrupt
#: message): optionally ``drone <i> (<name>)``, the reason, then ``at t = <s> s``.
_STOP = re.compile(r"^(?:drone (?P<drone>\d+) \((?P<name>[^)]*)\) )?(?P<why>.*?) at t = "
                   r"(?P<t>[-+0-9.eE]+) s")


def parse_stop(message: str) -> tuple[float, int, str]:
    """(stop time s, failed drone index or -1, reason) from a run's stop message; (nan, -1,
    "") when the message does not say (e.g. a completed run's empty message)."""
    m = _STOP.match(message or "")
    if m is None:
        return math.nan, -1, ""
    drone = int(m["drone"]) if m["drone"] is not None else -1
    return float(m["t"]), drone, m["why"].strip()


#: What the HUD says while the run is still under way at a frame's time.
FLYING = "flying"


def stopped_at(annotation: Annotation, t_end: float) -> float:
    """When the run stopped, s: its stop time, at most the last logged time ``t_end``
    (the log ends at or just before the stop); inf for a completed run."""
    if annotation.status in ("", "completed", FLYING):  # flying: a killed run's streamed log
        return math.inf
    if math.isfinite(annotation.stop_time):
        return min(annotation.stop_time, t_end)
    return t_end


def status_at(annotation: Annotation, t: float, t_end: float) -> tuple[str, str]:
    """The run's status at time ``t`` (s) of a log that ends at ``t_end``: (status, detail).

    ``flying`` until the moment the run stopped; then ``diverged at 2.60 s`` (detail: which
    drone and why, e.g. ``follower1 tilted beyond sim.max_tilt_deg``) or ``interrupted``;
    a completed run reads ``completed`` at its last frame. Without a status, ("", "").
    """
    if not annotation.status:
        return "", ""
    eps = 1e-9
    if annotation.status == "completed":
        return ("completed" if t >= t_end - eps else FLYING), ""
    if annotation.status == FLYING:  # the log of a killed run: it was flying to its end
        return FLYING, ""
    stop = stopped_at(annotation, t_end)
    if t < stop - eps:
        return FLYING, ""
    status = f"{annotation.status} at {stop:.2f} s"
    who = ""
    if 0 <= annotation.failed_drone < len(annotation.names):
        who = annotation.names[annotation.failed_drone]
    detail = " ".join(s for s in (who, annotation.reason) if s)
    return status, detail


def annotation_for(scenario, *, status: str = "", message: str = "", names=(),
                   leader_ref=None, wind=None, state=None) -> Annotation:
    """The :class:`Annotation` of a run of ``scenario`` (a ``scenario.Scenario``).

    Parameters
    ----------
    scenario : the run's resolved scenario (name, description, R, d, the leader's path).
    status : the run's status.
    message : the run's stop message (``SimResult.message``): when and why it stopped.
    names : drone names, leader first (default ``leader``, ``follower1``, ...).
    leader_ref : (T, 3) m, the leader's logged reference position, or None.
    wind : (T, N, 3) m/s, the logged wind, or None.
    state : (T, N, 12) the logged true states, to rebuild the communication graph from
        (:func:`graph_view.graph_view`); None draws the leader-follower links as they are.
    """

    n = 1 + scenario.n_followers
    names = tuple(names) or tuple(["leader"] + [f"follower{i}" for i in range(1, n)])
    try:
        waypoints = np.asarray(scenario.leader_path().waypoints, dtype=float)
    except AttributeError:  # a sine path has none
        waypoints = None
    stop_time, failed, reason = parse_stop(message) if status != "completed" else (
        math.nan, -1, "")
    return Annotation(title=scenario.name, case=scenario.description, names=names,
                      radius=float(scenario.formation.radius),
                      neighbour_distance=float(scenario.d), status=status,
                      leader_ref=None if leader_ref is None else np.asarray(leader_ref, float),
                      waypoints=waypoints,
                      wind=None if wind is None else np.asarray(wind, dtype=float),
                      stop_time=stop_time, failed_drone=failed, reason=reason,
                      graph=None if state is None else graph_view(scenario, state),
                      target_slots=None if state is None else target_slots(scenario, state))
