"""The flight log, in memory or streamed to disk as it is flown.

Streamed (``directory`` given), every log array is a memory-mapped ``.npy`` file in that
folder, written row by row by the compiled loop; the operating system writes the pages to
disk in the background, so a flight is bounded by disk, not RAM, and its rows survive a
killed process (SIGKILL included: the pages belong to the kernel's page cache, not to the
process). ``progress.json``, replaced atomically every :data:`MARK_EVERY` control updates
and at the end, says how many rows are complete; :func:`read_log` returns exactly those.

NumPy only: no MuJoCo, no numba.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from quadformation.layout import NX

#: Control updates between two progress marks of a streamed log.
MARK_EVERY = 250
PROGRESS = "progress.json"

#: Log arrays: name -> (entries per drone, dtype); the names of quadformation.results.SimResult
#: and quadformation.loop.LogArrays alike. "law_log" has the law's own width.
LAYOUT = {"state": (NX, float), "measured": (NX, float), "qpos": (7, float),
          "qvel": (6, float), "ref": (NX, float), "u": (4, float), "thrust": (4, float),
          "rotor_speed_cmd": (4, float), "rotor_speed": (4, float), "saturated": (4, bool),
          "law_log": (None, float)}
#: Log arrays the loop reads back at an earlier row than it writes: the states (a follower's
#: link-delayed view of the others); with ``[motors]`` also :data:`MOTOR_READ_BACK`. (A
#: batch's world whose flight ended is held at its start, not at a logged row:
#: :func:`quadformation.batch.fly_batch_chunk`.)
READ_BACK = frozenset({"state", "measured"})
#: With ``[motors]`` the rotors' last command and speed are read back too
#: (:func:`quadformation.loop.actuate_step`).
MOTOR_READ_BACK = frozenset({"rotor_speed_cmd", "rotor_speed"})


def _array(directory: Path | None, name: str, shape: tuple, dtype) -> np.ndarray:
    if directory is None:
        return np.zeros(shape, dtype=dtype)
    mm = np.lib.format.open_memmap(directory / f"{name}.npy", mode="w+", dtype=dtype,
                                   shape=shape)
    return mm.view(np.ndarray)  # a plain array on the mapped pages (numba takes it as is)


class LogBuffers:
    """Log memory kept between the flights of one process (batched worlds).

    A batch's log is large (about 22 MB per 35 s 4-drone world) and fresh memory costs its
    first touch: the kernel zeroes every page, measured at a sixth of a batch's time. A
    sweep worker flies batch after batch and needs each log only until the sample's row is
    made, so it passes the same buffers each time
    (:func:`quadformation.batch.simulate_batch` with ``consume``); they grow to the largest
    batch and are never zeroed (every row a result reads is written by its flight).
    """

    def __init__(self) -> None:
        self._flat: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        size = int(np.prod(shape))
        flat = self._flat.get(name)
        if flat is None or flat.size < size or flat.dtype != np.dtype(dtype):
            flat = self._flat[name] = np.empty(size, dtype=dtype)
        return flat[:size].reshape(shape)


def allocate(T: int, n: int, law_log_size: int, *, measured: bool,
             directory: Path | None = None, worlds: int | None = None,
             buffers: LogBuffers | None = None,
             unkept: frozenset[str] = frozenset()) -> dict[str, np.ndarray]:
    """Arrays of a T-row log of n drones by :data:`LAYOUT` name. Without ``measured`` the
    measured-state array *is* the true-state array (no copy).

    ``worlds``: one log per world along a leading axis (W, T, n, ...), in memory, fresh
    zeros or taken from ``buffers`` (batched worlds).

    ``unkept``: names of arrays nobody reads after the flight (batched worlds only): each
    is one row per world, seen as all T rows (a time stride of 0), so every update writes
    the same memory instead of streaming a row the flight never reads again. Only arrays
    the loop does not read back at an earlier row may be unkept (never :data:`READ_BACK`;
    :data:`MOTOR_READ_BACK` only where no world has ``[motors]``: the caller's to check).
    """
    if unkept and (worlds is None or not unkept <= set(LAYOUT) - READ_BACK):
        raise ValueError(f"unkept log arrays are for batched worlds, among "
                         f"{sorted(set(LAYOUT) - READ_BACK)}; got {sorted(unkept)}")
    if directory is not None:
        if worlds is not None or buffers is not None:
            raise ValueError("a streamed log is one flight's, in its own files")
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        (directory / PROGRESS).unlink(missing_ok=True)
    lead = () if worlds is None else (worlds,)
    out = {}
    for name, (width, dtype) in LAYOUT.items():
        if name == "measured" and not measured:
            out[name] = out["state"]
            continue
        shape = lead + (T, n, law_log_size if width is None else width)
        if name in unkept:
            row = (buffers.array(name + ":row", lead + (1,) + shape[2:], dtype)
                   if buffers is not None else np.zeros(lead + (1,) + shape[2:], dtype))
            out[name] = np.lib.stride_tricks.as_strided(
                row, shape=shape, strides=(row.strides[0], 0) + row.strides[2:])
            continue
        out[name] = (buffers.array(name, shape, dtype) if buffers is not None
                     else _array(directory, name, shape, dtype))
    return out


def bytes_per_row(n: int, law_log_size: int, *, measured: bool) -> int:
    """Bytes one control update adds to the log of n drones, from :data:`LAYOUT`."""
    total = 0
    for name, (width, dtype) in LAYOUT.items():
        if name == "measured" and not measured:
            continue
        total += n * (law_log_size if width is None else width) * np.dtype(dtype).itemsize
    return total


def clear(directory: Path, subfolders: tuple[str, ...] = ()) -> None:
    """Ready ``directory`` for a new flight's streamed log: an earlier flight's progress mark
    goes first (so the folder never reads as one log of two flights), then its arrays and
    tables, every ``*.npy`` in it and in ``subfolders``. The new flight need not write all
    of them (no measured states without sensors, no wind table without wind, no times
    computed ahead for a short flight), and :func:`read_log` would read what is left as
    the new flight's."""
    directory = Path(directory)
    (directory / PROGRESS).unlink(missing_ok=True)
    for folder in (directory, *(directory / s for s in subfolders)):
        for path in folder.glob("*.npy"):
            path.unlink(missing_ok=True)


def save_table(directory: Path, name: str, table: np.ndarray) -> None:
    """Keep an input table (e.g. the wind) beside a streamed log."""
    np.save(Path(directory) / f"{name}.npy", table)


def mark(directory: Path, *, rows: int, dt: float, status: str, message: str = "",
         meta: dict | None = None) -> None:
    """Record (atomically) that the first ``rows`` rows of the log are complete."""
    directory = Path(directory)
    tmp = directory / f".{PROGRESS}.tmp"
    tmp.write_text(json.dumps({"rows": int(rows), "dt": float(dt), "status": status,
                               "message": message, **(meta or {})}), encoding="utf-8")
    os.replace(tmp, directory / PROGRESS)


def read_log(directory: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The complete rows of a streamed log (arrays by name, read-only maps) and its progress.

    Raises FileNotFoundError when the folder holds no progress mark.
    """
    directory = Path(directory)
    progress = json.loads((directory / PROGRESS).read_text(encoding="utf-8"))
    rows = int(progress["rows"])
    arrays = {}
    for path in sorted(directory.glob("*.npy")):
        arrays[path.stem] = np.load(path, mmap_mode="r")[:rows]
    return arrays, progress
