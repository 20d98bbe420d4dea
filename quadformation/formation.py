"""Leader-follower references (Eq. 25-29) and potential fields (Eq. 30-36), batched.

Offsets (Eq. 27): r_j = x_0 + x_jOFF, with offsets on the position entries only; the
follower tracks the rest of the leader's state (attitude, rates, velocity) as it is.

Potential fields (Eq. 30-36), P = (x, y, z) only (an angle is not a distance)::

    F_0  = -k_att (r_0i - R) (P_i - P_0) / r_0i                       (Eq. 35)
    F_ij = -k_rep (r_ij - d) (P_i - P_j) / r_ij   for r_ij < d, else 0  (gradient of Eq. 31)
    F    = F_0 + sum_j F_ij + D_a,   D_a = k_damp (v_0 - v_i)          (Eq. 32)

entering the loop as in Fig. 5: the follower's position reference is its own position
displaced by F; as in Eq. (27), every other entry of its reference (attitude, rates,
velocity) is the leader's current state. Eq. (36) as printed doubles
(P_i - P_j); the gradient is used instead (docs/model.md, Errata and readings).

The references are written once, per follower (:func:`follower_ref_of`), for the compiled
loop and its un-compiled reference; :class:`FollowerReferences` runs them over a batch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.errors import ParameterError
from quadformation.frames import NX, POS
from quadformation.geometry import neighbour_distance, polygon_offsets  # noqa: F401
from quadformation.config.formation import FormationConfig  # noqa: F401
from quadformation.config.sections import MODES  # noqa: F401
from quadformation.jit import kernel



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
def potential_force_of(i, x, radius, d, k_att, k_rep):
    """Attractive F_0 and total repulsive sum_j F_ij on follower i >= 1, m, from the
    positions in the states x (N, 12) (drone 0 the leader): (ax, ay, az, rx, ry, rz).

    Coincident drones get no direction and so no force from that pair (instead of a
    division by zero).
    """
    ax = ay = az = 0.0
    dx, dy, dz = x[i, 6] - x[0, 6], x[i, 8] - x[0, 8], x[i, 10] - x[0, 10]
    r0 = math.sqrt(dx * dx + dy * dy + dz * dz)
    if r0 > 0:
        k = -k_att * (r0 - radius) / r0
        ax, ay, az = k * dx, k * dy, k * dz
    rx = ry = rz = 0.0
    for j in range(1, x.shape[0]):
        if j == i:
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
def _potential_rows(x, radius, d, k_att, k_rep, out):
    for i in range(1, x.shape[0]):
        (out[i - 1, 0], out[i - 1, 1], out[i - 1, 2],
         out[i - 1, 3], out[i - 1, 4], out[i - 1, 5]) = potential_force_of(i, x, radius, d,
                                                                           k_att, k_rep)


def _positions_as_states(p_leader: np.ndarray, p_followers: np.ndarray) -> np.ndarray:
    x = np.zeros((1 + len(p_followers), NX))
    x[0, POS] = p_leader
    x[1:, POS] = p_followers
    return x


def potential_forces(p_leader: np.ndarray, p_followers: np.ndarray, *, radius: float,
                     d: float, k_att: float, k_rep: float) -> tuple[np.ndarray, np.ndarray]:
    """Attractive F_0 (n, 3) and total repulsive sum_j F_ij (n, 3) on each follower, m
    (:func:`potential_force_of` for every follower)."""
    out = np.zeros((len(p_followers), 6))
    _potential_rows(_positions_as_states(p_leader, p_followers), float(radius), float(d),
                    float(k_att), float(k_rep), out)
    return out[:, :3], out[:, 3:]


class FormationParams(NamedTuple):
    """Constants of the follower references (compiled as a typed tuple)."""

    offsets_mode: bool  #: True: Eq. (27) offsets; False: potential fields
    radius: float  #: R, m
    d: float  #: neighbour distance, m
    k_att: float  #: attraction gain, m per m
    k_rep: float  #: repulsion gain, m per m
    k_damp: float  #: s, velocity-matching gain
    offsets: np.ndarray  #: (n, 3) m, offsets of followers 1..n from the leader


@kernel
def follower_ref_of(i, x, p, ref):
    """Reference ref (12,) of follower i >= 1 from the states x (N, 12) it has of every
    drone (leader first, its own state in row i).

    Eq. (27): every non-position entry is the leader's state (attitude, rates, velocity);
    the position is the leader's plus the offset, or (potential fields) the follower's own
    position displaced by F = F_0 + sum_j F_ij + k_damp (v_0 - v_i).
    """
    for j in range(12):
        ref[j] = x[0, j]
    if p.offsets_mode:
        for a in range(3):
            ref[6 + 2 * a] = x[0, 6 + 2 * a] + p.offsets[i - 1, a]
        return
    ax, ay, az, rx, ry, rz = potential_force_of(i, x, p.radius, p.d, p.k_att, p.k_rep)
    fx, fy, fz = ax + rx, ay + ry, az + rz
    if p.k_damp != 0.0:
        fx += p.k_damp * (x[0, 7] - x[i, 7])
        fy += p.k_damp * (x[0, 9] - x[i, 9])
        fz += p.k_damp * (x[0, 11] - x[i, 11])
    ref[6] = x[i, 6] + fx
    ref[8] = x[i, 8] + fy
    ref[10] = x[i, 10] + fz


@kernel
def _follower_rows(x, p, out):
    for i in range(1, x.shape[0]):
        follower_ref_of(i, x, p, out[i - 1])


class FollowerReferences:
    """Computes every follower's 12-state reference from the current states (batched).

    Parameters
    ----------
    config : FormationConfig.
    n_followers : int.
    """

    def __init__(self, config: FormationConfig, n_followers: int):
        self.config = config
        self.n = n_followers
        if config.mode == "offsets" and np.shape(config.offsets) != (n_followers, 3):
            raise ParameterError(f"formation.offsets must be {n_followers} x 3 (one per "
                                 f"follower), got shape {np.shape(config.offsets)}")
        offsets = np.ascontiguousarray(config.offsets, dtype=float).reshape(-1, 3)
        #: the constants of :func:`follower_ref_of`
        self.constants = FormationParams(
            offsets_mode=config.mode == "offsets", radius=float(config.radius),
            d=float(config.neighbour_distance), k_att=float(config.k_att),
            k_rep=float(config.k_rep), k_damp=float(config.k_damp), offsets=offsets)

    def __call__(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """References (n, 12) of followers given all states x (1 + n, 12), leader first."""
        ref = np.zeros((self.n, NX)) if out is None else out
        _follower_rows(np.ascontiguousarray(x, dtype=float), self.constants, ref)
        return ref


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
