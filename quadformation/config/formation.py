"""The formation layer's parameters as a scenario derives them (:class:`FormationConfig`:
``[formation]`` with its computed defaults, the neighbour distance and the offsets); the
references they make are :mod:`quadformation.formation`'s."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.errors import ParameterError


@dataclass(frozen=True)
class FormationConfig:
    """How followers make their references.

    Attributes
    ----------
    mode : the strategy: "potential" (Eq. 30-36), "offsets" (Eq. 27) or another registered.
    radius : R, m, leader-follower distance.
    neighbour_distance : d, m, desired distance between adjacent followers.
    k_att : attraction gain (dimensionless: metres of reference shift per metre of
        radial error).
    k_rep : repulsion gain (dimensionless, as k_att).
    k_damp : s, D_a gain on the velocity difference to the leader (0 = off).
    offsets : (n, 3) m, follower offsets from the leader (offsets mode).
    plane_gain : m per m, vertical attraction to the leader's altitude plus the offset's
        vertical component (0 = off, the paper's law).
    """

    mode: str
    radius: float
    neighbour_distance: float
    k_att: float
    k_rep: float
    k_damp: float
    offsets: np.ndarray
    plane_gain: float = 0.0

    def __post_init__(self) -> None:
        from quadformation.config.strategies import formation_names

        if self.mode not in formation_names():
            raise ParameterError(f"formation.mode must be one of {formation_names()}, got "
                                 f"{self.mode!r}")
        for name in ("radius", "neighbour_distance"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"formation.{name} must be > 0 m")
        for name in ("k_att", "k_rep", "k_damp", "plane_gain"):
            if not getattr(self, name) >= 0:
                raise ParameterError(f"formation.{name} must be >= 0")
