"""Model mismatch: the drone MuJoCo flies, ``[quadrotor]`` times ``[plant]``."""

from __future__ import annotations

import dataclasses

from quadformation.config.disturbances import PlantSection
from quadformation.config.vehicle import QuadrotorParams
from quadformation.errors import ParameterError


def plant_params(quadrotor: QuadrotorParams, plant: PlantSection) -> QuadrotorParams:
    """The parameters the MuJoCo scene is built from: ``[quadrotor]`` times ``[plant]``.

    Parameters
    ----------
    quadrotor : the controller's model.
    plant : relative factors.

    Returns
    -------
    QuadrotorParams
        ``quadrotor`` itself when every factor is exactly 1.0; otherwise a new object
        (``dataclasses.replace``).

    Raises
    ------
    ParameterError
        when the scaled drone is not physical (e.g. too heavy to hover at
        ``max_rotor_speed``, or an inertia that breaks the triangle inequality).
    """
    if not plant.active:
        return quadrotor
    ix, iy, iz = (plant.inertia * a for a in plant.inertia_axes)
    q = quadrotor
    try:
        return dataclasses.replace(
            q, mass=q.mass * plant.mass, Ix=q.Ix * ix, Iy=q.Iy * iy, Iz=q.Iz * iz,
            thrust_coeff=q.thrust_coeff * plant.thrust_coeff,
            drag_coeff=q.drag_coeff * plant.drag_coeff,
            arm_length=q.arm_length * plant.arm_length,
            Kfax=q.Kfax * plant.friction, Kfay=q.Kfay * plant.friction,
            Kfaz=q.Kfaz * plant.friction, Kftx=q.Kftx * plant.friction,
            Kfty=q.Kfty * plant.friction, Kftz=q.Kftz * plant.friction)
    except ParameterError as exc:
        raise ParameterError(f"[plant] the scaled drone is not physical: {exc}") from None
