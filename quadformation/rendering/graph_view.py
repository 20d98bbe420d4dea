"""The communication graph as a video draws it, rebuilt from what a run logged
(:func:`graph_view`): the pairs of drones linked at some update, how well each link carried
its packets over the last :data:`FADE_SECONDS`, and the pinned connectivity lambda2.

What a saved run keeps is enough: the ``[graph]`` table is a function of the drones' true
positions (knn, range), which the state log holds, or a fixed table; the ``[links]`` table
of which packet each receiver used is drawn again from the scenario's seed (its own random
stream, as the flight drew it). The graph itself is
:func:`quadformation.formations.graph.history`: the tables the loop flew.

An edge's *strength* at a control update is the share of the last :data:`FADE_SECONDS`'
updates at which it carried a fresh packet: the link was in the table and, with ``[links]``
on, the receiver got the packet sent ``delay`` ago (not a lost one's stand-in). A link the
range or the k-nearest rule drops, or whose packets are lost, fades out over that time; a
lossy link (20 % loss) reads fainter than a clean one. A two-way link is the mean of its
two directions. The video draws an edge with an opacity rising with its strength and not
at all at strength 0.

This module imports nothing heavy at its top (the renderer stays free of numba): the graph
is rebuilt only when a run has a graph or links to show.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: s, the span over which an edge's strength is averaged: a lost edge fades out in it.
FADE_SECONDS = 0.5


@dataclass(frozen=True)
class GraphView:
    """A flight's communication graph at every logged control update.

    Attributes
    ----------
    topology : the ``[graph] topology`` (HUD label).
    pairs : (E, 2) int64, drone indices a < b (0 the leader) of every pair linked at some
        update; with the paper's complete graph (``leader_only``), the leader's links only.
    strength : (T, E) float32 in [0, 1], each pair's strength at each log row (module
        docstring); 0: not drawn.
    edges : (T,) int64, the pairs linked in the table at each row (either way); -1: not
        counted (a formation too large to draw, :func:`graph_view`).
    connectivity : (T,) float, lambda2 of the table at each row: the smallest eigenvalue
        of L + B (:func:`quadformation.formations.graph.connectivity`); 0 when a follower is
        cut off from the leader.
    leader_only : the graph is the default complete one (shown only because ``[links]``
        is on): the video keeps today's leader-follower links, fading with their packets,
        and the HUD shows no lambda2 (it is 1, whatever the flight).
    """

    topology: str
    pairs: np.ndarray
    strength: np.ndarray
    edges: np.ndarray
    connectivity: np.ndarray
    leader_only: bool = False

    @property
    def shows_connectivity(self) -> bool:
        return not self.leader_only


def is_default_graph(section) -> bool:
    """Whether a ``[graph]`` section is the default (the paper's complete graph)."""
    return section == type(section)()


def _pair_index(tables, leader_only: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs linked in any of ``tables`` (nbr, count), and for each table and pair
    whether a hears b and whether b hears a: ((E, 2), (C, E) bool, (C, E) bool)."""
    N = len(tables[0][1])
    hears = np.zeros((len(tables), N, N), dtype=bool)  # [c, i, j]: i hears j in table c
    for c, (nbr, count) in enumerate(tables):
        rows = np.repeat(np.arange(N), count)
        cols = np.concatenate([nbr[i, :count[i]] for i in range(N)])
        hears[c, rows, cols] = True
    if leader_only:
        hears[:, :, 1:] = False
    a, b = np.nonzero(np.triu((hears | hears.transpose(0, 2, 1)).any(axis=0), k=1))
    return np.stack([a, b], axis=1).astype(np.int64), hears[:, a, b], hears[:, b, a]


def _fresh(sc, T: int, N: int, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, E) bool each, whether a's packet from b and b's packet from a at each update is
    the one sent ``delay`` ago (all True with ``[links]`` off)."""
    if not sc.links.active:
        every = np.ones((T, len(pairs)), dtype=bool)
        return every, every
    from quadformation.disturbances import delay_samples, feature_generators, link_table
    from quadformation.scenario import control_updates

    dt = 1.0 / sc.sim.control_rate
    # drawn for the whole flight, as the loop drew it (a shorter log is its first rows)
    table = link_table(sc.links, max(control_updates(sc), T), N,
                       feature_generators(sc.seed)["links"], dt=dt)[:T]
    lag = np.full((N, N), delay_samples(sc.links.neighbour_delay, dt, key="neighbour_delay"))
    lag[:, 0] = delay_samples(sc.links.leader_delay, dt, key="leader_delay")
    lag[0, :] = 0  # the leader hears nobody: its row is the current states
    a, b = pairs[:, 0], pairs[:, 1]
    k = np.arange(T)[:, None]
    return table[:, a, b] == k - lag[a, b], table[:, b, a] == k - lag[b, a]


def graph_view(scenario, state: np.ndarray) -> GraphView | None:
    """The :class:`GraphView` of a flight of ``scenario`` from its logged true states
    (T, N, 12), or None when there is nothing to add to today's video: the default
    complete graph without ``[links]`` (or with it, in a formation of more than
    :data:`~quadformation.formations.graph.TABLES_KEPT_MAX` followers).

    A formation of more than TABLES_KEPT_MAX followers on another graph gets no pairs
    (too many edges to draw, and no leader-follower links either: they are not its
    graph), ``edges`` of -1 (not counted) and lambda2 where
    :func:`~quadformation.formations.graph.history` evaluated it, held until the next."""
    sc = scenario
    leader_only = is_default_graph(sc.graph)
    state = np.asarray(state)
    T, N = state.shape[:2]
    if (leader_only and not sc.links.active) or N < 2 or T < 1:
        return None
    from quadformation.formations.graph import TABLES_KEPT_MAX, connectivity, history

    if N - 1 > TABLES_KEPT_MAX and leader_only:
        return None
    hist = history(sc.graph, state)
    if not len(hist.changes):  # not one finite row to build a table from
        return None
    if N - 1 > TABLES_KEPT_MAX:
        at = np.searchsorted(hist.connectivity_at, np.arange(T), side="right") - 1
        conn = (hist.connectivity[np.maximum(at, 0)] if len(hist.connectivity)
                else np.full(T, np.nan))
        return GraphView(topology=str(sc.graph.topology), pairs=np.zeros((0, 2), np.int64),
                         strength=np.zeros((T, 0), np.float32),
                         edges=np.full(T, -1, np.int64), connectivity=conn)
    table_of_row = np.searchsorted(hist.changes, np.arange(T), side="right") - 1
    pairs, ab, ba = _pair_index(hist.tables, leader_only)
    fresh_ab, fresh_ba = _fresh(sc, T, N, pairs)
    on_ab = ab[table_of_row] & fresh_ab
    on_ba = ba[table_of_row] & fresh_ba
    ways = np.maximum(ab.any(axis=0).astype(np.float32) + ba.any(axis=0), 1.0)
    on = (on_ab.astype(np.float32) + on_ba) / ways  # (T, E)
    window = max(1, int(round(FADE_SECONDS * sc.sim.control_rate)))
    total = np.concatenate([np.zeros((1, len(pairs))), np.cumsum(on, axis=0, dtype=float)])
    rows = np.arange(T)
    lo = np.maximum(rows + 1 - window, 0)
    strength = ((total[rows + 1] - total[lo]) / (rows + 1 - lo)[:, None]).astype(np.float32)
    linked = (ab | ba).sum(axis=1)
    conn = np.array([connectivity(nbr, count) for nbr, count in hist.tables], dtype=float)
    return GraphView(topology=str(sc.graph.topology), pairs=pairs,
                     strength=np.clip(strength, 0.0, 1.0), edges=linked[table_of_row],
                     connectivity=conn[table_of_row], leader_only=leader_only)
