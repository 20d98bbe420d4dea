"""The registry of formation strategies: how each follower makes its reference, declared
the way control laws are (:mod:`quadformation.config.registry`'s one mechanism).

A strategy is a :class:`Formation`: its name (``formation.mode``), the scenario tables it
reads and how it is built from a scenario. Strategies come from the Python entry points of
group ``quadformation.formations`` of every installed distribution -- this package
registers potential and offsets there itself -- or from :func:`register` called by a
Python caller. A scenario file only selects a registered name; it never names code.

The object an entry point names is imported whenever scenarios are read, so it must be
light: the declaration and its Section classes at the top of a module that imports
neither numba nor MuJoCo; the kernels in a module its ``build`` imports
(``quadformation.formations.builtin`` is the pattern).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from quadformation.config.registry import Registry
from quadformation.errors import ParameterError

GROUP = "quadformation.formations"
#: This package's own strategies: their entry points, used where the installed metadata
#: lacks them (a source tree run without installing).
BUILTIN = {"potential": "quadformation.formations.builtin:POTENTIAL",
           "offsets": "quadformation.formations.builtin:OFFSETS"}


@dataclass(frozen=True)
class Formation:
    """A formation strategy as the testbed knows it.

    Attributes
    ----------
    name : the ``formation.mode`` value that selects it (lower case, digits, underscores).
    build : ``build(scenario) -> strategy``: a
        :class:`~quadformation.formations.base.CompiledFormation` (a numba kernel per
        follower: single flights, batched worlds, environments) or a
        :class:`~quadformation.formations.host.HostFormation` (plain Python, called once
        per control update between the same compiled kernels).
    sections : the scenario tables the strategy reads besides ``[formation]`` and
        ``[graph]``, by table name (``{"consensus": ConsensusGains}``); each a Section
        dataclass.
    doc : one line for ``quadformation formations`` and the key table.
    target : ``target(scenario) -> (n, 3)`` m, the slots about the leader the metrics hold
        the followers to (shape residual, formation error, convergence time); None: the
        regular polygon of radius R (:func:`quadformation.metrics.target_shape`).
    package : the distribution that registered it (set by the registry).
    """

    name: str
    build: Callable[[Any], Any]
    sections: Mapping[str, type] = field(default_factory=dict)
    doc: str = ""
    target: Callable[[Any], Any] | None = None
    package: str = ""


class FormationError(ParameterError):
    """A formation strategy that cannot be registered, found or built."""


#: The registry of formation strategies.
FORMATIONS = Registry(kind="formation", cls=Formation,
                      public="quadformation.formations.Formation", group=GROUP,
                      builtin=BUILTIN, selector="formation.mode", error=FormationError)


def register(formation: Formation, *, package: str = "") -> Formation:
    """Register a strategy from Python (what an entry point does at install time).

    Raises
    ------
    FormationError
        when ``formation`` is not a valid :class:`Formation`, or its name or a table is
        taken.
    """
    return FORMATIONS.register(formation, package=package)


def unregister(name: str) -> None:
    """Remove a strategy registered from Python (tests, notebooks); built-ins stay."""
    FORMATIONS.unregister(name)


def formation_names() -> tuple[str, ...]:
    """Every registered strategy's name, built-ins first."""
    return FORMATIONS.names()


def formations() -> dict[str, Formation]:
    """Every registered strategy by name."""
    return FORMATIONS.all()


def problems() -> dict[str, str]:
    """Plug-ins that could not be registered, by entry-point name: why."""
    return FORMATIONS.problems()


def get_formation(name: str) -> Formation:
    """The registered strategy ``name``.

    Raises
    ------
    FormationError
        naming the accepted strategies, and why a plug-in of that name is missing.
    """
    return FORMATIONS.get(name)


def formation_sections() -> dict[str, type]:
    """Every table the registered strategies declare, in registration order."""
    return FORMATIONS.sections()


def why_missing(name: str) -> str | None:
    """Why a plug-in strategy of that name is not registered, if one failed; else None."""
    return FORMATIONS.why_missing(name)


#: The public name of :func:`register` (``quadformation.register_formation``).
register_formation = register
