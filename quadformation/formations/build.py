"""A scenario's formation strategy, built by its registered builder (what the loop, the
batched worlds and the environments fly)."""

from __future__ import annotations

from quadformation.errors import ParameterError
from quadformation.formations.base import CompiledFormation
from quadformation.formations.host import is_host_formation


def build_formation(sc):
    """The scenario's formation strategy (``formation.mode``), built by its own builder from
    the registry (:mod:`quadformation.formations`): a :class:`CompiledFormation`, or a
    plain-Python strategy (:mod:`quadformation.formations.host`).

    Raises
    ------
    ParameterError
        what the builder refuses; a plug-in that raises anything else, or returns something
        that is neither, is reported with its name and package.
    """

    strategy = sc.strategy
    try:
        built = strategy.build(sc)
    except ParameterError:
        raise
    except Exception as exc:  # noqa: BLE001 - a plug-in's bug, reported as such
        raise ParameterError(f"formation.mode = {strategy.name!r} (from {strategy.package}): "
                             f"building it raised {type(exc).__name__}: {exc}") from exc
    if not (isinstance(built, CompiledFormation) or is_host_formation(built)):
        raise ParameterError(f"formation.mode = {strategy.name!r} (from {strategy.package}): "
                             f"its build() returned {type(built).__name__}, not a "
                             "quadformation.formations.CompiledFormation nor an object with "
                             "an update(t, x, nbr) method")
    return built
