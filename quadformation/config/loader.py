"""Reading a scenario: TOML text, ``--set`` overrides, sections built and validated.

Every value is checked by the one validator of :mod:`quadformation.config.fields` as its
section is built; errors name the file (or ``--set KEY`` for a key it gave), the key and
what is accepted, with a "did you mean" for a misspelt key. A file's own value is checked
even where a command-line option replaces it. Cross-section rules follow
(:mod:`quadformation.config.checks`).
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from quadformation.config import checks
from quadformation.config.fields import (FieldError, Section, check_value, suggest,
                                         toml_value)
from quadformation.config.registry import law_names
from quadformation.config.scenario import TOP_DEFAULTS, TOP_LEVEL, Scenario, sections
from quadformation.config.sections import SimSection
from quadformation.config.vehicle import (DEFAULT_VEHICLE, vehicle_names, vehicle_path,
                                          vehicle_values)
from quadformation.errors import ParameterError, ScenarioError, UnregisteredLawError
from quadformation.resources import scenario_dir

#: Largest scenario file read, bytes, and deepest nesting of arrays and inline tables in
#: it or in a ``--set`` value (checked before parsing: the TOML parser recurses).
MAX_FILE_BYTES = 2**20
MAX_NESTING = 32
SCENARIO_DIR = scenario_dir()


@dataclass(frozen=True)
class Origin:
    """Where a scenario's values came from: the file, or ``--set`` for overridden keys.

    Attributes
    ----------
    source : the scenario file (or a label such as ``<scenario>``).
    overridden : dotted keys (or tables) that ``--set`` gave.
    """

    source: str
    overridden: frozenset = frozenset()

    def of(self, *keys: str) -> str:
        """``"--set KEY"`` for the first of the dotted ``keys`` that ``--set`` gave (itself,
        a table holding it or a key inside it), else the file: the prefix of an error about
        those keys."""
        for key in keys:
            parts = key.split(".")
            if any(".".join(parts[:i]) in self.overridden for i in range(1, len(parts) + 1)):
                return f"--set {key}"
            if any(o.startswith(key + ".") for o in self.overridden):
                return f"--set {key}"
        return self.source


_KEY_TAIL = r"(?![A-Za-z0-9_.-])"
#: The part of a scenario's ``source`` (what errors found after loading name) that lists the
#: keys ``--set`` gave: :func:`source_label` writes it, :func:`relabel_overrides` rewrites it.
_OVERRIDES_LABEL = re.compile(r" with --set ([A-Za-z0-9_.-]+(?:, [A-Za-z0-9_.-]+)*)")


def source_label(source: str, overridden) -> str:
    """A scenario's ``source``: its file, and the keys ``--set`` gave (sorted), if any."""
    return source + (f" with --set {', '.join(sorted(overridden))}" if overridden else "")


def relabel_overrides(text: str, how: Callable[[list[str]], str]) -> str:
    """``text`` (a scenario's ``source``, or an error that quotes it) with the
    ``" with --set KEY, ..."`` of :func:`source_label` replaced by ``how(keys)``: a caller
    whose keys came from elsewhere (a sweep's samples, an env's reset options) names them
    its own way."""
    return _OVERRIDES_LABEL.sub(lambda m: how(m.group(1).split(", ")), text)


def renamed_overrides(text: str, given: dict[str, str]) -> str:
    """A loader's error with each ``--set KEY`` (:meth:`Origin.of`) named where a caller's
    key came from: ``given`` maps a dotted key to its prefix there (a sweep file's
    ``"[set] "``, an env's ``"reset options "``). Named too, as :meth:`Origin.of` names
    them: a key inside a given one (``wind.mean`` of a given ``wind`` table) and a table
    holding one (``leader`` for ``leader.sine.amplitude``); a key that only starts like one
    (``sim.duration_x``, or ``sim.timestep`` beside a given ``sim.duration``) is left alone."""
    patterns = []  # (name, a given key itself?, pattern, prefix)
    for key, prefix in given.items():
        patterns.append((key, True, rf"{re.escape(key)}(?:\.[A-Za-z0-9_-]+)*", prefix))
        parts = key.split(".")
        patterns += [(".".join(parts[:i]), False, re.escape(".".join(parts[:i])), prefix)
                     for i in range(1, len(parts))]
    # longest first; at one length a given key before a table that merely holds another
    for _, _, pattern, prefix in sorted(patterns, key=lambda p: (len(p[0]), p[1]),
                                        reverse=True):
        text = re.sub(rf"--set ({pattern}){_KEY_TAIL}",
                      lambda m, prefix=prefix: prefix + m.group(1), text)
    return text


