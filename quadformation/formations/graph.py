"""The communication graph: who each follower hears (``[graph]``), as a padded neighbour
table, and its algebraic connectivity.

The loop reads follower i's neighbours as ``nbr[i, :count[i]]`` (ascending; 0 the leader).
Static topologies (complete, ring, path, star, edges) are tabled once ahead of the flight;
knn and range are rebuilt every control update from the drones' true positions by
:func:`rebuild` inside the compiled loop, with a uniform grid: each drone looks only in the
cells around its own (O(N k), no O(N^2) scan of all pairs).

The connectivity of a graph with the leader pinned is the smallest eigenvalue of
L + B (:func:`connectivity`): L the followers' Laplacian (a_ij = 1 when i hears j), B the
diagonal of b_i = 1 when follower i hears the leader. It is > 0 exactly when every
follower is connected to the leader (for an undirected graph). For a directed graph L + B
is not symmetric; the value computed is that of the graph with every link made two-way
(a_ij = max(a_ij, a_ji)), so it says whether the followers and the leader are one piece,
not whether information flows from the leader to all.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel

#: codes of ``[graph] leader`` in :class:`GraphParams`
LEADER_ALL, LEADER_RANGE, LEADER_FIRST, LEADER_LISTED = 0, 1, 2, 3
_LEADER_CODES = {"all": LEADER_ALL, "range": LEADER_RANGE, "first": LEADER_FIRST,
                 "listed": LEADER_LISTED}
#: relative margin of the grid's cell size and of the knn search's stopping distance, far
#: above rounding: a point at a cell's edge is never missed
GRID_MARGIN = 1e-9


class GraphParams(NamedTuple):
    """Constants of the graph the loop reads (compiled as a typed tuple)."""

    dynamic: bool  #: rebuilt every control update (knn, range); False: the table is fixed
    knn: bool  #: dynamic: k nearest (True) or within range (False)
    k: int  #: knn: neighbours per follower
    range: float  #: m, range: the largest distance heard
    leader: int  #: LEADER_ALL, LEADER_RANGE, LEADER_FIRST or LEADER_LISTED
    directed: bool  #: knn: keep each follower's own k nearest (no reverse links)


class GraphArrays(NamedTuple):
    """The neighbour table and the scratch its rebuild uses (one set per flight)."""

    nbr: np.ndarray  #: (N, K) int64, row i's first count[i] entries: i's neighbours, ascending
    count: np.ndarray  #: (N,) int64
    cell_start: np.ndarray  #: (C + 1,) int64, the grid's cells (dynamic graphs; else (1,))
    cell_items: np.ndarray  #: (N,) int64, drones sorted by cell
    cell_of: np.ndarray  #: (N,) int64
    nearest: np.ndarray  #: (N, k) int64, knn: each drone's own k nearest
    nearest_d2: np.ndarray  #: (k,) float scratch


# --- static tables ------------------------------------------------------------------------
def _table(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    width = max([len(r) for r in rows] + [1])
    nbr = np.zeros((len(rows), width), dtype=np.int64)
    count = np.zeros(len(rows), dtype=np.int64)
    for i, r in enumerate(rows):
        r = sorted(set(r))
        nbr[i, :len(r)] = r
        count[i] = len(r)
    return nbr, count


def static_rows(section, n_drones: int) -> list[list[int]]:
    """Each drone's neighbours (row 0, the leader's, empty) of a static topology."""
    N, topo = int(n_drones), section.topology
    n = N - 1
    hears: list[set] = [set() for _ in range(N)]

    def link(i: int, j: int) -> None:
        if i >= 1 and i != j:
            hears[i].add(j)
        if not section.directed and j >= 1 and i != j:
            hears[j].add(i)

    if topo == "complete":
        for i in range(1, N):
            hears[i] |= set(range(1, N)) - {i}
    elif topo in ("ring", "path"):
        for i in range(1, N):
            if i > 1:
                link(i, i - 1)
            elif topo == "ring" and n > 2:
                link(1, n)
    elif topo == "edges":
        for i, j in section.edges:
            if i >= N or j >= N:
                raise ValueError(f"[graph] edges [{i}, {j}]: drone {max(i, j)} does not exist "
                                 f"(drones 0..{N - 1}: the leader and {n} followers)")
            link(i, j)
    elif topo != "star":
        raise ValueError(f"[graph] topology = {topo!r} is not a static table")
    leader = section.leader
    for i in range(1, N):
        if topo == "star" or leader == "all" or (leader == "first" and i == 1):
            hears[i].add(0)
        elif leader == "listed":
            pass  # the edges naming 0 said it
        else:
            hears[i].discard(0)
    if topo == "edges" and leader != "listed":
        for i in range(1, N):  # the leader's links are the rule's, not the list's
            hears[i].discard(0)
            if leader == "all" or (leader == "first" and i == 1):
                hears[i].add(0)
    return [sorted(h) for h in hears]


def graph_params(section) -> GraphParams:
    """The loop's :class:`GraphParams` of a ``[graph]`` section."""
    from quadformation.config.graph import DYNAMIC

    return GraphParams(dynamic=section.topology in DYNAMIC, knn=section.topology == "knn",
                       k=int(section.k), range=float(section.range),
                       leader=_LEADER_CODES[section.leader], directed=bool(section.directed))


