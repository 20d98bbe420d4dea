"""What the literature's formation baselines share: the target shape (each follower's slot,
on a schedule of shapes), the reference entries they do not compute themselves, and the
build-side tables made from a scenario.

A target shape is a table of slots: ``slots`` (S, n, 3) m, follower i's place relative to
the leader in shape s (row i - 1), held from ``slot_times[s]`` (s) on; S = 1 is one shape
for the whole flight. The slots are the paper's offsets (the leader-centred polygon of
radius R, its vertices given to the followers in the order they start around the leader,
:meth:`quadformation.config.scenario.Scenario.formation_config`), so every strategy aims at
the shape the metrics fit.

The kernels here read only follower i's own row of the states and the rows of its
neighbours ``nbr`` (0: the leader), as every strategy must.
"""

from __future__ import annotations

import math

import numpy as np

from quadformation.formations.base import hears_leader, leader_entries
from quadformation.jit import kernel


@kernel
def shape_row(slot_times, t):
    """Index of the shape in force at time t (s): the last s with slot_times[s] <= t (0
    before the first)."""
    row = 0
    for s in range(1, slot_times.shape[0]):
        if t >= slot_times[s]:
            row = s
    return row


@kernel
def base_entries(i, x, nbr, ref):
    """Fill ref (12,) with what a strategy does not compute: the leader's attitude, rates,
    position and velocity when follower i hears it (Eq. 27), else a level attitude at its
    own heading, zero rates, its own position and velocity. Returns whether it hears the
    leader (0 in nbr)."""
    leader_entries(i, x, nbr, ref)
    return hears_leader(nbr)


@kernel
def heard_velocity(i, x, nbr, ref):
    """Velocity reference of a single-integrator strategy: the leader's when heard (the
    paper's way), else the mean of the neighbours' (damps the followers' motion relative
    to each other; a follower with no neighbour keeps its own)."""
    m = 0
    vx = vy = vz = 0.0
    for q in range(nbr.shape[0]):
        j = nbr[q]
        if j == 0:
            ref[7], ref[9], ref[11] = x[0, 7], x[0, 9], x[0, 11]
            return
        vx += x[j, 7]
        vy += x[j, 9]
        vz += x[j, 11]
        m += 1
    if m > 0:
        ref[7], ref[9], ref[11] = vx / m, vy / m, vz / m
    else:
        ref[7], ref[9], ref[11] = x[i, 7], x[i, 9], x[i, 11]


@kernel
def plane_entries(i, x, nbr, slots, row, ref):
    """Altitude and climb rate of a strategy that acts in the horizontal plane: the
    leader's altitude plus the slot's height when heard, else the mean over neighbours of
    their altitude less their slot's height, plus its own (z_dot likewise, without
    slots); a follower with no neighbour keeps its altitude and climb rate."""
    m = 0
    z = vz = 0.0
    for q in range(nbr.shape[0]):
        j = nbr[q]
        if j == 0:
            ref[10] = x[0, 10] + slots[row, i - 1, 2]
            ref[11] = x[0, 11]
            return
        z += x[j, 10] - slots[row, j - 1, 2]
        vz += x[j, 11]
        m += 1
    if m > 0:
        ref[10] = z / m + slots[row, i - 1, 2]
        ref[11] = vz / m
    else:
        ref[10], ref[11] = x[i, 10], x[i, 11]


@kernel
def slot_of(slots, row, j):
    """(x, y, z) m, drone j's slot relative to the leader in shape ``row`` (0 for the
    leader)."""
    if j == 0:
        return 0.0, 0.0, 0.0
    return slots[row, j - 1, 0], slots[row, j - 1, 1], slots[row, j - 1, 2]


# --- build side (NumPy) ------------------------------------------------------------------
def scenario_slots(sc) -> tuple[np.ndarray, np.ndarray]:
    """(slot_times (S,) s, slots (S, n, 3) m) of a scenario: its formation's offsets, then
    ``formation.shapes`` (:func:`~quadformation.config.shapes.scenario_schedule`)."""
    from quadformation.config.shapes import scenario_schedule

    return scenario_schedule(sc)


def fixed_slots(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(slot_times, slots) of one shape ``offsets`` (n, 3) m for the whole flight."""
    offsets = np.ascontiguousarray(offsets, dtype=float).reshape(1, -1, 3)
    return np.zeros(1), offsets.copy()
