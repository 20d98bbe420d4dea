"""The paper's potential fields (Eq. 30-36) as a formation strategy, over the graph's
neighbours.

P = (x, y, z) only (an angle is not a distance)::

    F_0  = -k_att (r_0i - R) (P_i - P_0) / r_0i                       (Eq. 35)
    F_ij = -k_rep (r_ij - d) (P_i - P_j) / r_ij   for r_ij < d, else 0  (gradient of Eq. 31)
    F    = F_0 + sum_{j in N_i} F_ij + D_a,   D_a = k_damp (v_0 - v_i)  (Eq. 32)

and, not in the paper (``plane_gain`` k_pl, 0 = off), a vertical attraction to the leader's
altitude: F_z += k_pl (z_0 - z_i). Entering the loop as in Fig. 5: the follower's position
reference is its own position displaced by F; as in Eq. (27), every other entry of its
reference (attitude, rates, velocity) is the leader's current state. Eq. (36) as printed
doubles (P_i - P_j); the gradient is used instead (docs/model.md, Errata and readings).

The repulsion sums over follower i's graph neighbours (``[graph]``), in ascending order:
on the complete graph every other follower, the paper's law; on a k-nearest graph O(k) per
follower. A follower that does not hear the leader gets no attraction, damping or plane
term (they need the leader's state) and tracks its own velocity.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations.base import (CompiledFormation, complete_neighbours,
                                           hears_leader, leader_entries)
from quadformation.jit import kernel
from quadformation.layout import NX, POS


class PotentialParams(NamedTuple):
    """Constants of the potential fields (compiled as a typed tuple)."""

    radius: float  #: R, m
    d: float  #: neighbour distance, m
    k_att: float  #: attraction gain, m per m
    k_rep: float  #: repulsion gain, m per m
    k_damp: float  #: s, velocity-matching gain
    plane_gain: float = 0.0  #: m per m, vertical attraction to the leader's plane (0: off)


def potential_energy(p_leader: np.ndarray, p_followers: np.ndarray, *, radius: float,
                     d: float, k_att: float, k_rep: float) -> float:
    """Total U = sum_i U_att,i + sum_{i<j} U_rep,ij (Eq. 30-31), J-like units (k m^2)."""
    r0 = np.linalg.norm(p_followers - p_leader, axis=-1)
    u = 0.5 * k_att * np.sum((r0 - radius) ** 2)
    diff = p_followers[:, None, :] - p_followers[None, :, :]
    r = np.linalg.norm(diff, axis=-1)
    iu = np.triu_indices(len(p_followers), 1)
    rij = r[iu]
    u += 0.5 * k_rep * np.sum(np.where(rij < d, (rij - d) ** 2, 0.0))
    return float(u)


@kernel
def potential_force_of(i, x, nbr, radius, d, k_att, k_rep):
    """Attractive F_0 (when the leader, 0, is in nbr) and total repulsive sum_j F_ij over
    the followers in nbr (m,) on follower i >= 1, m, from the positions in the states x
    (N, 12): (ax, ay, az, rx, ry, rz).

    Coincident drones get no direction and so no force from that pair (instead of a
    division by zero).
    """
    ax = ay = az = 0.0
    if hears_leader(nbr):
        dx, dy, dz = x[i, 6] - x[0, 6], x[i, 8] - x[0, 8], x[i, 10] - x[0, 10]
        r0 = math.sqrt(dx * dx + dy * dy + dz * dz)
        if r0 > 0:
            k = -k_att * (r0 - radius) / r0
            ax, ay, az = k * dx, k * dy, k * dz
    rx = ry = rz = 0.0
    for m in range(nbr.shape[0]):
        j = nbr[m]
        if j == 0 or j == i:
            continue
        ex, ey, ez = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8], x[i, 10] - x[j, 10]
        rij = math.sqrt(ex * ex + ey * ey + ez * ez)
        if rij < d and rij > 0:
            k = -k_rep * (rij - d) / rij
            rx += k * ex
            ry += k * ey
            rz += k * ez
    return ax, ay, az, rx, ry, rz


@kernel
def update(p, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i (the formation seam's kernel,
    :mod:`quadformation.formations.base`): its own position displaced by
    F = F_0 + sum_j F_ij + k_damp (v_0 - v_i) (+ plane_gain (z_0 - z_i)), every other entry
    the leader's state (Eq. 27)."""
    leader_entries(i, x, nbr, ref)
    ax, ay, az, rx, ry, rz = potential_force_of(i, x, nbr, p.radius, p.d, p.k_att, p.k_rep)
    fx, fy, fz = ax + rx, ay + ry, az + rz
    if hears_leader(nbr):
        if p.k_damp != 0.0:
            fx += p.k_damp * (x[0, 7] - x[i, 7])
            fy += p.k_damp * (x[0, 9] - x[i, 9])
            fz += p.k_damp * (x[0, 11] - x[i, 11])
        if p.plane_gain != 0.0:
            fz += p.plane_gain * (x[0, 10] - x[i, 10])
    ref[6] = x[i, 6] + fx
    ref[8] = x[i, 8] + fy
    ref[10] = x[i, 10] + fz


