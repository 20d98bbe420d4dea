"""Formation geometry: regular polygons around the leader (NumPy only, no MuJoCo or numba)."""

from __future__ import annotations

import numpy as np


def neighbour_distance(radius: float, n: int) -> float:
    """d = 2 R sin(pi / n), m: neighbours of a regular n-gon of circumradius R.

    A single follower has no neighbour; it gets d = 2 R (what two followers would have),
    which no pair ever uses.
    """
    return 2.0 * radius * np.sin(np.pi / max(n, 2))


def polygon_offsets(radius: float, n: int, *, phase: float = 0.0) -> np.ndarray:
    """(n, 3) m: a horizontal regular polygon of circumradius R around the leader."""
    a = phase + 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], axis=-1)


def line_offsets(spacing: float, n: int, *, behind: float = 0.0) -> np.ndarray:
    """(n, 3) m: a horizontal line abreast (along y) ``behind`` m behind the leader (along
    -x), followers ``spacing`` m apart: through the leader (behind = 0) at +s, -s, +2 s,
    -2 s, ... (its place left free), else centred on its track."""
    k = np.arange(n)
    if behind == 0.0:
        y = spacing * (k // 2 + 1) * np.where(k % 2 == 0, 1.0, -1.0)
    else:
        y = spacing * (k - 0.5 * (n - 1))
    return np.stack([np.full(n, -float(behind)), y, np.zeros(n)], axis=-1)


def v_offsets(spacing: float, n: int, *, angle: float = np.pi / 4) -> np.ndarray:
    """(n, 3) m: a horizontal V opening backwards from the leader, its arms ``angle`` rad
    from the -x axis, followers ``spacing`` m apart along them (the k-th on the left arm
    for odd k, the right for even)."""
    k = np.arange(n)
    along = spacing * (k // 2 + 1)
    side = np.where(k % 2 == 0, 1.0, -1.0)
    return np.stack([-along * np.cos(angle), side * along * np.sin(angle), np.zeros(n)],
                    axis=-1)