@functools.lru_cache(maxsize=16)
def _static_table(key: tuple, N: int) -> tuple[np.ndarray, np.ndarray]:
    """A static topology's table, built once per section and size (a sweep's or an
    environment's episodes share it; every caller gets a copy)."""
    from quadformation.config.graph import GraphSection

    topology, edges, directed, leader = key
    section = GraphSection(topology=topology, edges=[list(e) for e in edges],
                           directed=directed, leader=leader)
    return _table(static_rows(section, N))


def graph_arrays(section, n_drones: int) -> GraphArrays:
    """The flight's :class:`GraphArrays`: a static topology's table, or room for a dynamic
    one's (filled by :func:`rebuild` at every update)."""
    from quadformation.config.graph import DYNAMIC

    N = int(n_drones)
    if section.topology not in DYNAMIC:
        key = (section.topology, tuple(map(tuple, section.edges)), section.directed,
               section.leader)
        nbr, count = (a.copy() for a in _static_table(key, N))
        one = np.zeros(1, dtype=np.int64)
        return GraphArrays(nbr=nbr, count=count, cell_start=one, cell_items=one, cell_of=one,
                           nearest=np.zeros((1, 1), dtype=np.int64), nearest_d2=np.zeros(1))
    k = min(int(section.k), max(N - 1, 1))
    width = k + 1 if section.topology == "knn" and section.directed else N
    return GraphArrays(nbr=np.zeros((N, width), dtype=np.int64),
                       count=np.zeros(N, dtype=np.int64),
                       cell_start=np.zeros(2 * N + 9, dtype=np.int64),
                       cell_items=np.zeros(N, dtype=np.int64),
                       cell_of=np.zeros(N, dtype=np.int64),
                       nearest=np.zeros((N, k), dtype=np.int64), nearest_d2=np.zeros(k))


# --- dynamic tables: the grid --------------------------------------------------------------
@kernel
def _cells(ext, h):
    """Cells along each axis of a box of extents ext (3 floats) at cell size h."""
    return (int(ext[0] / h) + 1, int(ext[1] / h) + 1, int(ext[2] / h) + 1)


