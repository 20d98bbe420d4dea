"""What a frame measures of the formation from the drones' positions alone: live radius and
neighbour errors, and the target polygon the inset map draws."""

from __future__ import annotations

import numpy as np

#: Height of the floor, m (the scene's floor plane is z = 0).
FLOOR_Z = 0.0


def formation_errors(pos: np.ndarray, radius: float,
                     neighbour_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Live formation errors at each instant, m.

    Parameters
    ----------
    pos : (F, N, 3) m, drone positions, leader first.
    radius : R, m.
    neighbour_distance : d, m.

    Returns
    -------
    radius_error : (F,) max over followers of | |p_i - p_0| - R |.
    neighbour_error : (F,) max over followers of |(distance to the nearest other follower)
        - d|; nan with fewer than two followers.
    """
    pos = np.asarray(pos, dtype=float)
    f = pos[:, 1:]
    n_f = f.shape[1]
    if n_f == 0:
        nan = np.full(len(pos), np.nan)
        return nan, nan.copy()
    r0 = np.linalg.norm(f - pos[:, :1], axis=-1)
    radius_error = np.abs(r0 - radius).max(axis=1)
    if n_f < 2:
        return radius_error, np.full(len(pos), np.nan)
    dist = np.linalg.norm(f[:, :, None] - f[:, None], axis=-1)
    dist[:, np.arange(n_f), np.arange(n_f)] = np.inf
    neighbour_error = np.abs(dist.min(axis=2) - neighbour_distance).max(axis=1)
    return radius_error, neighbour_error


def target_polygon(pos: np.ndarray, radius: float) -> np.ndarray:
    """Vertices of the regular polygon of radius R around the leader that best fits the
    followers' bearings (the shape the potential fields aim for; its rotation is free).

    Parameters
    ----------
    pos : (N, 3) m, drone positions at one instant, leader first.
    radius : R, m.

    Returns
    -------
    (N - 1, 3) m, in the leader's horizontal plane, in the followers' bearing order; the
    phase is the circular mean of each follower's bearing minus its vertex's angle.
    """
    pos = np.asarray(pos, dtype=float)
    rel = pos[1:, :2] - pos[0, :2]
    n = len(rel)
    if n == 0:
        return np.zeros((0, 3))
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(bearing, kind="stable")
    step = 2 * np.pi * np.arange(n) / n
    phase = float(np.angle(np.exp(1j * (bearing[order] - step)).sum()))
    angles = phase + step
    out = np.empty((n, 3))
    out[:, 0] = pos[0, 0] + radius * np.cos(angles)
    out[:, 1] = pos[0, 1] + radius * np.sin(angles)
    out[:, 2] = pos[0, 2]
    return out


def plane_heights(pos: np.ndarray) -> np.ndarray:
    """Each follower's height above the leader's horizontal plane, m (negative: below it).

    The paper's formation keeps every follower in the leader's plane; a steady vertical
    force (a heavier plant, drag on tilted bodies) settles the followers off it.

    Parameters
    ----------
    pos : (F, N, 3) m, drone positions, leader first.

    Returns
    -------
    (F, N - 1) m, ``z_i - z_0``.
    """
    pos = np.asarray(pos, dtype=float)
    return pos[:, 1:, 2] - pos[:, :1, 2]
