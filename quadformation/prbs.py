"""Pseudo-random binary rotor inputs around hover (paper Eq. 16), seeded."""

from __future__ import annotations

import numpy as np

from quadformation.config.vehicle import QuadrotorParams


def prbs_rotor_speeds(params: QuadrotorParams, steps: int, *, dt: float, seed: int,
                      amplitude: float = 0.005, bit_time: float = 0.05) -> np.ndarray:
    """Per-rotor PRBS between w_eq (1 - amplitude) and w_eq (1 + amplitude).

    Parameters
    ----------
    params : QuadrotorParams (w_eq = sqrt(m g / 4 b)).
    steps : number of samples.
    dt : sample time, s.
    seed : seed of the generator; the same seed gives the same signals.
    amplitude : relative amplitude (Eq. 16: 0.005).
    bit_time : s, how long each random bit is held.

    Returns
    -------
    (steps, 4) rotor speeds, rad/s; each rotor has its own sequence.
    """
    rng = np.random.default_rng(seed)
    hold = max(1, int(round(bit_time / dt)))
    nbits = steps // hold + 1
    bits = rng.integers(0, 2, size=(nbits, 4)) * 2 - 1
    signal = np.repeat(bits, hold, axis=0)[:steps]
    return params.hover_rotor_speed * (1.0 + amplitude * signal)
