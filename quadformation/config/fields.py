"""The one way a scenario key is declared, and the one validator that checks it.

Every section of a scenario (``[sim]``, ``[quadrotor]``, ``[wind]``, a plug-in law's own
table, ...) is a frozen dataclass deriving from :class:`Section` whose fields are made by
:func:`key`. Constructing a section runs :func:`validate`: every value is checked against
its field's metadata (kind, choices, bounds, plausible range) and normalized (numbers to
float, vectors to lists of floats), then the section's own cross-field rules
(:meth:`Section.check`) run. The scenario loader, the key table (``quadformation keys``,
``scenarios/README.md``) and sweep axes read the same metadata.

Pure Python and NumPy-free: importing it imports neither NumPy, MuJoCo, numba nor
python-control.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import re
from dataclasses import field
from typing import Any, ClassVar

import tomli_w

from quadformation.errors import ParameterError

def suggest(name: str, accepted) -> str:
    """``"; did you mean 'x'?"`` for the closest accepted name, or ""."""
    import difflib

    close = difflib.get_close_matches(str(name), list(accepted), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


#: Value kinds: numbers, NaN-able numbers (NaN = "computed"), whole numbers, booleans,
#: strings (among ``choices``), [x, y, z], lists of [x, y, z], lists of numbers.
KINDS = ("float", "optfloat", "int", "bool", "str", "vec3", "matrix3", "floats", "pairs")
_NUMERIC = ("float", "optfloat", "int")


class FieldError(ParameterError):
    """A section value or combination of values that is refused.

    Attributes
    ----------
    keys : the section's keys the error is about (the loader names the file or ``--set``
        of the first that was given).
    """

    def __init__(self, message: str, *, keys: tuple[str, ...] = ()):
        super().__init__(message)
        self.keys = tuple(keys)


class LazyChoices(tuple):
    """Accepted strings that are known only at run time (the registered laws): a tuple
    whose items are asked of ``names()`` each time it is read."""

    def __new__(cls, names, explain=None):
        obj = super().__new__(cls)
        obj._names = names
        obj.explain = explain  # explain(value) -> why it is missing, or None
        return obj

    def _now(self) -> tuple:
        return tuple(self._names())

    def __iter__(self):
        return iter(self._now())

    def __len__(self) -> int:
        return len(self._now())

    def __getitem__(self, i):
        return self._now()[i]

    def __contains__(self, item) -> bool:
        return item in self._now()

    def __bool__(self) -> bool:
        return True

    def __repr__(self) -> str:
        return repr(self._now())


def key(default, unit: str, doc: str, *, kind: str = "float", choices=None, gt=None,
        ge=None, le=None, range=None, source: str = ""):  # noqa: A002 - the metadata's name
    """A section field: its default, unit, description and what it accepts.

    Parameters
    ----------
    default : the value when the scenario does not give one (a list is copied per instance).
    unit : SI unit, "-" for none.
    doc : one line: what the value means.
    kind : one of :data:`KINDS`.
    choices : accepted strings (kind "str"), or a function returning them (names that
        plug-ins register), or a :class:`LazyChoices`.
    gt, ge, le : bounds (element-wise for vectors and lists).
    range : (lo, hi), the plausible range the model is checked for (beyond it the design
        is ill-conditioned); refused with its own message.
    source : where the value comes from ("Table 1", "assumed (reason)", a reference).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown key kind {kind!r}; accepted: {', '.join(KINDS)}")
    if isinstance(choices, LazyChoices):
        pass
    elif callable(choices):
        choices = LazyChoices(choices)
    elif choices is not None:
        choices = tuple(choices)
    meta = {"unit": unit, "doc": doc, "kind": kind, "choices": choices or None, "gt": gt,
            "ge": ge, "le": le, "range": range, "source": source}
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata=meta)
    return field(default=default, metadata=meta)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_value(value: Any) -> str:
    """A value as one line of TOML value text that reads back equal (floats keep every
    digit; a mapping as an inline table), e.g. for ``--set KEY=VALUE``
    (:func:`quadformation.config.loader.apply_override` reads it).

    Raises
    ------
    TypeError
        for a value TOML has no form of (None, an object).
    """
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        keys = [k if isinstance(k, str) and _BARE_KEY.fullmatch(k) else toml_value(k)
                for k in value]
        items = (f"{k} = {toml_value(v)}" for k, v in zip(keys, value.values()))
        return "{" + ", ".join(items) + "}"
    return tomli_w.dumps({"v": value}).strip()[len("v = "):]


