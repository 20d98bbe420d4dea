"""The rigid fit of a formation to its target shape, every sample at once: the rotation and
the matching of followers to vertices that bring the shape closest to where the followers
are (its residual is the metrics' shape residual).

The rotations are closed forms for the flat and straight shapes a formation holds (batched
SVDs for a 3-D shape); the matching is one certificate for every sample (each follower's
nearest vertex, when they are all different) and an exact search over all permutations for
the rest of a small formation (scipy's Hungarian solver per sample for a large one). Arrays
are component-first, (3, n, T): each coordinate of each drone one contiguous row over the
samples.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

#: Rounds of re-matching followers to vertices in :func:`rigid_fit` (it stops earlier
#: once the matching no longer changes).
FIT_ROUNDS = 8
#: Largest formation whose matching searches all n! permutations at once for the samples
#: the nearest-vertex certificate leaves open; larger ones call scipy's
#: linear_sum_assignment per such sample. Measured per sample: 0.3 / 0.9 / 3.7 / 27 us for
#: n = 3 / 4 / 5 / 6 against scipy's 3-4 us.
PERMUTATION_SEARCH_MAX = 4
#: Samples whose fit leaves a residual above this fraction of the shape's RMS radius get
#: the best of all matchings too (n <= BEST_OF_ALL_MAX): local minima of the alternation
#: lie far from the shape; near it the alternation finds the best fit.
POOR_FIT = 0.1
#: Largest formation whose poorly fitted samples get the best of all n! matchings, each
#: with its best rotation: 24 at n = 4 (1251 scattered samples in 19 ms); 720 at n = 6
#: would take 0.57 s.
BEST_OF_ALL_MAX = 4
#: Entries of a cost (samples x followers x vertices, or x permutations) held at once.
BLOCK_ENTRIES = 1 << 18
#: A singular value of the target shape at or below this fraction of its largest counts
#: as zero (a flat or straight shape: a few rounding errors, far below any real offset).
SHAPE_RANK_TOL = 1e-13
#: A sample whose followers are (almost) collinear with the leader, |h1 x h2| below this
#: fraction of |h1|^2 + |h2|^2, gets its rotation from an SVD, not from the closed form.
DEGENERATE_TOL = 1e-9

def _squared_norm(d: np.ndarray) -> np.ndarray:
    """(...) |d|^2 of vectors d (3, ...), summed x, y, z in that order as np.linalg.norm
    does, so that square roots are its norms bit for bit (d is overwritten)."""
    d *= d
    np.add(d[0], d[1], out=d[0])
    return np.add(d[0], d[2], out=d[0])



# Vectors are component-first here, (3, ...) arrays: each component is one contiguous
# array over the samples, so the closed forms below are a few whole-array operations.
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt(_dot(v, v))


def _completion(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors u, v (3, ...) with (u, v, e) right-handed orthonormal, for unit e.

    Branch-free (Duff et al., "Building an orthonormal basis, revisited", JCGT 2017).
    """
    sign = np.where(e[2] < 0, -1.0, 1.0)
    a = -1.0 / (sign + e[2])
    b = e[0] * e[1] * a
    u = np.array([1.0 + sign * e[0] * e[0] * a, sign * b, -sign * e[0]])
    return u, np.array([b, sign + e[1] * e[1] * a, -e[1]])