@dataclass(frozen=True)
class _WithVehicle(Origin):
    """An Origin whose ``[quadrotor]`` keys that only the vehicle file gave are that file's:
    an error about such keys alone names the file the values are in."""

    vehicle_file: str = ""
    vehicle_keys: frozenset = frozenset()  # what only the vehicle file gave
    own_keys: frozenset = frozenset()  # what the scenario's [quadrotor] (or --set) gave

    def of(self, *keys: str) -> str:
        names = [k.partition(".")[2] for k in keys if k.partition(".")[0] == "quadrotor"]
        # every key the error is about is the vehicle file's or a default (a rule tying the
        # file's mass to the default gravity is about the file)
        if (keys and len(names) == len(keys) and any(k in self.vehicle_keys for k in names)
                and not any(k in self.own_keys for k in names)):
            given = ("--set vehicle, on " if "vehicle" in self.overridden else
                     "the vehicle of ")
            return f"{self.vehicle_file} ({given}{self.source})"
        return super().of(*keys)


def _unknown(origin: Origin, prefix: str, unknown: list[str], accepted: list[str],
             what: str) -> ScenarioError:
    shown = ", ".join(repr(k) if len(k) <= 40 else repr(k[:40] + "...") for k in unknown[:5])
    keys = [f"{prefix}.{k}" if prefix else k for k in unknown]
    hint = suggest(unknown[0], accepted) if len(unknown) == 1 else ""
    top = [k for k in unknown if prefix and k in TOP_LEVEL]
    if top:  # written under a table, as TOML reads every key after a [table] header
        hint += (f"; {top[0]!r} is a top-level key: write it above the first [table] of "
                 "the file (or as --set " + f"{top[0]}=...)")
    where = f"[{prefix}]: " if prefix else ""
    return ScenarioError(f"{origin.of(*keys)}: {where}unknown {what} {shown}; accepted: "
                         f"{', '.join(accepted)}{hint}")