def shown(value: Any) -> str:
    """A value as an error message quotes it (long ones shortened)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:40] + "..." + text[-10:]


def _is_number(v: Any) -> bool:
    """A real number: int or float (NumPy's integer and float scalars too), not a bool."""
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return type(v).__module__ == "numpy" and getattr(getattr(v, "dtype", None), "kind",
                                                      "") in "iuf"


def _fail(where: str, name: str, what: str, v: Any, text: str):
    raise FieldError(f"{where}{what} = {shown(v)}: {text}", keys=(name,))


_BOUNDS = (("gt", ">", operator.gt), ("ge", ">=", operator.ge), ("le", "<=", operator.le))


def _bounded(x: float, what: str, meta, where: str, name: str, unit: str, unit_txt: str,
             doc: str, default: Any) -> None:
    for bound, op, ok in _BOUNDS:
        b = meta.get(bound)
        if b is not None and not ok(x, b):
            _fail(where, name, what, x,
                  f"must be {op} {b}{unit_txt}" + (f"; {doc}" if doc else ""))
    rng = meta.get("range")
    if rng is not None and not rng[0] <= x <= rng[1]:
        _fail(where, name, what, x, f"outside [{rng[0]:g}, {rng[1]:g}] {unit}, the range this "
              "model is checked for" + (f" (default {default:g})" if _is_number(default) else ""))


def _number(v: Any, what: str, meta, where: str, name: str, unit: str, unit_txt: str,
            doc: str, default: Any, nan_ok: bool = False) -> float:
    if not _is_number(v):
        _fail(where, name, what, v, f"expected a number{unit_txt}")
    try:  # an int beyond float range overflows here, not later
        x = float(v)
    except OverflowError:
        _fail(where, name, what, v, f"expected a finite number{unit_txt}")
    if math.isnan(x) and nan_ok:
        return x
    if not math.isfinite(x):
        _fail(where, name, what, v, f"expected a finite number{unit_txt}")
    _bounded(x, what, meta, where, name, unit, unit_txt, doc, default)
    return x


def check_value(table: str, name: str, value: Any, meta, *, default: Any = None) -> Any:
    """Check one value against its field's metadata and return it normalized.

    Parameters
    ----------
    table : the section's table name (``"sim"``, ``"leader.sine"``).
    name : the field's name (``"duration"``).

    Raises
    ------
    FieldError
        ``[table] name = value: what is accepted (unit)``, its ``keys`` = (name,).
    """
    kind, unit, doc = meta.get("kind", "float"), meta.get("unit", ""), meta.get("doc", "")
    unit_txt = f" ({unit})" if unit and unit != "-" else ""
    where = f"[{table}] " if table else ""
    ctx = (meta, where, name, unit, unit_txt, doc, default)
    if kind in ("float", "optfloat"):
        return _number(value, name, *ctx, kind == "optfloat")
    if kind == "int":
        if isinstance(value, bool) or not (isinstance(value, int) or (
                type(value).__module__ == "numpy" and "int" in type(value).__name__)):
            _fail(where, name, name, value, f"expected a whole number{unit_txt}")
        value = int(value)
        _bounded(value, name, *ctx)
        return value
    if kind == "bool":
        if not (isinstance(value, bool) or type(value).__name__ == "bool_"):
            _fail(where, name, name, value, "expected true or false")
        return bool(value)
    if kind == "str":
        if not isinstance(value, str):
            _fail(where, name, name, value, "expected a string")
        choices = meta.get("choices")
        if choices and value not in choices:
            why = choices.explain(value) if isinstance(choices, LazyChoices) and \
                choices.explain else None
            _fail(where, name, name, value, (why + "; " if why else "")
                 + "accepted values are " + ", ".join(map(repr, choices)))
        return value
    if kind == "vec3":
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            _fail(where, name, name, value, f"expected a list of three numbers{unit_txt}")
        return [_number(v, f"{name}[{i}]", *ctx) for i, v in enumerate(value)]
    if kind == "floats":
        if not isinstance(value, (list, tuple)):
            _fail(where, name, name, value, f"expected a list of numbers{unit_txt}")
        return [_number(v, f"{name}[{i}]", *ctx) for i, v in enumerate(value)]
    if kind == "pairs":
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(r, (list, tuple)) and len(r) == 2 and all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in r)
                for r in value):
            _fail(where, name, name, value, "expected a list of [i, j] pairs of whole numbers "
                  ">= 0")
        return [[int(v) for v in r] for r in value]
    # matrix3
    if not isinstance(value, (list, tuple)) or not all(
            isinstance(r, (list, tuple)) and len(r) == 3 for r in value):
        _fail(where, name, name, value, f"expected a list of [x, y, z] triples{unit_txt}")
    return [[_number(v, f"{name}[{i}]", *ctx) for v in r] for i, r in enumerate(value)]


def validate(section: "Section") -> None:
    """Check and normalize every field of a section, then run its cross-field rules.

    Raises
    ------
    FieldError
        naming ``[table] key``, the value and what is accepted.
    """
    table = type(section).table
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        if isinstance(value, Section):
            continue  # a nested section validated itself
        default = f.default if f.default is not dataclasses.MISSING else None
        object.__setattr__(section, f.name, check_value(table, f.name, value, f.metadata,
                                                        default=default))
    section.check()


@dataclasses.dataclass(frozen=True)
class Section:
    """Base of every scenario section: a frozen dataclass of :func:`key` fields.

    Subclasses set ``table`` (the TOML table name) and may override :meth:`check` with
    the rules that tie several of their fields together (raise :class:`FieldError` naming
    the keys). Constructing one validates it.
    """

    table: ClassVar[str] = ""

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        """Cross-field rules of the section (none by default)."""

    def fail(self, keys: tuple[str, ...], text: str):
        """Raise the FieldError of a cross-field rule about ``keys``."""
        raise FieldError(text, keys=keys)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def subsection(cls: type):
    """A field holding a nested section (``[leader.sine]``), its defaults by default."""
    return field(default_factory=cls, metadata={"kind": "section", "section": cls})