@kernel
def _grid(x, h, a):
    """Sort drones into a uniform grid of cell size h (m) over their bounding box; returns
    (nx, ny, nz, lo_x, lo_y, lo_z). Cells are a counting sort: a.cell_items[cell_start[c]:
    cell_start[c + 1]] are cell c's drones, ascending."""
    N = x.shape[0]
    lox = loy = loz = math.inf
    hix = hiy = hiz = -math.inf
    for i in range(N):
        lox, hix = min(lox, x[i, 6]), max(hix, x[i, 6])
        loy, hiy = min(loy, x[i, 8]), max(hiy, x[i, 8])
        loz, hiz = min(loz, x[i, 10]), max(hiz, x[i, 10])
    nx, ny, nz = _cells((hix - lox, hiy - loy, hiz - loz), h)
    C = nx * ny * nz
    for c in range(C + 1):
        a.cell_start[c] = 0
    for i in range(N):
        cx = min(int((x[i, 6] - lox) / h), nx - 1)
        cy = min(int((x[i, 8] - loy) / h), ny - 1)
        cz = min(int((x[i, 10] - loz) / h), nz - 1)
        c = cx + nx * (cy + ny * cz)
        a.cell_of[i] = c
        a.cell_start[c + 1] += 1
    for c in range(C):
        a.cell_start[c + 1] += a.cell_start[c]
    for i in range(N):  # a.cell_of becomes each cell's fill pointer, then is restored
        c = a.cell_of[i]
        a.cell_items[a.cell_start[c]] = i
        a.cell_start[c] += 1
    for c in range(C, 0, -1):
        a.cell_start[c] = a.cell_start[c - 1]
    a.cell_start[0] = 0
    return nx, ny, nz, lox, loy, loz


@kernel
def _extent(x):
    """The extents (3 floats, m) of the box around the drones' positions in x (N, 12)."""
    lox = loy = loz = math.inf
    hix = hiy = hiz = -math.inf
    for i in range(x.shape[0]):
        lox, hix = min(lox, x[i, 6]), max(hix, x[i, 6])
        loy, hiy = min(loy, x[i, 8]), max(hiy, x[i, 8])
        loz, hiz = min(loz, x[i, 10]), max(hiz, x[i, 10])
    return (hix - lox, hiy - loy, hiz - loz)


@kernel
def _cell_size(x, want, capacity):
    """The smallest cell size >= want (m) whose grid over the drones x has at most
    ``capacity`` cells (doubling from want: a far-spread swarm gets fuller cells)."""
    ext = _extent(x)
    h = want
    for _ in range(200):
        nx, ny, nz = _cells(ext, h)
        if nx * ny * nz <= capacity:
            return h
        h *= 2.0
    return h


@kernel
def _knn_size(x, target, capacity):
    """Cell size of a knn grid: about the smallest (bisected between the box's largest extent
    and a millionth of it) whose grid has at most ``target`` cells, so a cell holds a
    couple of drones on average whatever the swarm's shape (a line, a plane, a cloud)."""
    ext = _extent(x)
    hi = max(ext[0], ext[1], ext[2], 1e-6) * (1.0 + GRID_MARGIN)
    lo = hi * 1e-6
    want = min(target, capacity)
    for _ in range(40):  # cells(h) falls as h grows: keep cells(hi) <= want
        mid = math.sqrt(lo * hi)
        cells = ((ext[0] / mid + 1.0) * (ext[1] / mid + 1.0) * (ext[2] / mid + 1.0))
        if cells <= want:
            hi = mid
        else:
            lo = mid
    return hi


@kernel
def _candidate(j, i, leader):
    """Whether drone j may be one of follower i's graph neighbours by the rule."""
    return j != i and (j != 0 or leader == LEADER_RANGE)


@kernel
def _insert(best_j, best_d2, filled, k, j, d2):
    """Insert (d2, j) into the k best so far (ordered by d2, then j); returns the new fill."""
    if filled == k and (d2 > best_d2[k - 1] or (d2 == best_d2[k - 1] and j > best_j[k - 1])):
        return filled
    pos = filled if filled < k else k - 1
    while pos > 0 and (best_d2[pos - 1] > d2 or (best_d2[pos - 1] == d2 and best_j[pos - 1] > j)):
        if pos < k:
            best_d2[pos] = best_d2[pos - 1]
            best_j[pos] = best_j[pos - 1]
        pos -= 1
    best_d2[pos] = d2
    best_j[pos] = j
    return min(filled + 1, k)


