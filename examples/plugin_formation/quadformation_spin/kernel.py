"""The turning polygon's kernel: follower i's slot at angle a_i + omega t on a circle of
radius R about the leader, in the leader's plane, with the slot's own velocity added to the
leader's (the reference the follower's law tracks: position and velocity)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations import CompiledFormation, hears_leader, kernel, leader_entries


class SpinParams(NamedTuple):
    angle: np.ndarray  #: (n,) rad, each follower's slot angle at t = 0
    omega: float  #: rad/s
    radius: float  #: m


@kernel
def update(p, i, t, x, nbr, state, ref):
    """Follower i's reference: the leader's state with its slot's position and velocity
    added (a follower that does not hear the leader holds where it is)."""
    leader_entries(i, x, nbr, ref)
    if not hears_leader(nbr):
        return
    a = p.angle[i - 1] + p.omega * t
    c, s = math.cos(a), math.sin(a)
    ref[6] = x[0, 6] + p.radius * c
    ref[8] = x[0, 8] + p.radius * s
    ref[7] = x[0, 7] - p.omega * p.radius * s
    ref[9] = x[0, 9] + p.omega * p.radius * c


def build(sc) -> CompiledFormation:
    """The strategy for a scenario: the slots start at the followers' own bearings."""
    rel = sc.follower_start - np.asarray(sc.leader.start, dtype=float)
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    return CompiledFormation(name="spin", update=update, params=SpinParams(
        angle=np.ascontiguousarray(angle), omega=float(sc.spin.omega),
        radius=float(sc.spin.radius)))