@kernel
def _potential_rows(x, nbr, count, radius, d, k_att, k_rep, out):
    for i in range(1, x.shape[0]):
        (out[i - 1, 0], out[i - 1, 1], out[i - 1, 2],
         out[i - 1, 3], out[i - 1, 4], out[i - 1, 5]) = potential_force_of(
            i, x, nbr[i, :count[i]], radius, d, k_att, k_rep)


def _positions_as_states(p_leader: np.ndarray, p_followers: np.ndarray) -> np.ndarray:
    x = np.zeros((1 + len(p_followers), NX))
    x[0, POS] = p_leader
    x[1:, POS] = p_followers
    return x


def potential_forces(p_leader: np.ndarray, p_followers: np.ndarray, *, radius: float,
                     d: float, k_att: float, k_rep: float, graph=None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Attractive F_0 (n, 3) and total repulsive sum_j F_ij (n, 3) on each follower, m
    (:func:`potential_force_of` for every follower; ``graph`` (nbr, count), complete by
    default)."""
    nbr, count = complete_neighbours(1 + len(p_followers)) if graph is None else graph
    out = np.zeros((len(p_followers), 6))
    _potential_rows(_positions_as_states(p_leader, p_followers), nbr, count, float(radius),
                    float(d), float(k_att), float(k_rep), out)
    return out[:, :3], out[:, 3:]


def compile_potential(config) -> CompiledFormation:
    """The strategy from a :class:`~quadformation.config.formation.FormationConfig`."""
    return CompiledFormation(name="potential", update=update, params=PotentialParams(
        radius=float(config.radius), d=float(config.neighbour_distance),
        k_att=float(config.k_att), k_rep=float(config.k_rep), k_damp=float(config.k_damp),
        plane_gain=float(config.plane_gain)))


def position_gain_limit(A: np.ndarray, B: np.ndarray, K: np.ndarray, *, upper: float = 100.0,
                        tol: float = 1e-3) -> float:
    """Largest k for which A - B K_k is Hurwitz, K_k = K with its position columns times k.

    Feeding F = -k_att (r - R) u into the position reference scales the LQR's position
    feedback on the radial error by k_att (Fig. 5's outer loop), so this is the linear
    stability limit of k_att for one follower near its place (leader at rest, repulsion
    inactive). Found by bisection on the largest real part of the eigenvalues.

    Parameters
    ----------
    A : (12, 12), B : (12, 4), K : (4, 12) a rule's model and gain (hover rule in practice).
    """
    def stable(k: float) -> bool:
        Kk = np.array(K, dtype=float)
        Kk[:, POS] *= k
        return np.linalg.eigvals(A - B @ Kk).real.max() < 0

    lo, hi = 1e-6, upper
    if not stable(lo):
        return 0.0
    if stable(hi):
        return float("inf")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def plane_gain_limit(A: np.ndarray, B: np.ndarray, K: np.ndarray, *, dt: float,
                     offsets_mode: bool = False, upper: float = 1e4,
                     tol: float = 1e-2) -> float:
    """Largest ``plane_gain`` for which a follower's sampled loop stays stable.

    Near its place in a horizontal formation a follower's altitude error reaches the LQR
    only through the plane term: its z-position feedback is the designed one times
    k_pl (potential fields; the follower's own position cancels) or 1 + k_pl (offsets).
    The continuous loop A - B K_k is Hurwitz for every k (the z channel is a double
    integrator with positive position and velocity gains), so the limit is that of the
    sampled loop: zero-order hold at the control period ``dt`` (s), spectral radius < 1.
    Found by bisection; ``upper`` if stable up to there.

    Parameters
    ----------
    A : (12, 12), B : (12, 4), K : (4, 12) a rule's model and gain (hover in practice).
    """
    from scipy.linalg import expm

    n, m = B.shape
    M = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n:]
    z = int(POS[2])  # the z-position column

    def stable(k: float) -> bool:
        Kk = np.array(K, dtype=float)
        Kk[:, z] *= (1.0 + k) if offsets_mode else k
        return np.abs(np.linalg.eigvals(Ad - Bd @ Kk)).max() < 1.0

    lo, hi = 1e-6, upper
    if stable(hi):
        return float(upper)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


__all__ = ["PotentialParams", "potential_energy", "potential_force_of", "potential_forces",
           "update", "compile_potential", "position_gain_limit", "plane_gain_limit"]
