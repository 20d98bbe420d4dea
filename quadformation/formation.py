"""Leader-follower references (Eq. 25-29) and potential fields (Eq. 30-36): the names this
module has always had, now defined in :mod:`quadformation.formations` (the formation
strategies, one per module, behind the formation seam)."""

from __future__ import annotations

from quadformation.config.formation import FormationConfig  # noqa: F401
from quadformation.config.sections import MODES  # noqa: F401
from quadformation.formations.base import (CompiledFormation,  # noqa: F401
                                           complete_neighbours, leader_entries)
from quadformation.formations.references import FollowerReferences  # noqa: F401
from quadformation.formations.offsets import OffsetsParams  # noqa: F401
from quadformation.formations.potential import (PotentialParams,  # noqa: F401
                                                plane_gain_limit, position_gain_limit,
                                                potential_energy, potential_force_of,
                                                potential_forces)
from quadformation.geometry import neighbour_distance, polygon_offsets  # noqa: F401
