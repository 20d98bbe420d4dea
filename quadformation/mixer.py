"""Paper Eq. (3): commands u = (u1, u2, u3, u4) <-> rotor speeds, with reported saturation.

Rotor layout ("+", fixed by Eq. 3; see docs/model.md): rotor 1 on +x, rotor 2 on -y,
rotor 3 on -x, rotor 4 on +y, each at the arm length l. Rotors 1 and 3 put +z reaction
torque on the body, rotors 2 and 4 -z::

    u1 = b (w1^2 + w2^2 + w3^2 + w4^2)      total thrust, N
    u2 = b (w4^2 - w2^2)                    roll force difference, N (torque l u2)
    u3 = b (w3^2 - w1^2)                    pitch force difference, N (torque l u3)
    u4 = d (w1^2 - w2^2 + w3^2 - w4^2)      yaw torque, N m

Rotor thrusts f_i = b w_i^2 (N) are what MuJoCo's actuators take.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.params import QuadrotorParams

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
        f = self.thrusts_unclipped(u)
        saturated = (f < 0.0) | (f > self.max_thrust)
        f = np.clip(f, 0.0, self.max_thrust)
        return MixResult(thrust=f, rotor_speed=np.sqrt(f / self.params.thrust_coeff),
                         saturated=saturated)


def rotor_speed_sum(rotor_speed: np.ndarray) -> np.ndarray:
    """Omega_r = w1 - w2 + w3 - w4 (..., ), rad/s, of the gyroscopic terms."""
    w = np.asarray(rotor_speed)
    return w[..., 0] - w[..., 1] + w[..., 2] - w[..., 3]
