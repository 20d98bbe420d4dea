"""The formation-control literature's metrics of a run (a part of metrics.json, beside
:mod:`quadformation.metrics`'s).

Formation error e(t): the slot error to the target shape. The target's vertices
(:func:`quadformation.metrics.target_shape`) are slots around the leader; each follower is
matched to a slot as at the end of the flight (the rigid fit of
:mod:`quadformation.shapefit` at the last sample), and at every sample the slots are turned
about the leader to fit the followers best (a formation free to turn, as potential fields
are, is not held to one heading); e(t) is the RMS over followers of the distance to the
slot. It is zero exactly when the followers hold the target shape, at its size, around the
leader.

=========================  ==================================================================
convergence_time_s         s, the first time after which e(t) < :data:`FORMATION_EPS` to
                           the end; None when e at the end is not below it (or the run
                           diverged)
hausdorff_m                m, the Hausdorff distance between the followers and the fitted
                           slots, each set moved to its own centroid; the largest over up
                           to :data:`WINDOW_SAMPLES` samples spread over the final window
edge_length_error_max      -, the largest relative error | |p_i - p_j| - |s_i - s_j| | /
                           |s_i - s_j| over the graph's links between followers (i hears j;
                           s their slots) at those samples; None without such links
min_connectivity           the smallest eigenvalue of L + B over the flight (the followers'
                           Laplacian with the leader pinned:
                           :func:`quadformation.formations.graph.connectivity`); 0 when a
                           follower is cut off from the leader
near_miss_s                s, the time during which some pair of drones is closer than
                           :data:`NEAR_MISS_FACTOR` x the contact distance (twice the
                           drones' bounding radius, arm plus rotor: 1.3 m for Table 1)
control_effort             N^2 s, sum over followers of the integral of |u - u_hover|^2 dt
                           (each command held over its control period),
                           u the law's commands (u1 N, u2 N, u3 N, u4 N m, before the
                           mixer's saturation) and u_hover = (m g, 0, 0, 0): the effort
                           beyond holding the drone up
isolated_followers         the followers that at some update heard nobody, with the first
                           such time ("follower3 (12.40 s)"), "" when none did
=========================  ==================================================================
"""

from __future__ import annotations

import numpy as np

from quadformation.layout import POS
from quadformation.shapefit import _Shape, _apply, _fit, _rotations

#: m, the formation error below which a formation counts as converged.
FORMATION_EPS = 0.05
#: A near miss: two drones' centres closer than this many times the contact distance.
NEAR_MISS_FACTOR = 2.0
#: Samples of the final window at which the O(n^2) metrics (Hausdorff, edge lengths) are
#: taken, spread evenly, the last sample always among them.
WINDOW_SAMPLES = 25
#: Follower-samples of the formation error computed at once (memory: 3 arrays of this
#: many 3-vectors).
BLOCK = 1 << 20

NAMES = ("convergence_time_s", "hausdorff_m", "edge_length_error_max", "min_connectivity",
         "near_miss_s", "control_effort", "isolated_followers")


def _relative(res, rows) -> np.ndarray:
    """(3, n, rows) m, followers relative to the leader."""
    pos = res.state[rows][:, :, POS]
    return np.ascontiguousarray((pos[:, 1:] - pos[:, :1]).transpose(2, 1, 0))


def slot_fit(res, target: np.ndarray):
    """The slot matching (n,) at the last sample, and a function giving, for rows, the
    followers P (3, n, rows), their fitted slots S (3, n, rows) and e (rows,)."""
    n = res.n_drones - 1
    shape = _Shape.of(np.asarray(target, dtype=float))
    _, _, vertex = _fit(_relative(res, slice(len(res.t) - 1, None)), shape)
    match = vertex[:, 0]

    def rows_of(rows: slice):
        P = _relative(res, rows)
        T = P.shape[2]
        ok = np.isfinite(P).all(axis=(0, 1))
        S = np.full_like(P, np.nan)
        if ok.any():
            Pk = np.compress(ok, P, axis=-1)
            Q = _rotations(Pk, shape, np.repeat(match[:, None], Pk.shape[2], axis=1))
            S[:, :, ok] = _apply(Q, np.broadcast_to(shape.target[match].T[:, :, None],
                                                    (3, n, Pk.shape[2])))
        e = np.full(T, np.nan)
        e[ok] = np.sqrt(((P[:, :, ok] - S[:, :, ok]) ** 2).sum(axis=0).mean(axis=0))
        return P, S, e

    return match, rows_of


