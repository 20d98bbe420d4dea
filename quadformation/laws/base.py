"""The controller seam: one small protocol that every control law follows.

The closed loop (:mod:`quadformation.loop`) does not know which law it runs. A controller
hands it a :class:`CompiledLaw`: a per-drone kernel (:func:`quadformation.jit.kernel`) with
the signature::

    update(params, state, x, ref, thrust_ff, u, log) -> None

=========== ============================================================================
params      the law's constants, a ``typing.NamedTuple`` (compiled as a typed tuple)
state       (state_size,) float array: the law's memory of this drone between updates
            (integrators, filters); updated in place. Zero-length for stateless laws.
x           (12,) the paper state the drone *measures* (Eq. 5 order, rad, rad/s, m, m/s)
ref         (12,) the full-state reference it tracks (same order)
thrust_ff   N, m z_ddot of the reference (0 when feedforward is off)
u           (4,) out: commands u1 N (total thrust), u2 N, u3 N (roll and pitch force
            differences), u4 N m (yaw torque), before the mixer and its saturation
log         (log_size,) out: what the law wants logged per update (the PDC: its rule
            activations mu); named by ``log_name``
=========== ============================================================================

The PDC (:mod:`quadformation.laws.pdc.law`, also the single-LQR baseline) and the cascaded PID
(:mod:`quadformation.laws.pid.law`) are implementations. A new law is one module: a params
NamedTuple, an ``update`` kernel and a class with a ``law()`` method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Protocol

import numpy as np

from quadformation.jit import kernel

#: Control laws by their scenario name (``control.law``).
LAWS = ("pdc", "lqr", "pid")


@dataclass(frozen=True)
class CompiledLaw:
    """What the closed loop needs of a control law.

    Attributes
    ----------
    name : "pdc", "lqr", "pid", ...
    update : the per-drone kernel (signature in the module docstring).
    params : NamedTuple of the law's constants.
    state_size : per-drone state entries (0: stateless).
    log_name : name of the per-update log the law writes ("mu" for the PDC).
    log_size : entries of that log per drone and update.
    initial_state : (state_size,) the state each drone starts with (zeros by default).
    """

    name: str
    update: Callable
    params: NamedTuple
    state_size: int
    log_name: str
    log_size: int
    initial_state: Any = None

    def new_state(self, n_drones: int) -> np.ndarray:
        """(N, state_size) fresh per-drone states."""
        s = np.zeros((n_drones, self.state_size))
        if self.initial_state is not None and self.state_size:
            s[:] = self.initial_state
        return s


class Controller(Protocol):
    """Anything the closed loop can fly: it says which compiled law it runs."""

    name: str

    def law(self) -> CompiledLaw: ...


@dataclass(frozen=True)
class ControlOutput:
    """What a law asks for, before the mixer.

    Attributes
    ----------
    u : (N, 4) commands (u1 N, u2 N, u3 N, u4 N m).
    log : (N, log_size) the law's per-update log (the PDC's rule activations mu).
    """

    u: np.ndarray
    log: np.ndarray

    @property
    def mu(self) -> np.ndarray:
        """The PDC's name for its log: rule activations (N, r)."""
        return self.log


@kernel(cache=False)
def _law_rows(update, params, state, x, ref, thrust_ff, u, log):
    for i in range(x.shape[0]):
        update(params, state[i], x[i], ref[i], thrust_ff, u[i], log[i])


def command(controller: Controller, x: np.ndarray, x_ref: np.ndarray, *,
            thrust_ff: float = 0.0, state: np.ndarray | None = None) -> ControlOutput:
    """Run a controller's compiled law once for a batch of drones (NumPy in, NumPy out).

    Parameters
    ----------
    x, x_ref : (N, 12) states and references.
    thrust_ff : N, reference thrust feedforward (same for all drones).
    state : (N, state_size) law states, updated in place (fresh zeros if None).
    """
    law = controller.law()
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=float)
    ref = np.ascontiguousarray(np.broadcast_to(x_ref, x.shape), dtype=float)
    n = len(x)
    if state is None:
        state = law.new_state(n)
    u = np.empty((n, 4))
    log = np.empty((n, law.log_size))
    _law_rows(law.update, law.params, state, x, ref, float(thrust_ff), u, log)
    return ControlOutput(u=u, log=log)
