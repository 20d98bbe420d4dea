"""Where the bundled data lives: the quadrotor model, the scenarios and the sweep studies.

``models/``, ``scenarios/`` and ``sweeps/`` sit at the top of the repository, the one copy
that is edited. A built wheel carries them inside the package as
``quadformation/_data/<kind>`` (``[tool.quadformation.wheel-data]`` in ``pyproject.toml``,
copied in by ``setup.py``). Both
layouts are found through :mod:`importlib.resources`, from the package's own location:

* installed from a wheel (``pip install .``): ``<package>/_data/<kind>``;
* a checkout (editable install, or the source tree on ``sys.path``): ``<package>/../<kind>``.

The folders are returned as :class:`pathlib.Path` because MuJoCo reads its model from a file
path; a package imported from a zip archive is not supported and says so.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from quadformation.errors import ParameterError

#: The data folders shipped with the package.
DATA_KINDS = ("models", "scenarios", "sweeps", "vehicles")


def data_dir(kind: str) -> Path:
    """The folder of one kind of bundled data.

    Parameters
    ----------
    kind : one of :data:`DATA_KINDS`.

    Returns
    -------
    Path
        The packaged copy (installed wheel) if present, else the checkout's top-level folder.

    Raises
    ------
    ParameterError
        ``kind`` is unknown, the package is not on the file system, or neither folder exists.
    """
    if kind not in DATA_KINDS:
        raise ParameterError(f"unknown data kind {kind!r}; accepted: {', '.join(DATA_KINDS)}")
    package = resources.files("quadformation")
    if not isinstance(package, Path):
        raise ParameterError(f"quadformation is imported from {package}, not from files on "
                             "disk; install it with pip (a wheel or `pip install -e .`) so "
                             "MuJoCo can read its model files")
    candidates = (package / "_data" / kind, package.parent / kind)
    for folder in candidates:
        if folder.is_dir():
            return folder
    raise ParameterError(f"bundled {kind}/ folder not found (looked in "
                         f"{' and '.join(str(c) for c in candidates)}); reinstall quadformation "
                         "(`pip install .` from the repository, or its wheel)")


def model_path(name: str = "quadrotor") -> Path:
    """The MJCF file of a bundled model, ``models/<name>.xml``.

    Raises
    ------
    ParameterError
        No such model; the message lists the bundled ones.
    """
    folder = data_dir("models")
    path = folder / f"{name}.xml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.xml"))) or "none"
        raise ParameterError(f"{path}: no bundled model {name!r} (bundled: {known})")
    return path


def scenario_dir() -> Path:
    """The folder of the bundled scenario files (``scenarios/``)."""
    return data_dir("scenarios")


def bundled_scenarios() -> list[Path]:
    """The bundled scenario files (every ``scenarios/*.toml``), sorted by name."""
    return sorted(scenario_dir().glob("*.toml"))


def vehicle_dir() -> Path:
    """The folder of the bundled vehicle parameter sets (``vehicles/``)."""
    return data_dir("vehicles")


def sweep_dir() -> Path:
    """The folder of the bundled sweep studies (``sweeps/``)."""
    return data_dir("sweeps")


def bundled_sweeps() -> list[Path]:
    """The bundled sweep files (every ``sweeps/*.toml``), sorted by name."""
    return sorted(sweep_dir().glob("*.toml"))


def bundled_names(kind: str) -> list[str]:
    """The names of the bundled scenarios (``kind = "scenarios"``) or sweeps (``"sweeps"``)."""
    if kind not in ("scenarios", "sweeps"):
        raise ParameterError(f"unknown kind {kind!r}; accepted: scenarios, sweeps")
    return [p.stem for p in sorted(data_dir(kind).glob("*.toml"))]


def names_for_help(kind: str) -> str:
    """The bundled names of ``kind`` as a comma list for ``--help``, read from the data; "none
    found" where its folder is missing (the command then says so when it needs one)."""
    try:
        return ", ".join(bundled_names(kind)) or "none"
    except ParameterError:
        return "none found"
