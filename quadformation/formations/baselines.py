"""The literature's formation baselines as the registry sees them: each strategy's scenario
table (a Section of :func:`~quadformation.config.fields.key` fields) and its
:class:`~quadformation.config.strategies.Formation` declaration, registered through the
entry-point group ``quadformation.formations`` as a plug-in's would be.

Light on purpose (the registry imports it whenever scenarios are read): each strategy's
kernel, its equation, source, theory and reference mapping are in its own module
(:mod:`.consensus`, :mod:`.distance`, :mod:`.bearing`, :mod:`.flocking`, :mod:`.virtual`),
imported by ``build``; docs/formations.md sets them side by side.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from quadformation.config.fields import Section, key
from quadformation.config.strategies import Formation


@dataclass(frozen=True)
class ConsensusGains(Section):
    """Gains of the displacement-based consensus (scenario section ``[consensus]``)."""

    table = "consensus"

    k_p: float = key(1.0, "-", "leader pinning gain k_p on p_i - delta_i - p_L (the "
                     "neighbours' terms weigh 1 together)", gt=0, le=100.0,
                     source="Ren & Beard 2008, ch. 4")
    k_v: float = key(1.0, "-", "velocity-consensus gain: 1 makes the velocity reference the "
                     "weighted mean of the neighbours' and the leader's velocities", gt=0,
                     le=100.0, source="Ren & Beard 2008, ch. 4")


@dataclass(frozen=True)
class DistanceGains(Section):
    """Gain of the distance-based gradient law (scenario section ``[distance]``)."""

    table = "distance"

    gain: float = key(2.0, "-", "m of position-reference shift per m of error along the "
                      "stiffest direction (the gradient divided by the largest eigenvalue of "
                      "the follower's block of the Hessian at the target)", gt=0,
                      le=10.0, source="Krick, Broucke & Francis 2009 (scale assumed)")
    relative: bool = key(True, "-", "weigh each edge's term by 1 / d_ij^2 (its error relative "
                         "to its length: short and long edges equally stiff) and the leader's "
                         "edge as all the follower edges together; false: the unweighted sum, "
                         "whose short edges (the leader's) are slow",
                         kind="bool", source="assumed (any positive edge weights keep the "
                         "theory)")


@dataclass(frozen=True)
class BearingGains(Section):
    """The bearing-based law's gain and scale anchor (scenario section ``[bearing]``)."""

    table = "bearing"

    gain: float = key(2.0, "-", "m of position-reference shift per m of bearing error "
                      "(the law divided by the sum of its weights)", gt=0, le=10.0,
                      source="Zhao & Zelazo 2016 (scale assumed)")
    anchor: int = key(1, "-", "the follower whose slot is the second known position (a "
                      "virtual leader: it holds its slot and fixes the scale); 0: none, the "
                      "scale is left free", kind="int", ge=0,
                      source="Zhao & Zelazo 2017: two leaders fix translation and scale")


@dataclass(frozen=True)
class FlockingGains(Section):
    """The alpha-lattice and its navigation (scenario section ``[flocking]``)."""

    table = "flocking"

    spacing: float = key(1.0, "-", "lattice distance d as a multiple of the formation's "
                         "radius R (the slots' mean distance from the leader): 1, the "
                         "leader's neighbours sit at R", gt=0, le=10.0,
                         source="assumed (so that the lattice compares with the polygon)")
    ratio: float = key(1.2, "-", "interaction range r / d (kappa)", gt=1.0, le=3.0,
                       source="Olfati-Saber 2006, Section VIII")
    epsilon: float = key(0.1, "1/m^2", "sigma-norm parameter", gt=0, le=10.0,
                         source="Olfati-Saber 2006, Section VIII")
    h: float = key(0.2, "-", "bump function's plateau (rho_h = 1 below h)", gt=0, le=0.99,
                   source="Olfati-Saber 2006, Section VIII")
    a: float = key(5.0, "-", "action function's attraction level", gt=0,
                   source="Olfati-Saber 2006, Section VIII")
    b: float = key(5.0, "-", "action function's repulsion level (b >= a)", gt=0,
                   source="Olfati-Saber 2006, Section VIII")
    gain: float = key(0.5, "m", "m of position-reference shift per unit of the lattice and "
                      "gamma terms", gt=0, le=10.0, source="assumed (tuned on the x case)")
    c_v: float = key(0.5, "-", "velocity-consensus gain on a_ij (v_j - v_i)", ge=0, le=10.0,
                     source="assumed")
    c1: float = key(0.03, "-", "gamma position gain (pull to the leader, bounded by "
                    "sigma_1)", ge=0, le=10.0, source="assumed (small: it compresses the "
                    "lattice)")
    c2: float = key(1.0, "-", "gamma velocity gain (match the leader's velocity)", ge=0,
                    le=10.0, source="assumed")

    def check(self) -> None:
        if self.b < self.a:
            self.fail(("a", "b"), f"[flocking] b = {self.b:g} < a = {self.a:g}: Olfati-Saber's "
                      "action function needs 0 < a <= b (phi(0) = 0 then)")


@dataclass(frozen=True)
class VirtualStructure(Section):
    """How the structure moves (scenario section ``[virtual]``; its slots are the
    formation's)."""

    table = "virtual"

    turn: bool = key(True, "-", "turn the frame with the leader's heading (false: a frame "
                     "of fixed orientation, the paper's Eq. 27 offsets)", kind="bool",
                     source="Lewis & Tan 1997")


def _builder(module: str):
    """``build(scenario)`` of the strategy in ``quadformation.formations.<module>``,
    imported on the first build."""
    def build(sc):
        return importlib.import_module(f"quadformation.formations.{module}").build(sc)

    build.__name__ = f"build_{module}"
    return build


def _slots(sc):
    """The slots the strategies with slots hold (the metrics' target shape): the
    formation's offsets, the leader-centred polygon of radius R by default."""
    return sc.formation_config().offsets


CONSENSUS = Formation(
    name="consensus", build=_builder("consensus"), target=_slots,
    sections={"consensus": ConsensusGains},
    doc="displacement-based double-integrator consensus, leader-pinned (Ren & Beard 2008)")
DISTANCE = Formation(
    name="distance", build=_builder("distance"), target=_slots,
    sections={"distance": DistanceGains},
    doc="distance-based gradient law on the graph's edges (Krick, Broucke & Francis 2009)")
BEARING = Formation(
    name="bearing", build=_builder("bearing"), target=_slots,
    sections={"bearing": BearingGains},
    doc="bearing-based law, scale fixed by a virtual leader at one slot (Zhao & Zelazo 2016)")
FLOCKING = Formation(
    name="flocking", build=_builder("flocking"), sections={"flocking": FlockingGains},
    doc="Olfati-Saber's alpha-lattice flocking with gamma navigation to the leader (2006)")
VIRTUAL = Formation(
    name="virtual", build=_builder("virtual"), target=_slots,
    sections={"virtual": VirtualStructure},
    doc="virtual structure: slots on a rigid frame turning with the leader's heading")
