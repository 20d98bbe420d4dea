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
                      "sensors", "plant", "motors", "links"})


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


_LAWS: dict[str, Law] = {}
_PROBLEMS: dict[str, str] = {}
_LOADED = False


def _check(law: Any, origin: str) -> Law:
    if not isinstance(law, Law):
        raise LawError(f"{origin}: expected a quadformation.laws.Law, got "
                       f"{type(law).__name__}")
    if not isinstance(law.name, str) or not _NAME.match(law.name):
        raise LawError(f"{origin}: law name {law.name!r} must be lower case letters, digits "
                       "and underscores, starting with a letter")
    if not callable(law.build):
        raise LawError(f"{origin}: law {law.name!r}: build must be callable")
    from quadformation.config.fields import Section

    for table, cls in law.sections.items():
        if table in RESERVED or not _NAME.match(table):
            raise LawError(f"{origin}: law {law.name!r} declares section [{table}], which is "
                           "the scenario's own or not a valid table name")
        if not (isinstance(cls, type) and issubclass(cls, Section)
                and dataclasses.is_dataclass(cls)):
            raise LawError(f"{origin}: law {law.name!r}: section [{table}] must be a "
                           "quadformation.config.Section dataclass")
        own = getattr(cls, "table", "")
        if own and own != table:  # its errors would name [own] where the scenario has [table]
            raise LawError(f"{origin}: law {law.name!r} declares section [{table}] with "
                           f"{cls.__name__}, whose table is {own!r}; set table = {table!r} "
                           "in the class (its errors name that table)")
        try:  # every scenario builds the table at its defaults: they must be valid
            cls()
        except Exception as exc:  # noqa: BLE001 - the plug-in's own validation
            raise LawError(f"{origin}: law {law.name!r}: section [{table}] refuses its own "
                           f"defaults ({exc})") from None
        for other in _LAWS.values():
            if table in other.sections and other.sections[table] is not cls:
                raise LawError(f"{origin}: law {law.name!r} declares section [{table}], "
                               f"already declared by law {other.name!r} "
                               f"({other.package}) with another class")
    return law


def _add(law: Law, origin: str, package: str) -> None:
    law = _check(law, origin)
    if law.name in _LAWS:
        have = _LAWS[law.name]
        if have is law:
            return
        raise LawError(f"{origin}: law name {law.name!r} is already taken by "
                       f"{have.package or 'another registration'}; choose another name")
    _LAWS[law.name] = dataclasses.replace(law, package=package)


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    _LOADED = True
    try:
        found = list(metadata.entry_points(group=GROUP))
    except Exception as exc:  # noqa: BLE001 - broken metadata of another distribution
        _PROBLEMS["<metadata>"] = f"the installed entry points could not be read ({exc})"
        found = []
    ours = {ep.name: ep for ep in found if ep.value in BUILTIN.values()}
    for name, value in BUILTIN.items():  # ours first, so a plug-in cannot take their names
        ep = ours.get(name) or metadata.EntryPoint(name=name, value=value, group=GROUP)
        _add(ep.load(), f"entry point {name} = {value!r}", "quadformation")
    for ep in found:
        if ep.value in BUILTIN.values():
            continue
        dist = getattr(getattr(ep, "dist", None), "name", None) or "an unknown distribution"
        origin = f"plug-in {ep.name!r} ({ep.value}, from {dist})"
        try:
            law = ep.load()
            if isinstance(law, Law) and law.name != ep.name:  # the name a user selects
                raise LawError(f"{origin}: the entry point is named {ep.name!r} but its law "
                               f"is {law.name!r}; name it as the law "
                               f"({law.name} = \"{ep.value}\"), as pdc, lqr and pid are")
            _add(law, origin, dist)
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not stop the others
            text = str(exc) if isinstance(exc, LawError) else (
                f"{origin} failed to load: {type(exc).__name__}: {exc}{_raised_at(exc)}")
            _PROBLEMS[ep.name] = text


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


def register(law: Law, *, package: str = "") -> Law:
    """Register a law from Python (what an entry point does at install time).

    Raises
    ------
    LawError
        when ``law`` is not a valid :class:`Law`, or its name or a section is taken.
    """
    _load()
    _add(law, f"register({law.name!r})" if isinstance(law, Law) else "register()",
         package or "a Python caller")
    return _LAWS[law.name]


def unregister(name: str) -> None:
    """Remove a law registered from Python (tests, notebooks); built-ins stay."""
    _load()
    if name in BUILTIN:
        raise LawError(f"law {name!r} is built in and cannot be removed")
    _LAWS.pop(name, None)


def law_names() -> tuple[str, ...]:
    """Every registered law's name, built-ins first."""
    _load()
    return tuple(_LAWS)


def laws() -> dict[str, Law]:
    """Every registered law by name."""
    _load()
    return dict(_LAWS)


def problems() -> dict[str, str]:
    """Plug-ins that could not be registered, by entry-point name: why."""
    _load()
    return dict(_PROBLEMS)


def get_law(name: str) -> Law:
    """The registered law ``name``.

    Raises
    ------
    LawError
        naming the accepted laws, and why a plug-in of that name is missing if it failed.
    """
    _load()
    if name in _LAWS:
        return _LAWS[name]
    if name in _PROBLEMS:
        raise LawError(f"control.law = {name!r}: {_PROBLEMS[name]}")
    raise LawError(f"control.law = {name!r}: accepted values are "
                   f"{', '.join(map(repr, _LAWS))}")


def law_sections() -> dict[str, type]:
    """Every table the registered laws declare, in registration order."""
    out: dict[str, type] = {}
    for law in laws().values():
        for table, cls in law.sections.items():
            out.setdefault(table, cls)
    return out

#: The public name of :func:`register` (``quadformation.register_law``).
register_law = register


def why_missing(name: str) -> str | None:
    """Why a plug-in law of that name is not registered, if one failed; else None."""
    return problems().get(name)
