"""What a follower senses of the obstacles: those whose surface lies within its sensing
range, nearest first, by the closed-form distances (compiled kernels).

One table and one rule for every reader: a formation strategy puts an
:class:`ObstacleSensing` in its params (:func:`obstacle_sensing` builds it from the
scenario) and walks the sensed obstacles with :func:`next_sensed`; the potential fields'
obstacle term (:func:`obstacle_repulsion`) and the safety filter's obstacle rows do so.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadformation.jit import kernel
from quadformation.obstacles.distance import ObstacleTable, empty_table, signed_distance_of


class ObstacleSensing(NamedTuple):
    """The obstacles a follower can sense, compiled as a typed tuple."""

    table: ObstacleTable  #: the scenario's obstacles (count 0: none)
    range: float  #: m, an obstacle whose surface is within this of the centre is sensed
    radius: float  #: m, the drone's envelope (clearance = distance - radius)


def no_sensing() -> ObstacleSensing:
    """Nothing to sense."""
    return ObstacleSensing(table=empty_table(), range=0.0, radius=0.0)


def obstacle_sensing(sc, *, sensing_range: float | None = None) -> ObstacleSensing:
    """The scenario's obstacles as its followers sense them (``formation.sensing_range``
    unless given; the envelope ``sim.collision_radius``)."""
    from quadformation.config.obstacles import collision_radius
    from quadformation.obstacles.field import scenario_obstacles

    rng = sc.formation.sensing_range if sensing_range is None else sensing_range
    return ObstacleSensing(table=scenario_obstacles(sc).table(), range=float(rng),
                           radius=collision_radius(sc))


@kernel
def next_sensed(sensing, px, py, pz, after_d, after_o):
    """The nearest sensed obstacle after (``after_d``, ``after_o``) in the order (distance,
    index), from the point (px, py, pz): (d, o, nx, ny, nz), o = -1 when there is no
    other. Start with (-inf, -1); each call's (d, o) is the next call's ``after``."""
    t = sensing.table
    best, who = math.inf, -1
    bx = by = bz = 0.0
    for o in range(t.count):
        d, nx, ny, nz = signed_distance_of(px, py, pz, t.kind[o], t.pos[o], t.size[o],
                                           t.rot[o])
        later = d > after_d or (d == after_d and o > after_o)
        if later and d <= sensing.range and (d < best or (d == best and o < who)):
            best, who, bx, by, bz = d, o, nx, ny, nz
    return best, who, bx, by, bz


@kernel
def obstacle_repulsion(sensing, px, py, pz, influence):
    """The potential fields' obstacle term, in their own style: sum over the sensed
    obstacles whose clearance c (surface distance minus the envelope) is below
    ``influence`` d_o of (d_o - c) n, n the outward normal: (fx, fy, fz), m (times k_obs
    it is the reference displacement, as k_rep (d - r_ij) is the neighbours')."""
    fx = fy = fz = 0.0
    d, o = -math.inf, -1
    while True:
        d, o, nx, ny, nz = next_sensed(sensing, px, py, pz, d, o)
        if o < 0:
            break
        c = d - sensing.radius
        if c >= influence:
            break  # the rest are farther
        fx += (influence - c) * nx
        fy += (influence - c) * ny
        fz += (influence - c) * nz
    return fx, fy, fz
