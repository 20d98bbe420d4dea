"""A turning polygon as a quadformation formation strategy: the declaration (light to
import).

``SPIN`` says what quadformation needs to know: the strategy's name (``formation.mode``),
its scenario table (:class:`SpinSection`, declared with :func:`quadformation.config.key`
like every section) and how to build it from a scenario. The kernel lives in
:mod:`.kernel` and is imported only when a flight builds the strategy.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadformation.config import Section, key
from quadformation.formations import Formation


@dataclass(frozen=True)
class SpinSection(Section):
    """``[spin]``: the polygon's turn rate and size."""

    table = "spin"

    omega: float = key(0.2, "rad/s", "turn rate of the polygon about the leader (positive: "
                       "counter-clockwise seen from above)", ge=-2.0, le=2.0)
    radius: float = key(1.5, "m", "distance of each slot from the leader", gt=0)


def _build(sc):
    from quadformation_spin.kernel import build

    return build(sc)


SPIN = Formation(name="spin", build=_build, sections={"spin": SpinSection},
                 doc="example plug-in: the followers' polygon turning about the leader")
