"""Files written so that nothing is half-written: the one atomic writer, and output folders
made with a clear error.

Every file the project writes (run outputs, streamed logs' companions, sweep tables,
figures, the validation report) goes through :func:`atomic_path` or :func:`write_atomic`.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from quadformation.errors import OutputError

#: Marks the temporary files of :func:`atomic_path` (hidden, same folder, same suffix).
TEMP_MARK = ".tmp-"


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary name is hidden (``.<name>.tmp-<random><suffix>``) and keeps the suffix,
    so writers that choose a format by extension (numpy, matplotlib, ffmpeg) still do.
    ``os.replace`` is atomic within a folder: readers see the old file or the new one.
    If the body raises (or is interrupted), the temporary file is removed and ``path`` is
    left as it was.

    Examples
    --------
    >>> with atomic_path(out / "metrics.json") as tmp:   # doctest: +SKIP
    ...     tmp.write_text(text)
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}{TEMP_MARK}{secrets.token_hex(4)}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: Path, writer: Callable[[Path], object]) -> Path:
    """Call ``writer(tmp)`` on a temporary path and rename it onto ``path``; return ``path``."""
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)


def has_control_character(text: str) -> bool:
    """A NUL, newline or other control character (ASCII 0-31, 127): not in a usable path."""
    return any(ord(c) < 32 or ord(c) == 127 for c in text)


def path_arg(text: str) -> str:
    """An output path given on the command line (argparse's ``type``): refused when empty
    (it would mean the default folder, silently) or holding a control character (a newline
    in a folder name), as ``[output] dir`` is."""
    import argparse

    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty one (leave the "
                                         "option out for the default)")
    if has_control_character(text):
        raise argparse.ArgumentTypeError(f"{text[:60]!r} holds a NUL or control character; "
                                         "give a plain path")
    return text


def prepare_dir(path: Path, *, flag: str = "--out") -> Path:
    """Create an output folder (and its parents), or say clearly why it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"output folder {path} exists and is not a folder; choose another "
                          f"with {flag}") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise OutputError(f"cannot create output folder {str(path)[:200]!r}: "
                          f"{getattr(exc, 'strerror', None) or exc}; choose another with "
                          f"{flag}") from None
    return path


@contextmanager
def removed_if_empty(*folders: Path):
    """Run a block that may create ``folders``; when it raises, each of them that did not
    exist before is removed if nothing but empty folders is in it (a sweep's ``rows/``),
    and so is each parent made for it that is empty: an error before any output leaves
    none. A folder that existed before, and anything in a new parent besides the path to
    ``folders``, is never touched."""
    leaves: dict[Path, None] = {}
    parents: dict[Path, None] = {}
    for folder in folders:
        try:
            f = Path(folder).resolve()  # '..' resolved: new/../run is ./run, not ./new/..
            if f.exists():
                continue
            leaves[f] = None
            p = f.parent
            while not p.exists() and p != p.parent:  # the parents it will have to make
                parents[p] = None
                p = p.parent
        except (OSError, ValueError):  # a path that cannot be a folder: the block says why
            continue
    try:
        yield
    except BaseException:
        for f in leaves:  # the empty folders made inside it too; never a file
            for sub, _, _ in os.walk(f, topdown=False):
                with suppress(OSError):
                    os.rmdir(sub)
        for p in sorted(parents, key=lambda q: len(q.parts), reverse=True):  # deepest first
            with suppress(OSError):
                os.rmdir(p)  # only if empty: another run's folder in it keeps it
        raise
