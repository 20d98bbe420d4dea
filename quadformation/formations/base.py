"""The formation seam: one small protocol that every formation strategy follows.

The closed loop (:mod:`quadformation.loop`) does not know which strategy it runs. A
strategy hands it a :class:`CompiledFormation`: a per-follower kernel
(:func:`quadformation.jit.kernel`) with the signature::

    update(params, i, t, x, nbr, state, ref) -> None

=========== ============================================================================
params      the strategy's constants, a ``typing.NamedTuple`` (compiled as a typed tuple)
i           int, the follower, 1..n (row 0 is the leader)
t           float, s, the control time of this update (for shape schedules)
x           (N, 12) the paper states follower i has (Eq. 5 order, rad, rad/s, m, m/s):
            row i its own *measured* state; the rows listed in ``nbr`` as its links
            delivered them (``[links]`` delay and loss, per edge); every other row is
            undefined and must not be read
nbr         (m,) int64, follower i's neighbours in ascending order (``[graph]``); holds 0
            when i hears the leader
state       (state_size,) float: the strategy's memory of this follower between updates,
            updated in place; zero-length for stateless strategies
ref         (12,) out: the follower's full reference in the paper's state order
=========== ============================================================================

The literature's laws are written for integrator agents; a strategy turns its output into
the reference the follower's law tracks. The paper's own way (potential fields, Fig. 5):
position reference = own position + displacement, every other entry the leader's state
(:func:`leader_entries`). A new strategy is a params NamedTuple, an ``update`` kernel and a
``build(scenario)`` returning a :class:`CompiledFormation`, declared as a
:class:`~quadformation.config.strategies.Formation` (docs/extending.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np

from quadformation.jit import kernel


@dataclass(frozen=True)
class CompiledFormation:
    """What the closed loop needs of a formation strategy.

    Attributes
    ----------
    name : "potential", "offsets", ...
    update : the per-follower kernel (signature in the module docstring).
    params : NamedTuple of the strategy's constants.
    state_size : per-follower state entries (0: stateless).
    initial_state : (state_size,) or (N, state_size), the state each follower starts with
        (zeros by default).
    """

    name: str
    update: Callable
    params: NamedTuple
    state_size: int = 0
    initial_state: Any = None

    def new_state(self, n_drones: int) -> np.ndarray:
        """(N, state_size) fresh per-drone states (row 0, the leader's, unused)."""
        s = np.zeros((n_drones, self.state_size))
        if self.initial_state is not None and self.state_size:
            s[:] = self.initial_state
        return s


@kernel
def hears_leader(nbr):
    """True when the neighbour list nbr (m,) (ascending) holds the leader, 0."""
    return nbr.shape[0] > 0 and nbr[0] == 0


@kernel
def leader_entries(i, x, nbr, ref):
    """Fill ref (12,) with what follower i tracks besides the strategy's own entries.

    Eq. (27): with the leader heard (0 in nbr), the leader's state x[0] as it arrived
    (attitude, rates, velocity; the position entries too, which the caller overwrites);
    otherwise a level attitude at the follower's own heading, zero rates, and the
    follower's own position and velocity (hold what it does).
    """
    if hears_leader(nbr):
        for j in range(12):
            ref[j] = x[0, j]
        return
    for j in range(12):
        ref[j] = 0.0
    ref[4] = x[i, 4]
    for j in (6, 7, 8, 9, 10, 11):
        ref[j] = x[i, j]


def complete_neighbours(n_drones: int) -> tuple[np.ndarray, np.ndarray]:
    """The complete graph's table: every follower hears the leader and every other
    follower, ``nbr`` (N, N - 1) int64 and ``count`` (N,) int64 (row 0, the leader's,
    empty)."""
    N = int(n_drones)
    nbr = np.zeros((N, max(N - 1, 1)), dtype=np.int64)
    count = np.zeros(N, dtype=np.int64)
    for i in range(1, N):
        row = [j for j in range(N) if j != i]
        nbr[i, :len(row)] = row
        count[i] = len(row)
    return nbr, count
