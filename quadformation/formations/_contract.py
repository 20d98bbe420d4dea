"""Stand-ins for the formation seam's declarations (SEAM.md), until the seam's branch is
merged: :class:`Formation`, :class:`CompiledFormation` and :func:`leader_entries` as the
contract states them. Replaced by ``quadformation.formations`` and
``quadformation.formations.base`` at the merge."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from quadformation.jit import kernel


@dataclass(frozen=True)
class Formation:
    name: str
    build: Callable[[Any], Any]
    sections: Mapping[str, type] = field(default_factory=dict)
    doc: str = ""
    package: str = ""


@dataclass(frozen=True)
class CompiledFormation:
    name: str
    update: Callable
    params: NamedTuple
    state_size: int = 0
    initial_state: Any = None

    def new_state(self, n_drones: int) -> np.ndarray:
        s = np.zeros((n_drones, self.state_size))
        if self.initial_state is not None and self.state_size:
            s[:] = self.initial_state
        return s


@kernel
def leader_entries(i, x, nbr, ref):
    hears = False
    for q in range(nbr.shape[0]):
        if nbr[q] == 0:
            hears = True
    if hears:
        for j in range(12):
            ref[j] = x[0, j]
    else:
        for j in range(12):
            ref[j] = 0.0
        ref[4] = x[i, 4]
        for j in (6, 7, 8, 9, 10, 11):
            ref[j] = x[i, j]
    return hears
