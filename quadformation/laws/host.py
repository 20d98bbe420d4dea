"""Control laws in plain Python: called once per control update, vectorized over drones.

A host law needs no numba. Give the loop any object with an ``update`` method (or a plain
function of the same signature, wrapped by :func:`as_host_law`)::

    update(t, x, ref, thrust_ff) -> u            # or (u, log)

=========== ============================================================================
t           s, the control update's time
x           (N, 12) the states the drones *measure* (Eq. 5 order: phi, dphi, theta,
            dtheta, psi, dpsi, x, dx, y, dy, z, dz; rad, rad/s, m, m/s), leader first;
            read-only
ref         (N, 12) each drone's full-state reference (same order); read-only
thrust_ff   N, m z_ddot of the leader's reference (0 when feedforward is off)
u           (N, 4) returned: u1 N (total thrust), u2 N, u3 N (roll and pitch force
            differences), u4 N m (yaw torque), before the mixer and its saturation
log         (N, log_size) returned with u when ``log_size`` > 0: what it logs per update
=========== ============================================================================

Optional attributes and methods: ``name`` (what results call the law, default "host"),
``log_name`` and ``log_size`` (default "law", 0), ``reset(n_drones, dt)`` (called before
each flight; keep the law's memory on the object). Everything else -- disturbances,
sensors, links, logs, metrics, video, sweeps, divergence checks -- works as for the
built-in laws: the loop runs the same sensing and actuation kernels around the call
(:func:`quadformation.loop.sense_step`, :func:`quadformation.loop.actuate_step`).

A command of the wrong shape or with a non-finite entry ends the flight as diverged,
naming the law, the drone and the update.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np


class HostLaw:
    """Base of a plain-Python law (subclassing is optional: any object with ``update``).

    Attributes
    ----------
    name : what results and logs call the law.
    log_name, log_size : name and per-drone width of what ``update`` also returns.
    """

    name: str = "host"
    log_name: str = "law"
    log_size: int = 0

    def reset(self, n_drones: int, dt: float) -> None:
        """Called before each flight with the number of drones (leader first) and the
        control period, s."""

    def update(self, t: float, x: np.ndarray, ref: np.ndarray, thrust_ff: float):
        """Commands u (N, 4) for measured states x (N, 12) and references ref (N, 12)."""
        raise NotImplementedError


@dataclass
class _FunctionLaw(HostLaw):
    fn: Callable = None
    name: str = "host"
    log_name: str = "law"
    log_size: int = 0

    def update(self, t, x, ref, thrust_ff):
        return self.fn(t, x, ref, thrust_ff)


def as_host_law(obj: Any, *, name: str | None = None) -> Any:
    """A host law from an object with ``update`` or from a plain function."""
    if hasattr(obj, "update") and callable(obj.update):
        return obj
    if callable(obj):
        try:
            inspect.signature(obj).bind(0.0, None, None, 0.0)
        except TypeError:
            raise TypeError(f"law function {getattr(obj, '__name__', obj)!r} must take "
                            "(t, x, ref, thrust_ff)") from None
        return _FunctionLaw(fn=obj, name=name or getattr(obj, "__name__", "host"))
    raise TypeError(f"law={obj!r}: expected a controller with law(), an object with "
                    "update(t, x, ref, thrust_ff), or such a function")


def as_controller(obj: Any, *, name: str | None = None) -> Any:
    """What flies ``obj``: a compiled controller (one with ``law()``) as it is, anything else
    as a host law (:func:`as_host_law`; TypeError for what cannot be a law)."""
    return obj if hasattr(obj, "law") else as_host_law(obj, name=name)


def is_host_law(obj: Any) -> bool:
    """True for what the host path flies (no compiled ``law()``)."""
    return not hasattr(obj, "law") and (hasattr(obj, "update") or callable(obj))


def law_name(obj: Any) -> str:
    return str(getattr(obj, "name", None) or "host")


def log_size_of(obj: Any) -> int:
    return int(getattr(obj, "log_size", 0) or 0)


class BadCommand(Exception):
    """A host law's command that cannot be flown: the flight ends as diverged."""

    def __init__(self, drone: int, text: str):
        super().__init__(text)
        self.drone = drone


def raised(exc: BaseException) -> str:
    """``Type: text (file.py:LINE, in function)`` of an exception: where a law's own code
    raised it, for a flight that ends on it instead of a traceback."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    where = (f" ({Path(frames[-1].filename).name}:{frames[-1].lineno}, in {frames[-1].name})"
             if frames else "")
    text = str(exc).strip().replace("\n", " ")
    return f"{type(exc).__name__}{': ' + text[:300] if text else ''}{where}"


def _is_command(obj: Any, n: int) -> bool:
    """``obj`` has the (n, 4) shape of a command (a ragged list has none)."""
    try:
        return np.shape(obj) == (n, 4)
    except ValueError:
        return False


def checked_command(out: Any, n: int, log_size: int, who: str, k: int
                    ) -> tuple[np.ndarray, np.ndarray | None]:
    """(u (N, 4), log (N, log_size) or None) of a host law's return, checked.

    Raises
    ------
    BadCommand
        naming the law, the update and (for a non-finite entry) the drone.
    """
    log = None
    if isinstance(out, tuple) and len(out) == 2 and (log_size or _is_command(out[0], n)):
        if not log_size:
            raise BadCommand(-1, f"control law {who!r} returned (u, log) at update {k} but "
                             "has log_size = 0: give it a log_size (the log's width), or "
                             "return u alone")
        out, log = out
    try:
        u = np.asarray(out)
        if np.iscomplexobj(u):  # a float cast would drop the imaginary part with a warning
            raise BadCommand(-1, f"control law {who!r} returned complex commands at update "
                             f"{k}; expected a real ({n}, 4) array")
        u = np.asarray(u, dtype=float)
    except (TypeError, ValueError):  # not numbers, or ragged
        raise BadCommand(-1, f"control law {who!r} returned {type(out).__name__}, not a "
                         f"({n}, 4) array of commands, at update {k}") from None
    if u.shape != (n, 4):
        raise BadCommand(-1, f"control law {who!r} returned a command of shape {u.shape} "
                         f"at update {k}; expected ({n}, 4): u1-u4 for each of {n} drones")
    bad = ~np.isfinite(u).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise BadCommand(i, f"got the non-finite command {u[i].tolist()} from control law "
                         f"{who!r} at update {k}")
    if log_size:
        log = np.asarray(log, dtype=float) if log is not None else None
        if log is None:
            raise BadCommand(-1, f"control law {who!r} has log_size = {log_size} but returned "
                             f"no ({n}, {log_size}) log with its command at update {k}; return "
                             "(u, log)")
        if log.shape != (n, log_size):
            raise BadCommand(-1, f"control law {who!r} returned a log of shape {log.shape} at "
                             f"update {k}; its log_size = {log_size} asks for ({n}, {log_size})")
    return u, log
