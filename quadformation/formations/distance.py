"""Distance-based gradient formation control (``formation.mode = "distance"``).

Krick, Broucke & Francis (2009), "Stabilisation of infinitesimally rigid formations of
multi-robot networks", Int. J. Control 82(3): the gradient of the potential
(1/4) sum_edges (|p_i - p_j|^2 - d_ij^2)^2::

    u_i = - sum_{j in N_i} w_ij (|p_i - p_j|^2 - d_ij^2) (p_i - p_j)

with d_ij the horizontal distance of the slots of i and j in the target shape, w_ij = 1 as
printed (``relative = false``) or 1 / d_ij^2 (the default: see ``[distance] relative``);
the leader, when heard, is a neighbour at the shape's origin that does not move in
response: it pins the translation.
Theory: near a target that is infinitesimally rigid with its graph, the target's orbit
(rotations about the leader, and reflections) is locally exponentially stable; the law
holds distances, not a heading, so the shape settles at whatever rotation the start leads
to, and the law's output is unchanged by rotating the whole formation. Known failure: on a
graph that is not rigid (a star: every follower hears only the leader; a ring of four
without the leader) zero error in every listed distance leaves the shape free, and it
settles in another shape.

The law acts in the horizontal plane (x, y): a planar shape has no first-order stiffness
out of its plane, so in 3-D its altitude would be neutral. The altitude is the leader's
plus the slot's height (:func:`~quadformation.formations.targets.plane_entries`).

Reference: the position reference is the follower's own position displaced by
``gain * u_i / lambda_i``, lambda_i the largest eigenvalue of follower i's 2 x 2 block of
the potential's Hessian at the target, 2 sum_j g_ij g_ij^T (g_ij the target's horizontal
edge vectors): ``gain`` m of displacement per m of error along the stiffest direction, as
the paper's k_att is for potential fields; the velocity reference the leader's velocity when heard,
else the mean of the neighbours' (:func:`~quadformation.formations.targets.heard_velocity`).
A per-follower positive scale of a gradient keeps its equilibria and the descent of the
potential.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.formations.baselines import DistanceGains
from quadformation.formations.targets import (base_entries, heard_velocity, plane_entries,
                                              scenario_slots, shape_row, slot_of)
from quadformation.jit import kernel


class DistanceParams(NamedTuple):
    """Constants of :func:`distance_update` (compiled as a typed tuple)."""

    gain: float  #: -, reference shift per m of error
    relative: bool  #: weigh each edge by 1 / d_ij^2
    slot_times: np.ndarray  #: (S,) s
    slots: np.ndarray  #: (S, n, 3) m


@kernel
def distance_update(params, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i from x[i] and its neighbours' rows x[nbr];
    stateless. Module docstring: the law and its reference."""
    hears = base_entries(i, x, nbr, ref)
    row = shape_row(params.slot_times, t)
    si = slot_of(params.slots, row, i)
    m = nbr.shape[0] - (1 if hears else 0)  # follower neighbours
    ux = uy = 0.0
    hxx = hxy = hyy = 0.0  # follower i's block of the Hessian at the target
    for q in range(nbr.shape[0]):
        j = nbr[q]
        sj = slot_of(params.slots, row, j)
        gx, gy = si[0] - sj[0], si[1] - sj[1]  # the target's horizontal edge vector
        ex, ey = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8]
        d2 = gx * gx + gy * gy
        w = 1.0
        if params.relative and d2 > 0.0:
            w = (max(m, 1) if j == 0 else 1.0) / d2
        err = w * (ex * ex + ey * ey - d2)
        ux -= err * ex
        uy -= err * ey
        hxx += 2.0 * w * gx * gx
        hxy += 2.0 * w * gx * gy
        hyy += 2.0 * w * gy * gy
    # its largest eigenvalue: the stiffest direction's m of u per m of error
    top = 0.5 * (hxx + hyy) + math.sqrt(0.25 * (hxx - hyy) ** 2 + hxy * hxy)
    k = params.gain / top if top > 0.0 else 0.0
    ref[6] = x[i, 6] + k * ux
    ref[8] = x[i, 8] + k * uy
    heard_velocity(i, x, nbr, ref)
    plane_entries(i, x, nbr, params.slots, row, ref)


def params_of(gains: DistanceGains, slot_times, slots) -> DistanceParams:
    return DistanceParams(gain=float(gains.gain), relative=bool(gains.relative),
                          slot_times=np.ascontiguousarray(slot_times, dtype=float),
                          slots=np.ascontiguousarray(slots, dtype=float))


def compiled(gains: DistanceGains, slot_times, slots) -> CompiledFormation:
    """The strategy for slots (S, n, 3) m held from slot_times (S,) s on."""
    return CompiledFormation(name="distance", update=distance_update,
                             params=params_of(gains, slot_times, slots))


def build(sc) -> CompiledFormation:
    """The strategy of a validated scenario: its ``[distance]`` table and the formation's
    slots (``Formation.build``)."""
    return compiled(sc.distance, *scenario_slots(sc))