def build_section(cls: type, table: Any, origin: Origin, prefix: str) -> Section:
    """Build one section from a TOML table: unknown keys refused, every value validated.

    ``prefix`` is the section's dotted path (``quadrotor``, ``leader.sine``).
    """
    if not isinstance(table, dict):
        raise ScenarioError(f"{origin.of(prefix)}: [{prefix}] must be a table, got "
                            f"{type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise _unknown(origin, prefix, unknown, list(fields), "key(s)")
    values = {}
    for key, value in table.items():
        f = fields[key]
        if f.metadata.get("kind") == "section":
            values[key] = build_section(f.metadata["section"], value, origin, f"{prefix}.{key}")
        else:
            values[key] = value
    try:
        return cls(**values)
    except FieldError as exc:
        keys = [f"{prefix}.{k}" for k in exc.keys] or [f"{prefix}.{k}" for k in values]
        text = str(exc)
        if f"[{prefix}]" not in text and f"{prefix}." not in text:
            text = f"[{prefix}] {text}"  # every message names its table
        raise ScenarioError(f"{origin.of(*keys) if keys else origin.source}: {text}") from None
    except ParameterError as exc:
        where = origin.of(*(f"{prefix}.{k}" for k in values)) if values else origin.source
        raise ScenarioError(f"{where}: [{prefix}] {exc}") from None


_TOKENS = re.compile(r'"""(?:\\.|[^\\])*?"""|\'\'\'.*?\'\'\'|"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'|'
                     r'#[^\n]*|[\[\]{}]', re.S)


def nesting_depth(text: str) -> int:
    """Deepest nesting of arrays and inline tables in TOML text (brackets outside strings
    and comments); an upper bound of what the parser will recurse through."""
    depth = deepest = 0
    for m in _TOKENS.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif tok in "]}":
            depth = max(depth - 1, 0)
    return deepest


def parse_toml(text: str, where: str) -> dict:
    """tomllib.loads with the nesting bounded first (the parser recurses)."""
    depth = nesting_depth(text)
    if depth > MAX_NESTING:
        raise ScenarioError(f"{where}: arrays or tables nested {depth} deep (at most "
                            f"{MAX_NESTING}); a scenario needs at most 3")
    try:
        return tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of over 4300 digits
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{where}: nested too deeply to parse") from None


_KEY = re.compile(r"[A-Za-z0-9_-]{1,64}(\.[A-Za-z0-9_-]{1,64}){0,7}")
#: A --set value that is not TOML is taken as a bare string if it holds no control chars.
_BARE = re.compile(r"[^\x00-\x08\x0a-\x1f\x7f]*")
_MISSING = object()


def apply_override(raw: dict, item: str, replaced: dict | None = None) -> str:
    """Apply one ``KEY=VALUE`` to the raw mapping; return the dotted key.

    VALUE is exactly one TOML value (``0.5``, ``[1, 0, 2]``, ``"text"``) or a bare word
    taken as a string (``rk4``); anything after the value (a newline and more keys) is an
    error, never silently dropped. The file's value it replaces, if any, goes into
    ``replaced`` by dotted key (it is validated all the same).
    """
    if "=" not in item:
        raise ScenarioError(f"--set {item[:80]!r}: expected KEY=VALUE, e.g. quadrotor.mass=0.5")
    key, text = item.split("=", 1)
    key = key.strip()
    if not _KEY.fullmatch(key):
        raise ScenarioError(f"--set {item[:80]!r}: KEY must be a dotted path of key names "
                            "(letters, digits, '_', '-'), e.g. quadrotor.mass")
    if nesting_depth(text) > MAX_NESTING:
        raise ScenarioError(f"--set {key}: the value is nested more than {MAX_NESTING} deep")
    try:
        doc = tomllib.loads(f"v = {text}")
    except (ValueError, RecursionError):  # TOMLDecodeError is a ValueError, as is an
        if not _BARE.fullmatch(text):     # integer of over 4300 digits
            raise ScenarioError(f"--set {key}: {text[:80]!r} is not one TOML value (quote a "
                                "string: KEY='text'; one value per --set)") from None
        doc = {"v": text}  # a bare word: a string
    if set(doc) != {"v"}:
        raise ScenarioError(f"--set {key}: {text[:80]!r} holds more than one value (text "
                            f"after the value: {', '.join(sorted(set(doc) - {'v'}))}); give one "
                            "value per --set")
    set_value(raw, key, doc["v"], replaced, label=f"--set {key}")
    return key


def set_value(raw: dict, key: str, value: Any, replaced: dict | None = None, *,
              label: str) -> None:
    """Set dotted ``key`` of the raw mapping, keeping the file's value it replaces."""
    parts = key.split(".")
    node = raw
    for i, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{label}: {'.'.join(parts[:i + 1])} is not a table")
    old = node.get(parts[-1], _MISSING)
    if replaced is not None and old is not _MISSING and key not in replaced:
        replaced[key] = old
    node[parts[-1]] = value


def _check_replaced(replaced: dict, source: str, tables: dict[str, type]) -> None:
    """A file's values that an option replaced are still the file's: validate them."""
    for dotted, value in replaced.items():
        *path, name = dotted.split(".")
        cls = tables.get(path[0]) if path else None
        for part in path[1:]:
            f = {f.name: f for f in dataclasses.fields(cls)}.get(part) if cls else None
            cls = f.metadata.get("section") if f is not None else None
        fields = {f.name: f for f in dataclasses.fields(cls)} if cls else {}
        if name in fields and fields[name].metadata.get("kind") != "section":
            try:
                check_value(".".join(path), name, value, fields[name].metadata)
            except FieldError as exc:
                raise ScenarioError(f"{source}: {exc} (the file's value, replaced by a "
                                    "command-line option, must still be valid)") from None


_NAME = re.compile(r"[A-Za-z0-9_.-]{1,100}")


def scenario_from_dict(raw: dict, *, source: str = "<scenario>", default_name: str = "scenario",
                       overridden: frozenset | set = frozenset()) -> Scenario:
    """Validate a raw scenario mapping (as from TOML) into a :class:`Scenario`.

    Parameters
    ----------
    raw : the parsed TOML.
    source : the file, named in error messages.
    default_name : the name when ``raw`` has none.
    overridden : dotted keys that ``--set`` gave; errors about them name ``--set``.
    """
    origin = Origin(source, frozenset(overridden))
    tables = sections()
    _check_law_first(raw, origin, tables)
    _check_strategy_first(raw, origin, tables)
    unknown = sorted(set(raw) - set(tables) - set(TOP_LEVEL))
    if unknown:
        raise _unknown(origin, "", unknown, list(TOP_LEVEL) + list(tables),
                       "key(s) or table(s)")
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not _NAME.fullmatch(name) or set(name) == {"."}:
        raise ScenarioError(f"{origin.of('name')}: name = {str(name)[:60]!r}: expected a plain "
                            "name of letters, digits, '_', '-' and '.' (it names the output "
                            "folder renders/<name>/)")
    description = raw.get("description", TOP_DEFAULTS["description"])
    if not isinstance(description, str):
        raise ScenarioError(f"{origin.of('description')}: description = "
                            f"{str(description)[:60]!r}: expected a string (one line shown by "
                            "`quadformation list`)")
    seed = raw.get("seed", TOP_DEFAULTS["seed"])
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ScenarioError(f"{origin.of('seed')}: seed = {str(seed)[:60]}: expected a whole "
                            "number in [0, 2**64)")
    vehicle = raw.get("vehicle", TOP_DEFAULTS["vehicle"])
    if not isinstance(vehicle, str):
        raise ScenarioError(f"{origin.of('vehicle')}: vehicle = {str(vehicle)[:60]!r}: "
                            "expected a bundled vehicle's name or a vehicle .toml path")
    quadrotor_origin = origin
    if vehicle != DEFAULT_VEHICLE or "vehicle" in raw:
        # a vehicle path in a file is relative to the file's folder; one given by --set, to
        # the folder the command runs in
        base = Path.cwd() if "vehicle" in origin.overridden else Path(source).parent
        try:
            values = vehicle_values(vehicle, relative_to=base)
        except ParameterError as exc:
            raise ScenarioError(f"{origin.of('vehicle')}: {exc}") from None
        if vehicle not in vehicle_names():  # a file of one's own: kept by its absolute path
            vehicle = str(vehicle_path(vehicle, relative_to=base).resolve())
        given = raw.get("quadrotor", {})
        if isinstance(given, dict):  # the scenario's own [quadrotor] keys override it
            raw = {**raw, "quadrotor": {**values, **given}}
            quadrotor_origin = _WithVehicle(
                origin.source, origin.overridden, vehicle_file=vehicle,
                vehicle_keys=frozenset(values) - frozenset(given), own_keys=frozenset(given))
    built = {key: build_section(cls, raw.get(key, {}),
                                quadrotor_origin if key == "quadrotor" else origin, key)
             for key, cls in tables.items()}
    # errors found later (sim.Loop.build) name the file and the keys --set changed
    label = source_label(source, overridden)
    sc = Scenario(name=name, description=description, seed=seed, tables=built, source=label,
                  vehicle=vehicle)
    checks.cross_checks(sc, lambda keys, text: _fail(origin, keys, text))
    return sc


def _check_law_first(raw: dict, origin: Origin, tables: dict) -> None:
    """A file flown with a law that is not registered here says so first: its own table
    (``[numpy_pd]``) would otherwise be refused as an unknown table, hiding the cause."""
    control = raw.get("control")
    law = control.get("law") if isinstance(control, dict) else None
    if not isinstance(law, str) or law in law_names():
        return
    try:
        build_section(tables["control"], control, origin, "control")
    except ScenarioError as exc:
        raise UnregisteredLawError(f"{exc} (`quadformation laws` lists the registered laws: an "
                            "installed plug-in registers its own; a law registered from Python "
                            "is known only in the process that registered it)") from None


def _check_strategy_first(raw: dict, origin: Origin, tables: dict) -> None:
    """As :func:`_check_law_first`, for a formation strategy (``formation.mode``) that is not
    registered here: said before its own table is refused as unknown."""
    from quadformation.config.strategies import formation_names

    formation = raw.get("formation")
    mode = formation.get("mode") if isinstance(formation, dict) else None
    if not isinstance(mode, str) or mode in formation_names():
        return
    try:
        build_section(tables["formation"], formation, origin, "formation")
    except ScenarioError as exc:
        raise ScenarioError(f"{exc} (`quadformation formations` lists the registered "
                            "strategies: an installed plug-in registers its own; one "
                            "registered from Python is known only in the process that "
                            "registered it)") from None


def _fail(origin: Origin, keys: tuple[str, ...], text: str):
    raise ScenarioError(f"{origin.of(*keys)}: {text}")


def read_text(p: Path) -> str:
    """The file's text, its size bounded before it is read."""
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot be read ({exc.strerror or type(exc).__name__}); "
                            "check the path and its permissions") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{p}: larger than {MAX_FILE_BYTES // 1024} KiB; a scenario file "
                            "is a few KiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{p}: not a UTF-8 text file") from None


