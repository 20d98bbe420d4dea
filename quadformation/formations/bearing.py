"""Bearing-based formation control (``formation.mode = "bearing"``).

Zhao & Zelazo (2016), "Bearing rigidity and almost global bearing-only formation
stabilization", IEEE Trans. Autom. Control 61(5), and, for the law with leaders used here,
Zhao & Zelazo (2017), "Translational and scaling formation maneuver control via a
bearing-based approach", IEEE Trans. Control Netw. Syst. 4(3)::

    u_i = - sum_{j in N_i} P_{g*_ij} (p_i - p_j),   P_g = I - g g^T,
    g*_ij = (delta_j - delta_i) / |delta_j - delta_i|

with delta the slots of the target shape (the leader's at the origin). P_g removes the
component along the desired bearing: the law drives every relative position onto its
desired bearing and is blind to distances. Theory: its equilibria are the formations with
the target's bearings -- the target translated and scaled -- and its output at a scaled
formation is the scaled output (zero at every scaled copy of the target: the invariance).
Two known positions fix translation and scale; with the target infinitesimally bearing
rigid the followers then converge to it, globally (the law is linear).

Scale: **a virtual leader at one slot.** The leader fixes the translation; a virtual
leader at the slot of follower ``anchor`` (1 by default), at p_L + delta_anchor, is the
second known position. Every follower that hears the leader knows it (from the leader's
state, with no message of its own) and counts it as one more neighbour, with desired
bearing (delta_anchor - delta_i) / |delta_anchor - delta_i|; follower ``anchor`` itself,
whose bearing to it is undefined, holds the slot: its reference is p_L + delta_anchor (the
paper's Eq. 27 offset). ``anchor = 0`` leaves the scale free (the known failure: the
formation keeps the target's bearings at the scale its start leads to); followers that do
not hear the leader do not see the virtual leader either.

Weights: the leader's term and the virtual leader's each weigh as all of the follower's
m_i follower neighbours together (m_i, or 1 without any); any positive weights keep the
theory, and with weight 1 the one anchor would fix the scale of a large formation slowly
(its mode's stiffness falls as 1 / n).

Reference: the position reference is the follower's own position displaced by
``gain * u_i / W_i`` (u_i with those weights, W_i their sum: each projection has norm at
most 1), the velocity
reference the leader's when heard, else the mean of the neighbours'
(:func:`~quadformation.formations.targets.heard_velocity`). The law acts in 3-D: a
horizontal target's projections hold the altitudes together, the leader holds their level.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.formations.baselines import BearingGains
from quadformation.formations.targets import (base_entries, heard_velocity, scenario_slots,
                                              shape_row, slot_of)
from quadformation.jit import kernel


class BearingParams(NamedTuple):
    """Constants of :func:`bearing_update` (compiled as a typed tuple)."""

    gain: float  #: -, reference shift per m of bearing error
    anchor: int  #: follower holding its slot (0: none)
    slot_times: np.ndarray  #: (S,) s
    slots: np.ndarray  #: (S, n, 3) m


@kernel
def projected(si, sj, ex, ey, ez):
    """P_g e (3 floats): e = (ex, ey, ez) m less its component along the desired bearing g
    from slot si to slot sj (both (3,) m; coincident slots: e itself)."""
    gx, gy, gz = sj[0] - si[0], sj[1] - si[1], sj[2] - si[2]
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gn > 0.0:
        gx, gy, gz = gx / gn, gy / gn, gz / gn
    along = gx * ex + gy * ey + gz * ez
    return ex - along * gx, ey - along * gy, ez - along * gz


@kernel
def bearing_update(params, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i from x[i] and its neighbours' rows x[nbr];
    stateless. Module docstring: the law, its scale anchor and its reference."""
    hears = base_entries(i, x, nbr, ref)
    row = shape_row(params.slot_times, t)
    si = slot_of(params.slots, row, i)
    if hears and i == params.anchor:
        for a in range(3):
            ref[6 + 2 * a] = x[0, 6 + 2 * a] + si[a]
            ref[7 + 2 * a] = x[0, 7 + 2 * a]
        return
    m = nbr.shape[0] - (1 if hears else 0)  # follower neighbours
    lead = float(max(m, 1))  # the leaders' weight: as all the follower neighbours together
    ux = uy = uz = total = 0.0
    for q in range(nbr.shape[0]):
        j = nbr[q]
        w = lead if j == 0 else 1.0
        px, py, pz = projected(si, slot_of(params.slots, row, j), x[i, 6] - x[j, 6],
                               x[i, 8] - x[j, 8], x[i, 10] - x[j, 10])
        ux -= w * px
        uy -= w * py
        uz -= w * pz
        total += w
    if hears and params.anchor > 0:  # the virtual leader: a phantom neighbour at its slot
        sa = slot_of(params.slots, row, params.anchor)
        px, py, pz = projected(si, sa, x[i, 6] - x[0, 6] - sa[0], x[i, 8] - x[0, 8] - sa[1],
                               x[i, 10] - x[0, 10] - sa[2])
        ux -= lead * px
        uy -= lead * py
        uz -= lead * pz
        total += lead
    k = params.gain / total if total > 0.0 else 0.0
    ref[6] = x[i, 6] + k * ux
    ref[8] = x[i, 8] + k * uy
    ref[10] = x[i, 10] + k * uz
    heard_velocity(i, x, nbr, ref)


def params_of(gains: BearingGains, slot_times, slots) -> BearingParams:
    slots = np.ascontiguousarray(slots, dtype=float)
    if gains.anchor > slots.shape[1]:
        gains.fail(("anchor",), f"[bearing] anchor = {gains.anchor} but there are "
                   f"{slots.shape[1]} followers: give 1..{slots.shape[1]}, or 0 for none")
    return BearingParams(gain=float(gains.gain), anchor=int(gains.anchor),
                         slot_times=np.ascontiguousarray(slot_times, dtype=float),
                         slots=slots)


def compiled(gains: BearingGains, slot_times, slots) -> CompiledFormation:
    """The strategy for slots (S, n, 3) m held from slot_times (S,) s on."""
    return CompiledFormation(name="bearing", update=bearing_update,
                             params=params_of(gains, slot_times, slots))


def build(sc) -> CompiledFormation:
    """The strategy of a validated scenario: its ``[bearing]`` table and the formation's
    slots (``Formation.build``)."""
    return compiled(sc.bearing, *scenario_slots(sc))
