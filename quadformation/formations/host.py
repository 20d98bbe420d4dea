"""Formation strategies in plain Python: called once per control update, between the same
compiled kernels the loop runs (as :mod:`quadformation.laws.host` does for laws).

A host strategy needs no numba. Give ``Formation(build=...)`` a ``build`` that returns an
object with an ``update`` method (subclassing :class:`HostFormation` is optional)::

    update(t, x, nbr) -> ref

=========== ============================================================================
t           s, the control update's time
x           (N, N, 12): x[i] the paper states follower i has (Eq. 5 order): row i its own
            measured state, the rows of its neighbours as their links delivered them
            (``[links]``, per edge), every other row NaN; x[0] (the leader's) all NaN;
            read-only
nbr         list of N int64 arrays: nbr[i] follower i's neighbours (``[graph]``),
            ascending, 0 the leader; nbr[0] empty
ref         (n, 12) returned: the followers' references (follower i in row i - 1)
=========== ============================================================================

Optional: ``name`` (default "host"), ``reset(n_drones, dt)`` (called before each flight;
keep the strategy's memory on the object). A reference of the wrong shape or with a
non-finite entry ends the flight as diverged, naming the strategy and the update. Host
strategies fly single runs (and sweeps one sample at a time); batched worlds and the
learning environments fly compiled ones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.jit import kernel


class HostFormation:
    """Base of a plain-Python strategy (any object with ``update`` will do)."""

    name: str = "host"

    def reset(self, n_drones: int, dt: float) -> None:
        """Called before each flight with the number of drones (leader first) and the
        control period, s."""

    def update(self, t: float, x: np.ndarray, nbr: list) -> np.ndarray:
        """References (n, 12) of the followers from what each has, x (N, N, 12)."""
        raise NotImplementedError


def is_host_formation(obj) -> bool:
    return not isinstance(obj, CompiledFormation) and callable(getattr(obj, "update", None))


class _Nothing(NamedTuple):
    unused: float = 0.0


@kernel
def leave_reference(p, i, t, x, nbr, state, ref):
    """The compiled loop's formation kernel around a host strategy: it writes nothing (the
    host strategy writes the followers' references after the sensing)."""
    return


#: What the compiled kernels fly while a host strategy makes the references.
PLACEHOLDER = CompiledFormation(name="host", update=leave_reference, params=_Nothing())


class BadReference(ValueError):
    """A host strategy's references that cannot be flown."""


def references(strategy, k: int, t: float, c, tab, log) -> None:
    """Row k of the followers' references, from the host ``strategy``: each follower's view
    of the others (its own row and its neighbours' through their links), the strategy's
    ``update``, its output checked and written into ``log.ref[k, 1:]``.

    Raises
    ------
    BadReference
        naming the strategy and the update, when its output is not (n, 12) and finite.
    """
    measured = log.measured if c.sensors_on else log.state
    nbr_t, count = tab.graph.nbr, tab.graph.count
    N = len(count)
    x = np.full((N, N, 12), np.nan)
    nbr = [np.array(nbr_t[i, :count[i]]) for i in range(N)]
    nbr[0] = np.zeros(0, dtype=np.int64)
    for i in range(1, N):
        rows = np.concatenate([[i], nbr[i]]).astype(np.int64)
        src = tab.links[k, i, rows] if c.links_on else np.full(len(rows), k)
        x[i, rows] = measured[src, rows]
    x.flags.writeable = False
    name = getattr(strategy, "name", "host")
    ref = np.asarray(strategy.update(float(t), x, nbr), dtype=float)
    if ref.shape != (N - 1, 12):
        raise BadReference(f"formation strategy {name!r} returned references of shape "
                           f"{ref.shape} at update {k}; expected ({N - 1}, 12)")
    if not np.isfinite(ref).all():
        who = int(np.flatnonzero(~np.isfinite(ref).all(axis=1))[0]) + 1
        raise BadReference(f"formation strategy {name!r} returned a non-finite reference "
                           f"for follower {who} at update {k}")
    log.ref[k, 1:] = ref