def _plane_order(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, ...) indices ordering points at coordinates x, y (n, ...) of a plane by angle
    about its origin.

    Angles from the points' major axis, turned so that their third moment along it is
    >= 0, and cut on the minor axis' negative side (away from a straight shape's points):
    a shape and a copy of it turned in the plane get the same order.
    """
    alpha = 0.5 * np.arctan2(2.0 * (x * y).sum(axis=0), (x * x - y * y).sum(axis=0))
    cos, sin = np.cos(alpha), np.sin(alpha)
    u, v = x * cos + y * sin, y * cos - x * sin
    turn = np.where((u**3).sum(axis=0) < 0, -1.0, 1.0)
    angle = np.arctan2(turn * v, turn * u)
    return np.argsort(np.where(angle < -np.pi / 2, angle + 2 * np.pi, angle), axis=0,
                      kind="stable")


def _line_order(x: np.ndarray) -> np.ndarray:
    """(n, ...) indices ordering points at coordinates x (n, ...) along a line, turned so
    that their third moment is >= 0."""
    return np.argsort(np.where((x**3).sum(axis=0) < 0, -x, x), axis=0, kind="stable")


def _kabsch(P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """(T, 3, 3) proper rotations Q minimizing sum_i |P_i - Q V_i|^2; P, V: (T, n, 3).

    By SVD: the general case (a 3-D target shape) and samples the closed forms of
    :func:`_rotations` cannot take.
    """
    H = np.einsum("tni,tnj->tij", V, P)                # sum_i V_i P_i^T
    U, _, Wt = np.linalg.svd(H)
    d = np.where(np.linalg.det(np.einsum("tji,tkj->tik", Wt, U)) < 0, -1.0, 1.0)
    D = np.zeros((len(P), 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("tji,tjk,tlk->til", Wt, D, U)     # W D U^T


@dataclass(frozen=True)
class _Shape:
    """A target shape: its vertices, principal frame and the orders of its vertices."""

    target: np.ndarray  # (n, 3) m, the vertices relative to the leader
    basis: np.ndarray   # (3, 3) columns: the principal axes, major first, right-handed
    coords: np.ndarray  # (n, 3) m, the vertices in that frame (target = coords @ basis.T)
    rank: int           # 1: on a line through the leader, 2: in a plane, 3: neither
    level: bool         # in the plane z = 0: the frame is the world's (basis = I)
    ring: np.ndarray    # (n,) the vertices in angular order in the shape's plane
    order: np.ndarray   # (n,) the order the fit starts from: along the line (rank 1), else ring

    @classmethod
    def of(cls, target: np.ndarray) -> "_Shape":
        size = float(np.abs(target).max(initial=0.0))
        unit = target / size if 0.0 < size < np.inf else target  # no overflow below
        _, sv, vh = np.linalg.svd(unit)
        rank = max(1, int((sv > SHAPE_RANK_TOL * sv[0]).sum()))
        level = rank == 2 and not target[:, 2].any()
        basis = np.eye(3) if level else np.array([vh[0], vh[1], _cross(vh[0], vh[1])]).T
        u = unit @ basis
        ring = _plane_order(u[:, 0], u[:, 1])
        return cls(target=target, basis=basis, coords=target if level else target @ basis,
                   rank=rank, level=level, ring=ring,
                   order=_line_order(u[:, 0]) if rank == 1 else ring)

    def scaled(self, k: float) -> "_Shape":
        """The shape scaled by k (its frame and orders unchanged)."""
        target = self.target * k
        return dataclasses.replace(self, target=target,
                                   coords=target if self.level else self.coords * k)

    def start(self, P: np.ndarray) -> np.ndarray:
        """(n, T) the matching the fit starts from: followers P (3, n, T) and vertices
        taken in the same order in the shape's plane (its two major axes; along the line
        for a straight shape), the k-th follower to the k-th vertex."""
        if self.level:
            x, y = P[0], P[1]
        else:
            x, y = _dot(P, self.basis[:, 0, None]), _dot(P, self.basis[:, 1, None])
        order = _line_order(x) if self.rank == 1 else _plane_order(x, y)
        vertex = np.empty(P.shape[1:], dtype=int)
        vertex[order, np.arange(P.shape[2])] = self.order[:, None]
        return vertex


def _rotations(P: np.ndarray, shape: _Shape, vertex: np.ndarray) -> np.ndarray:
    """(3, 3, T) the proper rotations Q minimizing sum_i |P_i - Q v_vertex(i)|^2.

    For a flat shape (coordinates (x, y, 0) in its frame) only Q's first two columns
    q1, q2 act: they maximize q1.h1 + q2.h2 (h1 = sum_i x_i P_i, h2 = sum_i y_i P_i), the
    polar factor of [h1 h2], in closed form [h1 h2] A^(-1/2) with A = [[a, b], [b, d]] its
    Gram matrix: A^(-1/2) = [[d + s, -b], [-b, a + s]] / (s t), s = sqrt(det A) =
    |h1 x h2|, t = sqrt(a + d + 2 s). For a straight shape q1 = h1 / |h1| and q2 is any
    perpendicular. q3 = q1 x q2. P: (3, n, T); vertex: (n, T).
    """
    if shape.rank == 3:
        return _kabsch(P.transpose(2, 1, 0), shape.target[vertex.T]).transpose(1, 2, 0)
    h1 = (P * shape.coords[:, 0][vertex]).sum(axis=1)       # (3, T)
    if shape.rank == 2:
        h2 = (P * shape.coords[:, 1][vertex]).sum(axis=1)
        a, b, d = _dot(h1, h1), _dot(h1, h2), _dot(h2, h2)
        s = np.sqrt(_dot(*(2 * [_cross(h1, h2)])))
        bad = s <= DEGENERATE_TOL * (a + d)
        s = np.where(bad, 1.0, s)
        st = s * np.sqrt(a + d + 2.0 * s)
        q1, q2 = ((d + s) * h1 - b * h2) / st, ((a + s) * h2 - b * h1) / st
    else:
        bad = ~h1.any(axis=0)
        q1 = _unit(np.where(bad, 1.0, h1))
        q2 = _completion(q1)[0]
    Q = np.empty((3, 3, P.shape[2]))
    Q[:, 0], Q[:, 1], Q[:, 2] = q1, q2, _cross(q1, q2)
    if not shape.level:  # Q b_j = q_j
        Q = np.einsum("kjt,lj->klt", Q, shape.basis)
    if bad.any():
        Q[:, :, bad] = _kabsch(P[:, :, bad].transpose(2, 1, 0),
                               shape.target[vertex[:, bad].T]).transpose(1, 2, 0)
    return Q


def _apply(Q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(3, ...) Q v for rotations Q (3, 3, T) and vectors v (3, ..., T)."""
    return np.array([Q[i, 0] * v[0] + Q[i, 1] * v[1] + Q[i, 2] * v[2] for i in range(3)])


