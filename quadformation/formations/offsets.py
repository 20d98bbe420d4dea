"""Fixed offsets from the leader (Eq. 27) as a formation strategy.

r_i = x_0 + x_iOFF, with offsets on the position entries only; the follower tracks the rest
of the leader's state (attitude, rates, velocity) as it is, and, not in the paper
(``plane_gain`` k_pl, 0 = off), adds k_pl times its out-of-plane error to its vertical
reference (the offset's z taken as the plane's): ref_z += k_pl (z_0 + off_z - z_i).

A follower that does not hear the leader (a sparse ``[graph]``) places its slot from the
neighbours it hears: the leader's position estimated as the mean of p_j - off_j over them,
their mean velocity as its velocity reference (a level attitude at its own heading); with
nobody heard it holds its own position and velocity.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadformation.errors import ParameterError
from quadformation.formations.base import CompiledFormation, hears_leader, leader_entries
from quadformation.jit import kernel


class OffsetsParams(NamedTuple):
    """Constants of the offsets strategy (compiled as a typed tuple)."""

    offsets: np.ndarray  #: (n, 3) m, offsets of followers 1..n from the leader
    plane_gain: float = 0.0  #: m per m, vertical attraction to the leader's plane (0: off)


@kernel
def update(p, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i (the formation seam's kernel,
    :mod:`quadformation.formations.base`): the leader's state with its position moved by
    the follower's offset (Eq. 27)."""
    leader_entries(i, x, nbr, ref)
    if hears_leader(nbr):
        for a in range(3):
            ref[6 + 2 * a] = x[0, 6 + 2 * a] + p.offsets[i - 1, a]
    elif nbr.shape[0] > 0:  # the leader estimated from the neighbours' slots
        m = nbr.shape[0]
        for a in range(3):
            pos = vel = 0.0
            for q in range(m):
                j = nbr[q]
                pos += x[j, 6 + 2 * a] - p.offsets[j - 1, a]
                vel += x[j, 7 + 2 * a]
            ref[6 + 2 * a] = pos / m + p.offsets[i - 1, a]
            ref[7 + 2 * a] = vel / m
    else:
        return
    if p.plane_gain != 0.0:
        ref[10] += p.plane_gain * (ref[10] - x[i, 10])


def compile_offsets(config, n_followers: int) -> CompiledFormation:
    """The strategy from a :class:`~quadformation.config.formation.FormationConfig`."""
    if np.shape(config.offsets) != (n_followers, 3):
        raise ParameterError(f"formation.offsets must be {n_followers} x 3 (one per "
                             f"follower), got shape {np.shape(config.offsets)}")
    offsets = np.ascontiguousarray(config.offsets, dtype=float).reshape(-1, 3)
    return CompiledFormation(name="offsets", update=update, params=OffsetsParams(
        offsets=offsets, plane_gain=float(config.plane_gain)))
