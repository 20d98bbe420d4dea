"""MuJoCo's own ``mj_step``, callable from compiled code.

The closed loop runs whole stretches of control updates and physics steps inside one
compiled call (:func:`quadformation.loop.fly_chunk`), so it calls the C function
``void mj_step(const mjModel* m, mjData* d)`` of the ``libmujoco`` that the ``mujoco``
package ships and has already loaded (the same library, the same process-wide state),
with the ``_address`` of the Python ``MjModel`` and ``MjData``. It is the very function
``mujoco.mj_step`` calls; ``mujoco.mj_step(m, d, n)`` is n calls of it.

:data:`untimed` turns MuJoCo's stage timers off while a flight's compiled code runs. The
``mujoco`` package sets a steady clock as MuJoCo's timer callback ``mjcb_time`` (mujoco 4.2
when it is imported; 3.5 to 3.12 when it makes an ``MjData`` and none is set), and
``mj_step`` then reads the clock about thirty times per step to time its stages in
``mjData.timer``, which nothing here reads: a microsecond per step, more than the whole bare
step of a 4-drone world (docs/performance.md). The timers only count and time; no state
depends on them, so a flight is the same to the bit with them off.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading

import mujoco

from quadformation.errors import QuadformationError

_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")


def _library() -> ctypes.CDLL:
    folder = os.path.dirname(mujoco.__file__)
    for pattern in _PATTERNS:
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise QuadformationError(
        f"MuJoCo's library was not found beside the mujoco package ({folder}; looked for "
        f"{', '.join(_PATTERNS)}); reinstall mujoco from PyPI")


_lib = _library()
#: void mj_step(const mjModel* m, mjData* d): one physics step.
mj_step = _lib.mj_step
mj_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
mj_step.restype = None


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """The C addresses of a model and its data, as :data:`mj_step` takes them."""
    return int(model._address), int(data._address)


class _NoTimer:
    """Stands in for the callback's pointer where the library does not export it."""

    value = None


def _timer_pointer():
    """MuJoCo's process-wide timer callback, ``mjtNum (*mjcb_time)(void)``."""
    try:
        return ctypes.c_void_p.in_dll(_lib, "mjcb_time")
    except ValueError:  # not exported by this build: nothing to turn off
        return _NoTimer()


_timer = _timer_pointer()


class _Untimed:
    """``with untimed:`` MuJoCo's ``mjcb_time`` is NULL inside; after it, the callback is the
    one the process had before (the ``mujoco`` package's clock, or one a user set), or, if
    ``mujoco.set_mjcb_time`` was called meanwhile (by a host law, or on another thread), the
    one that call set. Nested and concurrent uses (threads) share one saving, given back when
    the last one leaves; a process forked inside one gets it back at once. Only
    ``mjData.timer`` sees the difference: its durations stay zero (its counts still count).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._inside = 0
        self._saved: int | None = None  # the C pointer found on the first entry
        self._set: object = None  # what mujoco.get_mjcb_time() returned then

    def __enter__(self) -> None:
        with self._lock:
            if self._inside == 0:
                self._saved, self._set = _timer.value, _registered()
            # cleared at every entry: a callback installed meanwhile (mujoco 3.5-3.12 put
            # their clock back when an MjData is made with none set) is off again
            _timer.value = None
            self._inside += 1

    def __exit__(self, *exc) -> None:
        with self._lock:
            self._inside -= 1
            if self._inside == 0:
                self._give_back()

    def _give_back(self) -> None:
        now = _registered()
        if now is self._set:
            _timer.value = self._saved
        else:  # set meanwhile: what that call made it (its Python object, or the default)
            mujoco.set_mjcb_time(now)
        self._saved = self._set = None

    def _after_fork(self) -> None:
        self._lock = threading.Lock()
        if self._inside:  # forked while a thread flew: no flight runs in this process
            self._inside = 0
            self._give_back()


def _registered():
    """The Python object of ``mujoco.set_mjcb_time`` (None for the package's own or none)."""
    return mujoco.get_mjcb_time()


#: The context in which flights call :data:`mj_step` (:class:`_Untimed`).
untimed = _Untimed()
os.register_at_fork(after_in_child=untimed._after_fork)
