"""Motors: the first-order rotor lag's coefficient and its closed-form step response."""

from __future__ import annotations

import math

import numpy as np


def motor_lag_coefficient(tau: float, dt: float) -> float:
    """alpha = 1 - exp(-dt / tau): omega_{k+1} = omega_k + alpha (omega_cmd - omega_k).

    The exact discretization of the first-order lag over a step dt with the command held;
    1.0 for tau = 0 (the loop should then skip the lag: omega + (cmd - omega) need not
    equal cmd to the last bit).
    """
    return 1.0 if tau == 0 else -math.expm1(-dt / tau)


def motor_step_response(t: np.ndarray, tau: float) -> np.ndarray:
    """Closed-form unit step response 1 - exp(-t / tau) of the rotor lag, (T,) for t (T,) s."""
    t = np.asarray(t, dtype=float)
    return -np.expm1(-t / tau) if tau > 0 else np.ones_like(t)
