"""Every follower's reference from NumPy: a strategy's kernel run over a batch (the
formation layer outside the loop, for tests, notebooks and benchmarks)."""

from __future__ import annotations

import numpy as np

from quadformation.formations.base import CompiledFormation, complete_neighbours
from quadformation.formations.builtin import compile_config
from quadformation.jit import kernel
from quadformation.layout import NX


@kernel(cache=False)
def _follower_rows(update, params, t, x, nbr, count, state, out):
    for i in range(1, x.shape[0]):
        update(params, i, t, x, nbr[i, :count[i]], state[i], out[i - 1])


class FollowerReferences:
    """Every follower's 12-state reference from the current states (NumPy in, NumPy out).

    Parameters
    ----------
    strategy : a :class:`CompiledFormation`, or a
        :class:`~quadformation.config.formation.FormationConfig` of a built-in mode
        (potential, offsets).
    n_followers : int.
    graph : (nbr (N, K), count (N,)) neighbour table; the complete graph by default.
    """

    def __init__(self, strategy, n_followers: int, *, graph=None):
        if not isinstance(strategy, CompiledFormation):
            strategy = compile_config(strategy, n_followers)
        self.strategy = strategy
        self.n = int(n_followers)
        self.graph = complete_neighbours(1 + self.n) if graph is None else graph
        #: the strategy's constants (the loop's ``LoopConstants.formation``)
        self.constants = strategy.params
        self.state = strategy.new_state(1 + self.n)

    def __call__(self, x: np.ndarray, out: np.ndarray | None = None, *,
                 t: float = 0.0) -> np.ndarray:
        """References (n, 12) of followers given all states x (1 + n, 12), leader first."""
        ref = np.zeros((self.n, NX)) if out is None else out
        nbr, count = self.graph
        _follower_rows(self.strategy.update, self.constants, float(t),
                       np.ascontiguousarray(x, dtype=float), nbr, count, self.state, ref)
        return ref
