"""The ``[graph]`` section: who hears whom (the communication graph of the formation layer).

The strategy reads its neighbours; the graph decides who they are. The default, complete,
is the paper's: every follower hears the leader and every other follower.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadformation.config.fields import Section, key

#: Topologies: complete (the paper's), ring and path over the followers in index order,
#: star (the leader only), knn (each follower's k nearest), range (every drone within
#: ``range`` m, time-varying with the positions), edges (an explicit list).
TOPOLOGIES = ("complete", "ring", "path", "star", "knn", "range", "edges")
#: Which followers hear the leader: all; by the graph's own rule (knn, range: the leader
#: is a candidate like any follower); first (follower 1 only); listed (edges: the pairs
#: that name drone 0 only).
LEADER_RULES = ("all", "range", "first", "listed")
#: Topologies rebuilt every control update from the drones' true positions.
DYNAMIC = ("knn", "range")


@dataclass(frozen=True)
class GraphSection(Section):
    table = "graph"

    topology: str = key("complete", "-", "who hears whom: complete (every follower hears every "
                        "other and the leader; the paper's), ring / path (followers in index "
                        "order, cyclic or not), star (the leader only), knn (the k nearest, "
                        "rebuilt every control update), range (every drone within `range`, "
                        "rebuilt every control update), edges (the `edges` list)", kind="str",
                        choices=TOPOLOGIES)
    k: int = key(6, "-", "knn: neighbours per follower", kind="int", gt=0)
    range: float = key(3.0, "m", "range: largest distance at which a drone is heard", gt=0)
    edges: list = key([], "-", "edges: pairs [i, j] of drone indices (0 the leader, 1..n the "
                      "followers): i hears j (and j hears i unless directed)", kind="pairs")
    directed: bool = key(False, "-", "ring, path, knn, edges: keep the direction (i hears its "
                         "predecessor on a ring or path, its own k nearest, j of [i, j]) "
                         "instead of making every link two-way", kind="bool")
    leader: str = key("all", "-", "which followers hear the leader: all, range (knn / range: "
                      "by the same rule as the others), first (follower 1 only), listed "
                      "(edges: the pairs naming drone 0)", kind="str", choices=LEADER_RULES)

    def check(self) -> None:
        if self.leader == "range" and self.topology not in DYNAMIC:
            self.fail(("leader", "topology"), f"[graph] leader = 'range' picks the leader by "
                      f"the knn or range rule; topology = {self.topology!r} has none: use "
                      "leader = 'all' or 'first', or topology = 'knn' or 'range'")
        if self.leader == "listed" and self.topology != "edges":
            self.fail(("leader", "topology"), "[graph] leader = 'listed' reads the edges list "
                      "(topology = 'edges')")
        if self.topology == "edges" and not self.edges:
            self.fail(("edges", "topology"), "[graph] topology = 'edges' needs an edges list "
                      "of [i, j] pairs")
        if self.edges and self.topology != "edges":
            self.fail(("edges", "topology"), f"[graph] edges is read only with topology = "
                      f"'edges' (topology is {self.topology!r})")
        for i, j in self.edges:
            if i == j:
                self.fail(("edges",), f"[graph] edges [{i}, {j}]: a drone does not hear itself")
            if i == 0 and self.directed:
                self.fail(("edges",), f"[graph] edges [{i}, {j}]: the leader (0) flies its own "
                          "path and hears nobody; write [j, 0] for a follower hearing it")
