"""Sensors: the measurement-error table (bias drawn once, white noise per update)."""

from __future__ import annotations

import numpy as np

from quadformation.config.disturbances import SensorsSection
from quadformation.layout import NX


def sensor_noise_table(cfg: SensorsSection, T: int, n_drones: int, rng: np.random.Generator
                       ) -> np.ndarray:
    """Measurement error of every drone at every control update: bias + white noise.

    The measured state is ``true + table[k]``. The generator is split into two children
    (``rng.spawn(2)``: bias, noise), so switching noise on leaves the drawn biases unchanged.

    Parameters
    ----------
    cfg : the ``[sensors]`` section.
    T : number of control updates.  n_drones : N, leader first.
    rng : the "sensors" generator of :func:`feature_generators`; untouched when the
        section is at zero level.

    Returns
    -------
    (T, N, 12) float64 in the paper's state order and units (rad, rad/s, m, m/s);
    ``np.zeros`` at zero level.
    """
    out = np.zeros((T, n_drones, NX))
    if not cfg.active:
        return out
    bias_rng, noise_rng = rng.spawn(2)
    bias = np.broadcast_to(cfg.bias, (n_drones, NX)).copy()
    if cfg.bias_std.any():
        bias += bias_rng.standard_normal((n_drones, NX)) * cfg.bias_std
    out += bias
    if cfg.noise_std.any():
        out += noise_rng.standard_normal((T, n_drones, NX)) * cfg.noise_std
    return out
