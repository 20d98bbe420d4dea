"""The formation layer's parameters as a scenario derives them (:class:`FormationConfig`:
``[formation]`` with its computed defaults, the neighbour distance and the offsets); the
references they make are :mod:`quadformation.formation`'s."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.config.sections import MODES
from quadformation.errors import ParameterError


@dataclass(frozen=True)
class FormationConfig:
    """How followers make their references.

    Attributes
    ----------
    mode : "potential" (Eq. 30-36) or "offsets" (Eq. 27).
    radius : R, m, leader-follower distance.
    neighbour_distance : d, m, desired distance between adjacent followers.
    k_att : attraction gain (dimensionless: metres of reference shift per metre of
        radial error).
    k_rep : repulsion gain (dimensionless, as k_att).
    k_damp : s, D_a gain on the velocity difference to the leader (0 = off).
    offsets : (n, 3) m, follower offsets from the leader (offsets mode).
    """

    mode: str
    radius: float
    neighbour_distance: float
    k_att: float
    k_rep: float
    k_damp: float
    offsets: np.ndarray

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"formation.mode must be one of {MODES}, got {self.mode!r}")
        for name in ("radius", "neighbour_distance"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"formation.{name} must be > 0 m")
        for name in ("k_att", "k_rep", "k_damp"):
            if not getattr(self, name) >= 0:
                raise ParameterError(f"formation.{name} must be >= 0")
