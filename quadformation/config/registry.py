"""The registry of control laws: every law, built-in or from a plug-in, declared one way.

A law is a :class:`Law`: its name (``control.law``), the scenario tables it reads (frozen
:class:`~quadformation.config.fields.Section` dataclasses), how it is built from a
scenario (gains designed ahead of the loop) and what it logs. Laws come from the Python
entry points of group ``quadformation.laws`` of every installed distribution -- this
package registers pdc, lqr and pid there itself -- or from :func:`register` called by a
Python caller. A scenario file only selects a registered name; it never names code.

Entry points are read once, lazily (on the first question about laws); a plug-in that
fails to load, is not a :class:`Law`, or takes a name already taken is left out and
reported (:func:`problems`, and in the error of a scenario that selects it) while every
other law keeps working.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Mapping

from quadformation.errors import ParameterError

GROUP = "quadformation.laws"
#: This package's own laws: their entry points, used where the installed metadata lacks
#: them (a source tree run without installing).
BUILTIN = {"pdc": "quadformation.laws.pdc:PDC", "lqr": "quadformation.laws.pdc:LQR",
           "pid": "quadformation.laws.pid:PID"}
_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")
#: Scenario tables a law may not declare: the scenario's own.
RESERVED = frozenset({"name", "description", "seed", "sim", "quadrotor", "aero", "fuzzy",
                      "control", "leader", "formation", "output", "video", "wind",
                      "sensors", "plant", "motors", "links", "graph"})


@dataclass(frozen=True)
class Law:
    """A control law as the testbed knows it.

    Attributes
    ----------
    name : the ``control.law`` value that selects it (lower case, digits, underscores).
    build : ``build(scenario) -> controller``: designs the law's gains for a validated
        scenario and returns what the loop flies -- an object with a ``law()`` method
        returning a :class:`~quadformation.laws.base.CompiledLaw` (a numba kernel: the
        compiled path, batched worlds) or a :class:`~quadformation.laws.host.HostLaw`
        (plain Python, called once per control update).
    sections : the scenario tables the law reads besides the scenario's own, by table
        name (``{"pid": PIDGains}``); each a Section dataclass. A table may be shared by
        several laws if they declare the same class.
    log_name : what the law logs per drone and update (``"mu"``, ``"pid"``).
    log_size : entries of that log per drone and update: a number, or a function of the
        scenario (the PDC: its rule count).
    doc : one line for the key table and ``quadformation laws``.
    package : the distribution that registered it (set by the registry).
    """

    name: str
    build: Callable[[Any], Any]
    sections: Mapping[str, type] = field(default_factory=dict)
    log_name: str = "law"
    log_size: int | Callable[[Any], int] = 0
    doc: str = ""
    package: str = ""

    def log_entries(self, scenario) -> int:
        """Per-drone, per-update log entries of this law in ``scenario``."""
        n = self.log_size(scenario) if callable(self.log_size) else self.log_size
        return int(n)


class LawError(ParameterError):
    """A law that cannot be registered, found or built."""


class Registry:
    """One kind of plug-in (laws, formation strategies): declarations of one frozen class,
    found through the entry points of one group, read once and lazily; built-ins first
    (their entry points, or :attr:`builtin` where the installed metadata lacks them), a
    broken plug-in left out and reported with its reason while the others keep working.

    Parameters
    ----------
    kind : what an item is called in errors ("law", "formation").
    cls : the declaration class (:class:`Law`); items must be instances of it, with
        ``name``, ``build``, ``sections`` and ``package`` fields.
    public : the class's public name in errors ("quadformation.laws.Law").
    group : the entry-point group.
    builtin : this package's own entry points, {name: "module:object"}.
    selector : the scenario key that selects an item ("control.law").
    error : the exception class raised (a :class:`ParameterError`).
    """

    #: every registry, so that a table is declared by one class whichever kind declares it
    _ALL: list["Registry"] = []

    def __init__(self, *, kind: str, cls: type, public: str, group: str,
                 builtin: Mapping[str, str], selector: str, error: type):
        self.kind, self.cls, self.public, self.group = kind, cls, public, group
        self.builtin, self.selector, self.error = dict(builtin), selector, error
        self.items: dict[str, Any] = {}
        self.broken: dict[str, str] = {}
        self.loaded = False
        Registry._ALL.append(self)

    def _check(self, item: Any, origin: str):
        kind, err = self.kind, self.error
        if not isinstance(item, self.cls):
            raise err(f"{origin}: expected a {self.public}, got {type(item).__name__}")
        if not isinstance(item.name, str) or not _NAME.match(item.name):
            raise err(f"{origin}: {kind} name {item.name!r} must be lower case letters, digits "
                      "and underscores, starting with a letter")
        if not callable(item.build):
            raise err(f"{origin}: {kind} {item.name!r}: build must be callable")
        from quadformation.config.fields import Section

        for table, cls in item.sections.items():
            if table in RESERVED or not _NAME.match(table):
                raise err(f"{origin}: {kind} {item.name!r} declares section [{table}], which "
                          "is the scenario's own or not a valid table name")
            if not (isinstance(cls, type) and issubclass(cls, Section)
                    and dataclasses.is_dataclass(cls)):
                raise err(f"{origin}: {kind} {item.name!r}: section [{table}] must be a "
                          "quadformation.config.Section dataclass")
            own = getattr(cls, "table", "")
            if own and own != table:  # its errors would name [own] where the file has [table]
                raise err(f"{origin}: {kind} {item.name!r} declares section [{table}] with "
                          f"{cls.__name__}, whose table is {own!r}; set table = {table!r} "
                          "in the class (its errors name that table)")
            try:  # every scenario builds the table at its defaults: they must be valid
                cls()
            except Exception as exc:  # noqa: BLE001 - the plug-in's own validation
                raise err(f"{origin}: {kind} {item.name!r}: section [{table}] refuses its own "
                          f"defaults ({exc})") from None
            for registry in Registry._ALL:
                for other in registry.items.values():
                    if table in other.sections and other.sections[table] is not cls:
                        raise err(f"{origin}: {kind} {item.name!r} declares section "
                                  f"[{table}], already declared by {registry.kind} "
                                  f"{other.name!r} ({other.package}) with another class")
        return item

    def _add(self, item, origin: str, package: str) -> None:
        item = self._check(item, origin)
        if item.name in self.items:
            have = self.items[item.name]
            if have is item:
                return
            raise self.error(f"{origin}: {self.kind} name {item.name!r} is already taken by "
                             f"{have.package or 'another registration'}; choose another name")
        self.items[item.name] = dataclasses.replace(item, package=package)

    def load(self) -> None:
        """Read the entry points (once)."""
        if self.loaded:
            return
        self.loaded = True
        group, builtin = self.group, self.builtin
        try:
            found = list(metadata.entry_points(group=group))
        except Exception as exc:  # noqa: BLE001 - broken metadata of another distribution
            self.broken["<metadata>"] = f"the installed entry points could not be read ({exc})"
            found = []
        ours = {ep.name: ep for ep in found if ep.value in builtin.values()}
        for name, value in builtin.items():  # ours first: a plug-in cannot take their names
            ep = ours.get(name) or metadata.EntryPoint(name=name, value=value, group=group)
            self._add(ep.load(), f"entry point {name} = {value!r}", "quadformation")
        names = list(builtin)
        as_ours = ", ".join(names[:-1]) + (" and " if len(names) > 1 else "") + names[-1]
        for ep in found:
            if ep.value in builtin.values():
                continue
            dist = getattr(getattr(ep, "dist", None), "name", None) or "an unknown distribution"
            origin = f"plug-in {ep.name!r} ({ep.value}, from {dist})"
            try:
                item = ep.load()
                if isinstance(item, self.cls) and item.name != ep.name:  # the name selected
                    raise self.error(
                        f"{origin}: the entry point is named {ep.name!r} but its {self.kind} "
                        f"is {item.name!r}; name it as the {self.kind} "
                        f"({item.name} = \"{ep.value}\"), as {as_ours} are")
                self._add(item, origin, dist)
            except Exception as exc:  # noqa: BLE001 - a broken plug-in must not stop others
                text = str(exc) if isinstance(exc, self.error) else (
                    f"{origin} failed to load: {type(exc).__name__}: {exc}{_raised_at(exc)}")
                self.broken[ep.name] = text

    def register(self, item, *, package: str = ""):
        """Register an item from Python (what an entry point does at install time)."""
        self.load()
        self._add(item, f"register({item.name!r})" if isinstance(item, self.cls)
                  else "register()", package or "a Python caller")
        return self.items[item.name]

    def unregister(self, name: str) -> None:
        """Remove an item registered from Python (tests, notebooks); built-ins stay."""
        self.load()
        if name in self.builtin:
            raise self.error(f"{self.kind} {name!r} is built in and cannot be removed")
        self.items.pop(name, None)

    def names(self) -> tuple[str, ...]:
        """Every registered name, built-ins first."""
        self.load()
        return tuple(self.items)

    def all(self) -> dict:
        """Every registered item by name."""
        self.load()
        return dict(self.items)

    def problems(self) -> dict[str, str]:
        """Plug-ins that could not be registered, by entry-point name: why."""
        self.load()
        return dict(self.broken)

    def get(self, name: str):
        """The registered item ``name``; else the error naming the accepted values, and why a
        plug-in of that name is missing if it failed."""
        self.load()
        if name in self.items:
            return self.items[name]
        if name in self.broken:
            raise self.error(f"{self.selector} = {name!r}: {self.broken[name]}")
        raise self.error(f"{self.selector} = {name!r}: accepted values are "
                         f"{', '.join(map(repr, self.items))}")

    def sections(self) -> dict[str, type]:
        """Every table the registered items declare, in registration order."""
        out: dict[str, type] = {}
        for item in self.all().values():
            for table, cls in item.sections.items():
                out.setdefault(table, cls)
        return out

    def why_missing(self, name: str) -> str | None:
        """Why a plug-in of that name is not registered, if one failed; else None."""
        return self.problems().get(name)


def _raised_at(exc: BaseException) -> str:
    """" (raised at FILE:LINE)": the plug-in's own line an import error came from, the
    first frame outside Python's library and this package (its `import torch`, not the
    line deep inside torch that raised); a SyntaxError names its file and line itself."""
    import sysconfig
    import traceback

    if isinstance(exc, SyntaxError):
        return ""
    skip = tuple(str(Path(p).resolve()) for p in
                 {sysconfig.get_paths()["stdlib"], str(Path(__file__).parents[1])})
    for frame in traceback.extract_tb(exc.__traceback__):
        name = frame.filename
        if not name.startswith("<") and not str(Path(name).resolve()).startswith(skip):
            return f" (raised at {name}:{frame.lineno})"
    return ""


#: The registry of control laws.
LAWS = Registry(kind="law", cls=Law, public="quadformation.laws.Law", group=GROUP,
                builtin=BUILTIN, selector="control.law", error=LawError)


def register(law: Law, *, package: str = "") -> Law:
    """Register a law from Python (what an entry point does at install time).

    Raises
    ------
    LawError
        when ``law`` is not a valid :class:`Law`, or its name or a section is taken.
    """
    return LAWS.register(law, package=package)


def unregister(name: str) -> None:
    """Remove a law registered from Python (tests, notebooks); built-ins stay."""
    LAWS.unregister(name)


def law_names() -> tuple[str, ...]:
    """Every registered law's name, built-ins first."""
    return LAWS.names()


def laws() -> dict[str, Law]:
    """Every registered law by name."""
    return LAWS.all()


def problems() -> dict[str, str]:
    """Plug-ins that could not be registered, by entry-point name: why."""
    return LAWS.problems()


def get_law(name: str) -> Law:
    """The registered law ``name``.

    Raises
    ------
    LawError
        naming the accepted laws, and why a plug-in of that name is missing if it failed.
    """
    return LAWS.get(name)


def law_sections() -> dict[str, type]:
    """Every table the registered laws declare, in registration order."""
    return LAWS.sections()

#: The public name of :func:`register` (``quadformation.register_law``).
register_law = register


def why_missing(name: str) -> str | None:
    """Why a plug-in law of that name is not registered, if one failed; else None."""
    return LAWS.why_missing(name)
