"""Displacement-based consensus with a pinned leader (``formation.mode = "consensus"``).

Ren & Beard (2008), *Distributed Consensus in Multi-vehicle Cooperative Control*, Springer,
ch. 4 (double-integrator consensus with a reference): for follower i with neighbours N_i
(a_ij > 0 for each heard follower j) and b_i = 1 when it hears the leader L::

    u_i = - sum_j a_ij [(p_i - delta_i) - (p_j - delta_j)] - k_v sum_j a_ij (v_i - v_j)
          - b_i [k_p (p_i - delta_i - p_L) + k_v (v_i - v_L)]

with delta_i follower i's slot (relative to the leader). The graph is the seam's; its
weights here are a_ij = 1 / m_i for each of follower i's m_i follower neighbours (the
row-normalized adjacency: a follower weighs its neighbours' opinion as one, and the
leader's as another). Theory: on a graph whose every follower reaches the leader through
its neighbours, p_i - delta_i -> p_L and v_i -> v_L for k_p, k_v > 0 (D^-1 L + B is
similar to the positive definite D^-1/2 (L + D B) D^-1/2 for an undirected graph); a
component that reaches no follower hearing the leader keeps its own centroid's motion (no
convergence: the known failure), and a leader that accelerates is followed with a lag.

Reference (what the follower's law tracks). The position-type terms P_i of u_i, divided by
the follower's weight w_i (1 for its neighbours, if any, plus b_i), displace its position
reference from its own position; the velocity-type terms V_i (u_i = P_i + V_i), divided by
w_i, its velocity reference from its own velocity::

    p_ref = p_i + P_i / w_i = with k_p = 1 the mean of where its neighbours place its slot,
            averaged with where the leader places it;
    v_ref = v_i + V_i / w_i = with k_v = 1 the same mean of their velocities.

A follower tracking (p_ref, v_ref) with position and velocity gains K_p, K_v accelerates as
u_i above with its two groups of terms scaled by K_p / w_i and K_v / w_i: the same consensus
with positive weights. Attitude and rates: the leader's when heard, else level at the
follower's own heading (:func:`~quadformation.formations.targets.base_entries`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.formations.baselines import ConsensusGains
from quadformation.formations.targets import base_entries, scenario_slots, shape_row
from quadformation.jit import kernel


class ConsensusParams(NamedTuple):
    """Constants of :func:`consensus_update` (compiled as a typed tuple)."""

    k_p: float  #: -, leader pinning gain
    k_v: float  #: -, velocity-consensus gain
    slot_times: np.ndarray  #: (S,) s, when each target shape starts
    slots: np.ndarray  #: (S, n, 3) m, follower slots relative to the leader


@kernel
def consensus_update(params, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i from its own state x[i] and its neighbours' rows
    x[nbr] (paper state order); stateless (``state`` unused). Module docstring: the law and
    its reference."""
    hears = base_entries(i, x, nbr, ref)
    row = shape_row(params.slot_times, t)
    s = params.slots
    m = nbr.shape[0] - (1 if hears else 0)  # follower neighbours: a_ij = 1 / m
    for a in range(3):
        fp = fv = 0.0  # the position terms P_i and velocity terms V_i of u_i, axis a
        for q in range(nbr.shape[0]):
            j = nbr[q]
            if j == 0:
                continue
            fp -= ((x[i, 6 + 2 * a] - s[row, i - 1, a])
                   - (x[j, 6 + 2 * a] - s[row, j - 1, a])) / m
            fv -= params.k_v * (x[i, 7 + 2 * a] - x[j, 7 + 2 * a]) / m
        if hears:
            fp -= params.k_p * (x[i, 6 + 2 * a] - s[row, i - 1, a] - x[0, 6 + 2 * a])
            fv -= params.k_v * (x[i, 7 + 2 * a] - x[0, 7 + 2 * a])
        w = (1.0 if m > 0 else 0.0) + (1.0 if hears else 0.0)
        if w > 0.0:  # else: no neighbour, hold (no term to follow)
            ref[6 + 2 * a] = x[i, 6 + 2 * a] + fp / w
            ref[7 + 2 * a] = x[i, 7 + 2 * a] + fv / w


def params_of(gains: ConsensusGains, slot_times, slots) -> ConsensusParams:
    return ConsensusParams(k_p=float(gains.k_p), k_v=float(gains.k_v),
                           slot_times=np.ascontiguousarray(slot_times, dtype=float),
                           slots=np.ascontiguousarray(slots, dtype=float))


def compiled(gains: ConsensusGains, slot_times, slots) -> CompiledFormation:
    """The strategy for slots (S, n, 3) m held from slot_times (S,) s on."""
    return CompiledFormation(name="consensus", update=consensus_update,
                             params=params_of(gains, slot_times, slots))


def build(sc) -> CompiledFormation:
    """The strategy of a validated scenario: its ``[consensus]`` table and the formation's
    slots (``Formation.build``)."""
    return compiled(sc.consensus, *scenario_slots(sc))