def _hausdorff(A: np.ndarray, B: np.ndarray) -> float:
    """Hausdorff distance of point sets A, B (n, 3), each about its own centroid."""
    A = A - A.mean(axis=0)
    B = B - B.mean(axis=0)
    d = np.sqrt(((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1))
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def formation_measures(res, target: np.ndarray, *, w0: int, near_rows: np.ndarray,
                       contact: float) -> dict:
    """The metrics of the module docstring.

    Parameters
    ----------
    res : the SimResult.  target : (n, 3) m the target shape's slots about the leader.
    w0 : first row of the final window.
    near_rows : (T,) m^2, each sample's smallest squared distance between two drones.
    contact : m, the contact distance (twice the bounding radius).
    """
    sc = res.scenario
    T, n = len(res.t), res.n_drones - 1
    out = dict.fromkeys(NAMES)
    out.update(isolated_followers="", control_effort=0.0)
    # each sample stands for one control period (a command is held over it)
    dt = float(res.t[1] - res.t[0]) if T > 1 else 1.0 / sc.sim.control_rate
    out["near_miss_s"] = float(np.count_nonzero(near_rows < (NEAR_MISS_FACTOR * contact) ** 2)
                               * dt) if n else 0.0
    if res.u is not None and len(res.u):
        du = np.array(res.u[:, 1:], dtype=float)
        du[..., 0] -= sc.quadrotor.hover_thrust
        out["control_effort"] = float(np.sum(du * du) * dt)
    from quadformation.formations.graph import history

    graph = history(sc.graph, res.state)
    if len(graph.connectivity) and n:
        out["min_connectivity"] = float(graph.connectivity.min())
    names = res.drone_names or tuple(f"drone{i}" for i in range(n + 1))
    out["isolated_followers"] = ", ".join(f"{names[i]} ({res.t[k]:.2f} s)"
                                          for i, k in sorted(graph.isolated.items()))
    if n == 0:
        return out
    match, rows_of = slot_fit(res, target)
    step = max(1, BLOCK // n)
    e = np.concatenate([rows_of(slice(k, min(k + step, T)))[2] for k in range(0, T, step)])
    if res.status == "completed" and e[-1] < FORMATION_EPS:
        above = np.flatnonzero(~(e < FORMATION_EPS))
        out["convergence_time_s"] = float(res.t[above[-1] + 1]) if len(above) else float(res.t[0])
    samples = np.unique(np.linspace(w0, T - 1, min(WINDOW_SAMPLES, T - w0)).round().astype(int))
    haus, edge = [], []
    from quadformation.formations.graph import graph_arrays, graph_params, rebuild

    arrays, params = graph_arrays(sc.graph, n + 1), graph_params(sc.graph)
    for k in samples:
        P, S, _ = rows_of(slice(k, k + 1))
        A, B = P[:, :, 0].T, S[:, :, 0].T
        if not (np.isfinite(A).all() and np.isfinite(B).all()):
            continue
        haus.append(_hausdorff(A, B))
        if params.dynamic:
            rebuild(np.ascontiguousarray(res.state[k]), params, arrays)
        i_idx = np.repeat(np.arange(n + 1), arrays.count)
        j_idx = np.concatenate([arrays.nbr[i, :arrays.count[i]] for i in range(n + 1)]
                               ) if arrays.count.sum() else np.zeros(0, dtype=int)
        keep = j_idx > 0
        i_idx, j_idx = i_idx[keep] - 1, j_idx[keep] - 1
        want = np.linalg.norm(B[i_idx] - B[j_idx], axis=1)
        have = np.linalg.norm(A[i_idx] - A[j_idx], axis=1)
        ok = want > 0
        if ok.any():
            edge.append(float((np.abs(have[ok] - want[ok]) / want[ok]).max()))
    if haus:
        out["hausdorff_m"] = float(max(haus))
    if edge:
        out["edge_length_error_max"] = float(max(edge))
    return out
