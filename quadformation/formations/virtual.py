"""Virtual structure (``formation.mode = "virtual"``): target slots on a rigid frame that
turns with the leader's heading.

Lewis & Tan (1997), "High precision formation control of mobile robots using virtual
structures", Autonomous Robots 4(4); here the structure's frame is the leader's position p_L
and heading psi_L, and follower i's slot delta_i (the target shape, relative to the leader at
heading 0) is carried by it::

    p_ref = p_L + Rz(psi_L) delta_i
    v_ref = v_L + psi_dot_L e_z x Rz(psi_L) delta_i

Theory: each follower tracks its own moving point; with the leader heard there is no
coupling between followers, so the shape error is each follower's tracking error alone (the
structure's rigidity is imposed, not negotiated). A follower that does not hear the leader
estimates the frame from its neighbours: each neighbour j places the frame at
p_j - Rz(psi_j) delta_j (followers fly the leader's heading), their mean is the frame (a
consensus on the frame; it converges when every follower reaches the leader through
neighbours), and the heading is the neighbours' circular mean. Known failure: the frame
turns the slots with the heading, so a fast turn of a wide structure asks the outer slots
for speeds of psi_dot R, and a follower whose graph reaches no leader keeps a frame of its
own.

Reference: position and velocity as above; attitude and rates the leader's when heard
(Eq. 27), else level at the estimated heading.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.formations.baselines import VirtualStructure
from quadformation.formations.targets import base_entries, scenario_slots, shape_row
from quadformation.jit import kernel


class VirtualParams(NamedTuple):
    """Constants of :func:`virtual_update` (compiled as a typed tuple)."""

    turn: bool  #: the frame turns with the heading
    slot_times: np.ndarray  #: (S,) s
    slots: np.ndarray  #: (S, n, 3) m, slots at heading 0


@kernel
def virtual_update(params, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i from x[i] and its neighbours' rows x[nbr];
    stateless. Module docstring: the structure and its reference."""
    hears = base_entries(i, x, nbr, ref)
    row = shape_row(params.slot_times, t)
    s = params.slots
    if hears:
        cx, cy, cz = x[0, 6], x[0, 8], x[0, 10]
        vx, vy, vz = x[0, 7], x[0, 9], x[0, 11]
        psi, rate = x[0, 4], x[0, 5]
    else:
        m = 0
        cx = cy = cz = vx = vy = vz = 0.0
        sn = cs = rate = 0.0
        for q in range(nbr.shape[0]):
            j = nbr[q]
            turned = x[j, 4] if params.turn else 0.0
            c, sj = math.cos(turned), math.sin(turned)
            dx, dy = s[row, j - 1, 0], s[row, j - 1, 1]
            ox, oy = c * dx - sj * dy, sj * dx + c * dy  # the neighbour's slot, turned
            cx += x[j, 6] - ox
            cy += x[j, 8] - oy
            cz += x[j, 10] - s[row, j - 1, 2]
            w = x[j, 5] if params.turn else 0.0
            vx += x[j, 7] + w * oy
            vy += x[j, 9] - w * ox
            vz += x[j, 11]
            sn += math.sin(x[j, 4])
            cs += math.cos(x[j, 4])
            rate += w
            m += 1
        if m == 0:  # nothing heard: hold where it is
            return
        cx, cy, cz, vx, vy, vz, rate = cx / m, cy / m, cz / m, vx / m, vy / m, vz / m, rate / m
        psi = math.atan2(sn, cs)
        ref[4] = psi
    if not params.turn:
        psi = rate = 0.0
    c, sn = math.cos(psi), math.sin(psi)
    dx, dy, dz = s[row, i - 1, 0], s[row, i - 1, 1], s[row, i - 1, 2]
    ox, oy = c * dx - sn * dy, sn * dx + c * dy
    ref[6], ref[8], ref[10] = cx + ox, cy + oy, cz + dz
    ref[7], ref[9], ref[11] = vx - rate * oy, vy + rate * ox, vz


def params_of(structure: VirtualStructure, slot_times, slots) -> VirtualParams:
    return VirtualParams(turn=bool(structure.turn),
                         slot_times=np.ascontiguousarray(slot_times, dtype=float),
                         slots=np.ascontiguousarray(slots, dtype=float))


def compiled(structure: VirtualStructure, slot_times, slots) -> CompiledFormation:
    """The strategy for slots (S, n, 3) m held from slot_times (S,) s on."""
    return CompiledFormation(name="virtual", update=virtual_update,
                             params=params_of(structure, slot_times, slots))


def build(sc) -> CompiledFormation:
    """The strategy of a validated scenario: its ``[virtual]`` table and the formation's
    slots (``Formation.build``)."""
    return compiled(sc.virtual, *scenario_slots(sc))