def _assign(cost: np.ndarray) -> np.ndarray:
    """(n, T) the vertex of each follower in a matching of least total cost (n, n, T).

    Where each follower's nearest vertex is a different one, that matching is optimal (every
    term at its minimum). The other samples: an exact search over all permutations for
    n <= PERMUTATION_SEARCH_MAX, else scipy's linear_sum_assignment.
    """
    n, _, T = cost.shape
    vertex = cost.argmin(axis=1)
    taken = np.zeros((n, T), dtype=bool)
    taken[vertex, np.arange(T)] = True
    rest = np.flatnonzero(~taken.all(axis=0))
    if rest.size and n <= PERMUTATION_SEARCH_MAX:
        perms = np.array(list(itertools.permutations(range(n))))  # (n!, n)
        step = max(1, BLOCK_ENTRIES // perms.size)
        for k in range(0, rest.size, step):
            rows = rest[k:k + step]
            totals = cost[np.arange(n)[:, None], perms[:, :, None], rows].sum(axis=1)
            vertex[:, rows] = perms[totals.argmin(axis=0)].T
    else:
        for t in rest:
            vertex[:, t] = linear_sum_assignment(cost[:, :, t])[1]
    return vertex


def _rematch(P: np.ndarray, Q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(n, T) the best matching of followers P (3, n, T) to the vertices placed by Q."""
    n, T = P.shape[1:]
    vertex = np.empty((n, T), dtype=int)
    step = max(1, BLOCK_ENTRIES // (n * n))
    for k in range(0, T, step):  # blocks of samples bound the (3, n, n, rows) difference
        placed = _apply(Q[:, :, k:k + step], target.T[:, :, None])  # (3, vertices, rows)
        cost = _squared_norm(P[:, :, None, k:k + step] - placed[:, None])  # (n, n, rows)
        vertex[:, k:k + step] = _assign(cost)
    return vertex


@dataclass(frozen=True)
class RigidFit:
    """Best rigid fit of followers onto a target shape, per sample.

    Attributes
    ----------
    residual : (T,) m, sqrt(mean_i |p_i - Q v_match(i)|^2) at the best Q and matching.
    rotation : (T, 3, 3) Q (about a straight shape's line, any of the equally good ones).
    vertex : (T, n) index of the target vertex each follower is matched to (for a
        symmetric shape, one of the matchings its symmetries make equally good).
    """

    residual: np.ndarray
    rotation: np.ndarray
    vertex: np.ndarray


def rigid_fit(rel: np.ndarray, target: np.ndarray, *, rounds: int = FIT_ROUNDS) -> RigidFit:
    """Fit a target shape onto followers by a rotation about the leader and a matching.

    Minimizes, at each sample, sum_i |p_i - Q v_pi(i)|^2 over proper rotations Q (Kabsch)
    and one-to-one matchings pi (linear assignment), alternating until the matching no
    longer changes, from the matching of the followers' and the vertices' orders around
    the leader in the shape's plane (:func:`_plane_order`; along the line for a straight
    shape). Near the shape that finds the best fit; where it ends far from it (residual
    above POOR_FIT of the shape's RMS radius: a local minimum may hold it), the better of
    that and the alternation from the shape as it stands (Q = I), then, for
    n <= BEST_OF_ALL_MAX, the best of all n! matchings, each with its best rotation.
    There is no translation (the shape is centred on the leader) and no scaling.

    Parameters
    ----------
    rel : (T, n, 3) m, followers' positions relative to the leader.
    target : (n, 3) m, the shape's vertices relative to the leader.
    """
    P = np.ascontiguousarray(np.asarray(rel, dtype=float).transpose(2, 1, 0))
    residual, Q, vertex = _fit(P, _Shape.of(np.asarray(target, dtype=float)), rounds=rounds)
    return RigidFit(residual=residual, rotation=Q.transpose(2, 0, 1), vertex=vertex.T)


def largest_coordinate(P: np.ndarray) -> float:
    """The largest |coordinate| of followers P (3, n, T) over the samples where every one
    is finite (0 without such a sample): what :func:`_fit` scales by, with the shape's."""
    ok = np.isfinite(P).all(axis=(0, 1))
    return float(np.abs(P if ok.all() else np.compress(ok, P, axis=-1)).max(initial=0.0))


def _fit(P: np.ndarray, shape: _Shape, *, rounds: int = FIT_ROUNDS,
         largest: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`rigid_fit` of followers P (3, n, T): residual (T,), Q (3, 3, T), vertex (n, T).

    ``largest``: the :func:`largest_coordinate` to scale by instead of P's own, e.g. that of
    a whole run fitted piece by piece: a sample's fit depends on the other samples only
    through the scale, so each piece's fits are then those of all samples at once.
    """
    n, T = P.shape[1:]
    ok = np.isfinite(P).all(axis=(0, 1))
    if not ok.all():  # samples of a diverged flight: no fit (NaN), the others as usual
        residual, Q = np.full(T, np.nan), np.full((3, 3, T), np.nan)
        vertex = np.tile(np.arange(n)[:, None], (1, T))
        if ok.any():
            residual[ok], Q[:, :, ok], vertex[:, ok] = _fit(np.compress(ok, P, axis=-1), shape,
                                                            rounds=rounds, largest=largest)
        return residual, Q, vertex
    # the fit is scale-free: work at unit scale so squared distances cannot overflow
    if largest is None:
        largest = float(np.abs(P).max(initial=0.0))
    scale = max(largest, float(np.abs(shape.target).max(initial=0.0)))
    scale = scale if 0.0 < scale < np.inf else 1.0
    P, shape = P / scale, shape.scaled(1.0 / scale)
    residual, Q, vertex = _alternate(P, shape, shape.start(P), rounds=rounds)
    # far from the shape the alternation can stop in a local minimum: there, start again
    # from the vertices nearest to the followers as the shape stands (no rotation: offsets
    # hold their orientation), and for a small formation take the best of all n! matchings
    radius = np.sqrt((shape.target**2).sum(axis=1).mean())
    for attempt in (_again_unturned, _best_of_all_matchings):
        far = np.flatnonzero(residual > POOR_FIT * radius)
        if n <= 1 or not far.size or (attempt is _best_of_all_matchings and n > BEST_OF_ALL_MAX):
            continue
        other = attempt(np.take(P, far, axis=-1), shape, rounds=rounds)
        better = other[0] < residual[far]
        far = far[better]
        residual[far], Q[:, :, far], vertex[:, far] = (part[..., better] for part in other)
    return scale * residual, Q, vertex


def _alternate(P: np.ndarray, shape: _Shape, vertex: np.ndarray, *, rounds: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(residual (T,), Q (3, 3, T), vertex (n, T)): best rotations and matchings in turn,
    from the matching vertex (n, T) of followers P (3, n, T), until it no longer changes."""
    n, T = P.shape[1:]
    Q = np.empty((3, 3, T))
    active = np.arange(T)  # samples whose matching changed in the last round
    for _ in range(rounds):
        sub = np.take(P, active, axis=-1)  # (np.take keeps the samples contiguous)
        Q[:, :, active] = _rotations(sub, shape, np.take(vertex, active, axis=-1))
        if n <= 1:
            break
        new = _rematch(sub, np.take(Q, active, axis=-1), shape.target)
        changed = (new != np.take(vertex, active, axis=-1)).any(axis=0)
        active = active[changed]
        if not active.size:
            break
        vertex[:, active] = new[:, changed]
    else:
        Q[:, :, active] = _rotations(np.take(P, active, axis=-1), shape,
                                     np.take(vertex, active, axis=-1))
    residual = np.sqrt(_squared_norm(P - _apply(Q, shape.target.T[:, vertex])).mean(axis=0))
    return residual, Q, vertex


def _again_unturned(P: np.ndarray, shape: _Shape, *, rounds: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_alternate` from the best matching to the shape as it stands (Q = I)."""
    unturned = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, P.shape[2]))
    return _alternate(P, shape, _rematch(P, unturned, shape.target), rounds=rounds)


def _best_of_all_matchings(P: np.ndarray, shape: _Shape, *, rounds: int = 0
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(residual (T,), Q (3, 3, T), vertex (n, T)) of the best of all n! matchings of
    followers P (3, n, T) to the shape's vertices, each with its best rotation (rounds:
    unused, the signature of :func:`_again_unturned`)."""
    n, T = P.shape[1:]
    perms = np.array(list(itertools.permutations(range(n))))  # (n!, n)
    residual, Q, vertex = np.full(T, np.inf), np.empty((3, 3, T)), np.empty((n, T), dtype=int)
    step = max(1, BLOCK_ENTRIES // (n * len(perms)))
    for k in range(0, T, step):  # samples x matchings at once, in blocks
        rows = np.arange(k, min(k + step, T))
        each = np.repeat(np.take(P, rows, axis=-1), len(perms), axis=-1)  # sample-major
        tried = np.tile(perms.T, len(rows))                                # (n, rows x n!)
        R = _rotations(each, shape, tried)
        res = _squared_norm(each - _apply(R, shape.target.T[:, tried])).mean(axis=0)
        pick = (res.reshape(len(rows), len(perms)).argmin(axis=1)
                + np.arange(len(rows)) * len(perms))
        residual[rows], Q[:, :, rows] = np.sqrt(res[pick]), R[:, :, pick]
        vertex[:, rows] = tried[:, pick]
    return residual, Q, vertex


def neighbour_spread(rel: np.ndarray, fit: RigidFit, target: np.ndarray) -> np.ndarray:
    """(T,) m: longest minus shortest distance between followers matched to adjacent
    vertices (adjacent in the target's angular order). rel: (T, n, 3); n >= 3."""
    P = np.ascontiguousarray(np.asarray(rel, dtype=float).transpose(2, 1, 0))
    return _spread(P, fit.vertex.T, _Shape.of(np.asarray(target, dtype=float)).ring)


def _spread(P: np.ndarray, vertex: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """:func:`neighbour_spread` of followers P (3, n, T) matched to vertices (n, T) that
    lie around the shape in the order ring (n,)."""
    n, T = vertex.shape
    follower_at = np.empty_like(vertex)                          # vertex -> follower
    follower_at[vertex, np.arange(T)] = np.arange(n)[:, None]
    a = P[:, follower_at[ring], np.arange(T)]                    # (3, n, T) around the shape
    edges = np.sqrt(_squared_norm(a - np.roll(a, -1, axis=1)))   # (n, T)
    return edges.max(axis=0) - edges.min(axis=0)
