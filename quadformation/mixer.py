"""Paper Eq. (3): commands u = (u1, u2, u3, u4) <-> rotor speeds, with reported saturation.

Rotor layout ("+", fixed by Eq. 3; see docs/model.md): rotor 1 on +x, rotor 2 on -y,
rotor 3 on -x, rotor 4 on +y, each at the arm length l. Rotors 1 and 3 put +z reaction
torque on the body, rotors 2 and 4 -z::

    u1 = b (w1^2 + w2^2 + w3^2 + w4^2)      total thrust, N
    u2 = b (w4^2 - w2^2)                    roll force difference, N (torque l u2)
    u3 = b (w3^2 - w1^2)                    pitch force difference, N (torque l u3)
    u4 = d (w1^2 - w2^2 + w3^2 - w4^2)      yaw torque, N m

Rotor thrusts f_i = b w_i^2 (N) are what MuJoCo's actuators take. The inverse with its
saturation is written once, per drone (:func:`mix_of`); :meth:`Mixer.mix` runs it over a batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel
from quadformation.config.vehicle import QuadrotorParams

#: Rotor positions in the body frame, as unit directions (times the arm length).
ROTOR_DIRECTIONS = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0],
                             [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Sign of each rotor's yaw reaction torque on the body (+1: +z).
ROTOR_YAW_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class MixResult:
    """Rotor commands for a batch of drones.

    Attributes
    ----------
    thrust : (N, 4) N, per-rotor thrust after saturation, rotor order 1..4.
    rotor_speed : (N, 4) rad/s, sqrt(thrust / b).
    saturated : (N, 4) bool, True where the request was outside [0, b w_max^2].
    """

    thrust: np.ndarray
    rotor_speed: np.ndarray
    saturated: np.ndarray


class MixerParams(NamedTuple):
    """Constants of the inverse mixer (compiled as a typed tuple)."""

    input_to_thrust: np.ndarray  #: (4, 4): rotor thrusts f = input_to_thrust @ u
    max_thrust: float  #: N, b w_max^2 per rotor
    thrust_coeff: float  #: b, N s^2/rad^2


@kernel
def mix_of(u, p, thrust, rotor_speed, saturated):
    """Rotor thrusts (4,) N, speeds (4,) rad/s and saturation flags (4,) of one drone's
    commands u (4,): the exact inverse of Eq. (3), each thrust clipped to [0, b w_max^2]
    and the clipping reported (never silent)."""
    for m in range(4):
        f = 0.0
        for a in range(4):
            f += p.input_to_thrust[m, a] * u[a]
        saturated[m] = f < 0.0 or f > p.max_thrust
        if f < 0.0:
            f = 0.0
        elif f > p.max_thrust:
            f = p.max_thrust
        thrust[m] = f
        rotor_speed[m] = math.sqrt(f / p.thrust_coeff)


@kernel
def _mix_rows(u, p, thrust, rotor_speed, saturated):
    for i in range(u.shape[0]):
        mix_of(u[i], p, thrust[i], rotor_speed[i], saturated[i])


class Mixer:
    """Forward and inverse Eq. (3) for one parameter set; matrices built once.

    Parameters
    ----------
    params : QuadrotorParams
    """

    def __init__(self, params: QuadrotorParams):
        self.params = params
        k = params.yaw_torque_per_thrust
        #: u = thrust_to_input @ f, f the (4,) rotor thrusts in N.
        self.thrust_to_input = np.array([
            [1.0, 1.0, 1.0, 1.0],
            [0.0, -1.0, 0.0, 1.0],
            [-1.0, 0.0, 1.0, 0.0],
            [k, -k, k, -k],
        ])
        self.input_to_thrust = np.linalg.inv(self.thrust_to_input)
        self.max_thrust = params.max_rotor_thrust
        #: the constants of :func:`mix_of`
        self.constants = MixerParams(input_to_thrust=np.ascontiguousarray(self.input_to_thrust),
                                     max_thrust=float(self.max_thrust),
                                     thrust_coeff=float(params.thrust_coeff))

    def inputs(self, thrust: np.ndarray) -> np.ndarray:
        """u (..., 4) from rotor thrusts (..., 4), N."""
        return np.asarray(thrust) @ self.thrust_to_input.T

    def inputs_from_speeds(self, rotor_speed: np.ndarray) -> np.ndarray:
        """u (..., 4) from rotor speeds (..., 4), rad/s (Eq. 3 as printed)."""
        return self.inputs(self.params.thrust_coeff * np.asarray(rotor_speed) ** 2)

    def thrusts_unclipped(self, u: np.ndarray) -> np.ndarray:
        """Rotor thrusts (..., 4), N, that realise u exactly (may be negative or too large)."""
        return np.asarray(u) @ self.input_to_thrust.T

    def mix(self, u: np.ndarray) -> MixResult:
        """Rotor thrusts for commands u (N, 4), saturated to [0, b w_max^2] and reported."""
        u = np.ascontiguousarray(np.atleast_2d(u), dtype=float)
        f, w = np.empty_like(u), np.empty_like(u)
        sat = np.empty(u.shape, dtype=bool)
        _mix_rows(u, self.constants, f, w, sat)
        return MixResult(thrust=f, rotor_speed=w, saturated=sat)


def rotor_speed_sum(rotor_speed: np.ndarray) -> np.ndarray:
    """Omega_r = w1 - w2 + w3 - w4 (..., ), rad/s, of the gyroscopic terms."""
    w = np.asarray(rotor_speed)
    return w[..., 0] - w[..., 1] + w[..., 2] - w[..., 3]