def bundled_scenarios() -> list[Path]:
    """The scenario files that ship with the package."""
    return sorted(SCENARIO_DIR.glob("*.toml"))


def load_scenario(path: str | Path, overrides: list[str] | None = None, *,
                  duration: float | None = None) -> Scenario:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : a TOML file, or the name of a bundled scenario (``x``, ``gusty``, ...:
        :func:`bundled_scenarios`).
    overrides : ``KEY=VALUE`` strings with dotted keys (``quadrotor.mass=0.5``); errors
        about the keys they set name ``--set``.
    duration : s, sets ``sim.duration`` (``--duration``) and shortens ``sim.final_window``
        to fit, before anything is checked: the checks see the flight that will run.

    Raises
    ------
    ScenarioError : naming the file (or ``--set``), the key and what is accepted.
    """
    text = str(path)
    if "\x00" in text:
        raise ScenarioError(f"{text!r}: a scenario path cannot hold a NUL byte")
    p = Path(path)
    try:
        # a file of that name wins; else a bundled name (a folder, e.g. the run folder
        # `run x --out x` made, does not hide the bundled x)
        if not p.is_file() and (SCENARIO_DIR / f"{path}.toml").exists():
            p = SCENARIO_DIR / f"{path}.toml"
        found = p.is_file()
    except OSError as exc:
        raise ScenarioError(f"{text[:200]}: cannot be opened ({exc.strerror or exc})") from None
    if not found:
        names = [q.stem for q in bundled_scenarios()]
        folder = p.is_dir()
        what = "a folder, not a scenario file" if folder else "no such scenario file"
        hint = suggest(text, names)
        if folder and (p / "scenario.toml").is_file():  # a run folder: its resolved scenario
            hint = f"; did you mean {str(p / 'scenario.toml')!r} (the run's scenario)?"
        elif folder:
            hint = ""
        raise ScenarioError(f"{text[:200]}: {what} (bundled: {', '.join(names)}){hint}")
    raw = parse_toml(read_text(p), str(p))
    replaced: dict = {}
    overridden = {apply_override(raw, item, replaced) for item in overrides or []}
    if duration is not None and isinstance(raw.setdefault("sim", {}), dict):
        sim = raw["sim"]
        window = sim.get("final_window", SimSection().final_window)
        set_value(raw, "sim.duration", duration, replaced, label="--duration")
        if (isinstance(window, (int, float)) and not isinstance(window, bool)
                and isinstance(duration, (int, float)) and window > duration):
            set_value(raw, "sim.final_window", duration, replaced, label="--duration")
        overridden |= {"sim.duration", "sim.final_window"}
    _check_replaced(replaced, str(p), sections())
    return scenario_from_dict(raw, source=str(p), default_name=p.stem, overridden=overridden)
