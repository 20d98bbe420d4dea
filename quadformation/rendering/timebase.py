"""The video's time base: frame times, the log row shown at each frame, and the zero-phase
smoothing and causal lag the cameras use along the frame axis."""

from __future__ import annotations

import math

import numpy as np

from quadformation.errors import RenderError


def frame_times(t_end: float, fps: float) -> np.ndarray:
    """Times of the video frames, s: ``k / fps`` for k = 0, 1, ... while ``<= t_end``.

    Parameters
    ----------
    t_end : float, s, last logged time (>= 0).
    fps : float, frames per second (> 0).

    Returns
    -------
    (F,) s, F = floor(t_end * fps + 1e-9 fps) + 1; the tolerance of 1e-9 s keeps a frame
    that lands on ``t_end`` up to rounding.
    """
    if not (math.isfinite(t_end) and t_end >= 0):
        raise RenderError(f"video end time must be finite and >= 0 s, got {t_end!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise RenderError(f"video fps must be finite and > 0, got {fps!r}")
    n = int(math.floor((t_end + 1e-9) * fps)) + 1
    k = np.arange(n + 1)
    t = k / fps
    return t[t <= t_end + 1e-9]


def nearest_samples(times: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Index of the logged sample nearest to each query time (ties go to the earlier one).

    Parameters
    ----------
    times : (T,) s, increasing.
    t_query : (F,) s.

    Returns
    -------
    (F,) int indices into ``times``.
    """
    times = np.asarray(times, dtype=float)
    t_query = np.asarray(t_query, dtype=float)
    if len(times) == 1:
        return np.zeros(len(t_query), dtype=int)
    right = np.clip(np.searchsorted(times, t_query), 1, len(times) - 1)
    left = right - 1
    take_left = (t_query - times[left]) <= (times[right] - t_query)
    return np.where(take_left, left, right)


def _smooth(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """Gaussian-weighted local-linear smoothing along axis 0 (zero phase, no lag).

    Each frame is replaced by the value at that frame of a straight line fitted, with
    Gaussian weights of standard deviation ``tau`` s, to the samples around it. Straight
    flight is reproduced exactly, up to the first and last frames; jitter faster than
    ~``tau`` is removed.

    Parameters
    ----------
    x : (F, ...) samples at ``fps``.
    fps : sample rate, 1/s.
    tau : float, s.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    sigma = tau * fps  # frames
    half = int(math.ceil(3 * sigma))
    if n < 2 or half < 1:
        return x.copy()
    j = np.arange(-half, half + 1, dtype=float)
    g = np.exp(-0.5 * (j / sigma) ** 2)
    flat = x.reshape(n, -1)

    def corr(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
        # sum_j kernel[j] a[k + j] with a = 0 outside [0, n): the weights vanish there.
        return np.convolve(a, kernel[::-1], mode="full")[half:half + n]

    ones = np.ones(n)
    s0, s1, s2 = corr(ones, g), corr(ones, g * j), corr(ones, g * j * j)
    det = s0 * s2 - s1 * s1
    out = np.empty_like(flat)
    for c in range(flat.shape[1]):
        t0, t1 = corr(flat[:, c], g), corr(flat[:, c], g * j)
        out[:, c] = (s2 * t0 - s1 * t1) / det
    return out.reshape(x.shape)


def _running_max(x: np.ndarray, half_window: int) -> np.ndarray:
    """Max of ``x`` over [k - half_window, k + half_window] for each k, (F,)."""
    if half_window < 1:
        return x.copy()
    padded = np.pad(x, half_window, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * half_window + 1).max(axis=1)


def _lag(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """Causal first-order lag along axis 0: y' = (x - y) / tau, exact for a piecewise
    constant input; starts at ``x[0]``. ``tau = 0`` returns ``x``."""
    x = np.asarray(x, dtype=float)
    if tau <= 0 or len(x) < 2:
        return x.copy()
    a = 1.0 - math.exp(-1.0 / (fps * tau))
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, len(x)):
        y[k] = y[k - 1] + a * (x[k] - y[k - 1])
    return y
