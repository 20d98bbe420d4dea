"""What a video says about its run beyond the drones' motion: :class:`Annotation`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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


def annotation_for(scenario, *, status: str = "", names=(), leader_ref=None,
                   wind=None) -> Annotation:
    """The :class:`Annotation` of a run of ``scenario`` (a ``scenario.Scenario``).

    Parameters
    ----------
    scenario : the run's resolved scenario (name, description, R, d, the leader's path).
    status : the run's status.
    names : drone names, leader first (default ``leader``, ``follower1``, ...).
    leader_ref : (T, 3) m, the leader's logged reference position, or None.
    wind : (T, N, 3) m/s, the logged wind, or None.
    """
    n = 1 + scenario.n_followers
    names = tuple(names) or tuple(["leader"] + [f"follower{i}" for i in range(1, n)])
    try:
        waypoints = np.asarray(scenario.leader_path().waypoints, dtype=float)
    except AttributeError:  # a sine path has none
        waypoints = None
    return Annotation(title=scenario.name, case=scenario.description, names=names,
                      radius=float(scenario.formation.radius),
                      neighbour_distance=float(scenario.d), status=status,
                      leader_ref=None if leader_ref is None else np.asarray(leader_ref, float),
                      waypoints=waypoints,
                      wind=None if wind is None else np.asarray(wind, dtype=float))