@kernel
def _d2(x, i, j):
    ex, ey, ez = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8], x[i, 10] - x[j, 10]
    return ex * ex + ey * ey + ez * ez


@kernel
def _nearest_of(i, x, k, leader, h, grid, a, best_j):
    """Follower i's k nearest candidates into best_j (k,) (ordered by distance, then
    index), searching rings of cells outward until no farther cell can hold a nearer one;
    returns how many were found (fewer than k only when there are fewer candidates) and how
    many distances were evaluated."""
    nx, ny, nz, lox, loy, loz = grid
    best_d2 = a.nearest_d2
    c = a.cell_of[i]
    cx, cy, cz = c % nx, (c // nx) % ny, c // (nx * ny)
    filled = examined = 0
    rmax = max(nx, ny, nz)
    for r in range(rmax + 1):
        for dz in range(-r, r + 1):
            z = cz + dz
            if z < 0 or z >= nz:
                continue
            for dy in range(-r, r + 1):
                y = cy + dy
                if y < 0 or y >= ny:
                    continue
                edge = abs(dz) == r or abs(dy) == r
                step = 1 if edge else 2 * r  # inside the shell only its two x faces
                dx = -r
                while dx <= r:
                    xx = cx + dx
                    if 0 <= xx < nx:
                        cell = xx + nx * (y + ny * z)
                        for q in range(a.cell_start[cell], a.cell_start[cell + 1]):
                            j = a.cell_items[q]
                            if _candidate(j, i, leader):
                                filled = _insert(best_j, best_d2, filled, k, j, _d2(x, i, j))
                                examined += 1
                    dx += step if step > 0 else 1
        if filled == k:  # done when no drone outside the cells searched can be nearer
            reach = _outside(x[i, 6], cx, nx, lox, r, h)
            reach = min(reach, _outside(x[i, 8], cy, ny, loy, r, h))
            reach = min(reach, _outside(x[i, 10], cz, nz, loz, r, h))
            if reach == math.inf or best_d2[k - 1] < reach * reach:
                break
    return filled, examined


@kernel
def _outside(p, c, n, lo, r, h):
    """m, distance from coordinate p (in cell c of n along its axis, grid origin lo, cell
    size h) to the nearest cell beyond the 2 r + 1 around c, less a margin for rounding;
    inf when those cells reach both ends of the grid."""
    d = math.inf
    if c - r > 0:
        d = p - (lo + (c - r) * h)
    if c + r + 1 < n:
        d = min(d, lo + (c + r + 1) * h - p)
    return max(d - GRID_MARGIN * h, 0.0)


@kernel
def _add_sorted(nbr, count, i, j):
    """Insert j into row i (ascending) unless it is there."""
    m = count[i]
    for q in range(m):
        if nbr[i, q] == j:
            return
    pos = m
    while pos > 0 and nbr[i, pos - 1] > j:
        nbr[i, pos] = nbr[i, pos - 1]
        pos -= 1
    nbr[i, pos] = j
    count[i] = m + 1


@kernel
def rebuild(x, g, a):
    """The knn or range table of the drones' states x (N, 12) into a.nbr, a.count
    (:class:`GraphArrays`) by the rule g (:class:`GraphParams`), with a uniform grid.
    Returns the number of pair distances evaluated (the cost the grid saves: an all-pairs
    scan evaluates N (N - 1))."""
    N = x.shape[0]
    for i in range(N):
        a.count[i] = 0
    examined = 0
    if N < 2:
        return examined
    capacity = a.cell_start.shape[0] - 1
    if g.knn:
        k = a.nearest.shape[1]
        h = _knn_size(x, max(N // 2, 1), capacity)
        grid = _grid(x, h, a)
        for i in range(1, N):
            best = a.nearest[i]
            got, seen = _nearest_of(i, x, k, g.leader, h, grid, a, best)
            examined += seen
            for q in range(got):
                _add_sorted(a.nbr, a.count, i, best[q])
                if not g.directed and best[q] != 0:
                    _add_sorted(a.nbr, a.count, best[q], i)
    else:
        h = _cell_size(x, g.range * (1.0 + GRID_MARGIN), capacity)
        nx, ny, nz, lox, loy, loz = _grid(x, h, a)
        r2 = g.range * g.range
        reach = int(g.range / h) + 1
        for i in range(1, N):
            c = a.cell_of[i]
            cx, cy, cz = c % nx, (c // nx) % ny, c // (nx * ny)
            for z in range(max(cz - reach, 0), min(cz + reach + 1, nz)):
                for y in range(max(cy - reach, 0), min(cy + reach + 1, ny)):
                    for xx in range(max(cx - reach, 0), min(cx + reach + 1, nx)):
                        cell = xx + nx * (y + ny * z)
                        for q in range(a.cell_start[cell], a.cell_start[cell + 1]):
                            j = a.cell_items[q]
                            if _candidate(j, i, g.leader):
                                examined += 1
                                if _d2(x, i, j) <= r2:
                                    _add_sorted(a.nbr, a.count, i, j)
    if g.leader == LEADER_ALL:
        for i in range(1, N):
            _add_sorted(a.nbr, a.count, i, 0)
    elif g.leader == LEADER_FIRST:
        _add_sorted(a.nbr, a.count, 1, 0)
    return examined


# --- connectivity --------------------------------------------------------------------------
def pinned_laplacian(nbr: np.ndarray, count: np.ndarray) -> np.ndarray:
    """L + B (n, n) of a neighbour table: L the followers' Laplacian (a_ij = 1 when follower
    i hears follower j: row i's out-degree on the diagonal), B = diag(b_i), b_i = 1 when i
    hears the leader."""
    N = len(count)
    M = np.zeros((N - 1, N - 1))
    for i in range(1, N):
        for j in nbr[i, :count[i]]:
            M[i - 1, i - 1] += 1.0
            if j != 0:
                M[i - 1, j - 1] -= 1.0
    return M


def connectivity(nbr: np.ndarray, count: np.ndarray) -> float:
    """The smallest eigenvalue of L + B (:func:`pinned_laplacian`, ``numpy.linalg.eigvalsh``)
    of the graph with every link two-way (the graph itself when undirected): > 0 exactly
    when every follower is joined to the leader; 0 for a follower cut off."""
    N = len(count)
    if N < 2:
        return 0.0
    A = np.zeros((N, N))
    for i in range(1, N):
        A[i, nbr[i, :count[i]]] = 1.0
    A = np.maximum(A, A.T)
    b = A[1:, 0]
    F = A[1:, 1:]
    M = np.diag(F.sum(axis=1) + b) - F
    return float(np.linalg.eigvalsh(M)[0])


def brute_force_rows(positions: np.ndarray, section) -> list[list[int]]:
    """The knn or range neighbours of every drone by scanning all pairs: O(N^2), the
    reference the grid's :func:`rebuild` is tested against (positions (N, 3) m)."""
    N = len(positions)
    p = np.asarray(positions, dtype=float)
    hears: list[set] = [set() for _ in range(N)]
    lead = section.leader
    for i in range(1, N):
        cand = [j for j in range(N) if j != i and (j != 0 or lead == "range")]
        d2 = []
        for j in cand:
            e = p[i] - p[j]
            d2.append(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        if section.topology == "knn":
            order = sorted(zip(d2, cand))[:min(section.k, N - 1)]
            for _, j in order:
                hears[i].add(j)
                if not section.directed and j != 0:
                    hears[j].add(i)
        else:
            r2 = section.range * section.range
            hears[i] |= {j for dd, j in zip(d2, cand) if dd <= r2}
    for i in range(1, N):
        if lead == "all" or (lead == "first" and i == 1):
            hears[i].add(0)
    return [sorted(h) for h in hears]


# --- a flight's graph, after it -------------------------------------------------------------
#: Largest formation whose neighbour table :func:`history` keeps at every change (to redraw
#: the edges); larger ones keep the edge counts only.
TABLES_KEPT_MAX = 50
#: Budget of the connectivity evaluations of a time-varying graph, in n^3 operations: at
#: every change of the table up to this cost, else at that many changes spread evenly over
#: the flight (the first always), at most :data:`CONNECTIVITY_SAMPLES_MAX`.
CONNECTIVITY_BUDGET = 2e10
CONNECTIVITY_SAMPLES_MAX = 200


class GraphHistory(NamedTuple):
    """Who heard whom over a flight (:func:`history`).

    Attributes
    ----------
    edges : (T,) int, the links heard at each control update (sum of the followers'
        neighbour counts; the leader counts as a neighbour of each follower hearing it).
    changes : (C,) int, the updates at which the table changed (0 first).
    tables : the neighbour table (nbr, count) at each change, for formations of at most
        :data:`TABLES_KEPT_MAX` followers (else empty).
    connectivity_at : (E,) int, the updates whose connectivity was evaluated (all changes,
        or a sample of them: :data:`CONNECTIVITY_BUDGET`).
    connectivity : (E,) the smallest eigenvalue of L + B there (:func:`connectivity`).
    isolated : {follower index: first update at which it heard nobody}.
    """

    edges: np.ndarray
    changes: np.ndarray
    tables: list
    connectivity_at: np.ndarray
    connectivity: np.ndarray
    isolated: dict


@kernel
def _same_table(nbr, count, nbr_b, count_b):
    """Whether two neighbour tables list the same neighbours (padding ignored): O(N k)."""
    for i in range(count.shape[0]):
        if count[i] != count_b[i]:
            return False
        for q in range(count[i]):
            if nbr[i, q] != nbr_b[i, q]:
                return False
    return True


def history(section, state: np.ndarray) -> GraphHistory:
    """The graph of a flight from its logged true states (T, N, 12): the same tables the
    loop flew (a static topology's, or :func:`rebuild` of each row's positions for knn and
    range). Rows with a non-finite position (a diverged flight's last) keep the table
    before them."""
    T, N = state.shape[:2]
    arrays = graph_arrays(section, N)
    params = graph_params(section)
    edges = np.zeros(T, dtype=np.int64)
    changes: list[int] = []
    tables: list = []
    isolated: dict[int, int] = {}
    last = None
    for k in range(T if params.dynamic else min(T, 1)):
        if params.dynamic:
            x = np.ascontiguousarray(state[k])
            if not np.isfinite(x[:, [6, 8, 10]]).all():
                edges[k:] = edges[k - 1] if k else 0
                break
            rebuild(x, params, arrays)
        count = arrays.count
        edges[k] = int(count[1:].sum())
        if last is None or not _same_table(arrays.nbr, count, *last):
            last = (arrays.nbr.copy(), count.copy())
            changes.append(k)
            if N - 1 <= TABLES_KEPT_MAX:
                tables.append(last)
            for i in np.flatnonzero(count[1:] == 0) + 1:
                isolated.setdefault(int(i), k)
    if not params.dynamic:
        edges[:] = edges[0] if T else 0
    changes_a = np.array(changes, dtype=np.int64)
    n = max(N - 1, 1)
    budget = max(1, min(CONNECTIVITY_SAMPLES_MAX, int(CONNECTIVITY_BUDGET / n**3)))
    pick = (np.arange(len(changes_a)) if len(changes_a) <= budget else
            np.unique(np.linspace(0, len(changes_a) - 1, budget).round().astype(int)))
    at = changes_a[pick]
    values = []
    for k in at:
        if params.dynamic:
            rebuild(np.ascontiguousarray(state[k]), params, arrays)
        values.append(connectivity(arrays.nbr, arrays.count))
    return GraphHistory(edges=edges, changes=changes_a, tables=tables, connectivity_at=at,
                        connectivity=np.array(values, dtype=float), isolated=isolated)
