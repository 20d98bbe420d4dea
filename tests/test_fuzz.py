"""Fuzz the scenario loader and the CLI: random structures and values for every key of the
schema, damaged files and ``--set`` texts, run in-process through ``cli.main``.

Properties (docs/reliability.md):
- no exception escapes ``main`` (a traceback is a failure);
- the exit code is 0, 2 or 3 (1 only when an output could not be written after the flight);
- a rejection (2) names the file or ``--set``, and a key it concerns;
- a run that exits 0 (or 3) leaves metrics.json.

Seeded (``derandomize=True``): the same examples every run. The default run draws a few
hundred; ``-m fuzz`` draws many more.
"""

import dataclasses
import itertools
import math
import re
import tomllib

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadformation import cli
from quadformation.config.fields import is_entries
from quadformation.scenario import SCENARIO_DIR, SECTIONS, TOP_LEVEL

#: A top-level key no scenario has (its error names it in quotes).
UNKNOWN_TOP = "bogus"

FLIGHT = ["--no-video", "--no-progress", "--duration", "0.1",
          "--set=output.figures=false", "--set=output.csv=false"]


def _leaves():
    """(dotted key, metadata, default) of every leaf key of the schema."""
    out = []

    def walk(prefix, cls):
        inst = cls()
        for f in dataclasses.fields(cls):
            default = getattr(inst, f.name)
            if dataclasses.is_dataclass(default):
                walk(f"{prefix}.{f.name}", type(default))
            else:
                out.append((f"{prefix}.{f.name}", dict(f.metadata), default))

    for key, cls in SECTIONS.items():
        if is_entries(cls):
            continue  # an array of tables ([[obstacles]]) is not set key by key
        walk(key, cls)
    return out


LEAVES = _leaves()
SECTION_NAMES = sorted({k.rsplit(".", 1)[0] for k, _, _ in LEAVES})
BASES = {p.stem: tomllib.loads(p.read_text()) for p in sorted(SCENARIO_DIR.glob("*.toml"))}

extreme = st.sampled_from([0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 10**400, -(10**400),
                           math.inf, -math.inf, math.nan, 1e-6, 1e6, -1, 2**63, 0.5])
numbers = st.one_of(extreme, st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(min_value=-10**6, max_value=10**6))
wrong = st.one_of(st.text(max_size=6), st.booleans(),
                  st.lists(st.integers(-3, 3), max_size=3),
                  st.dictionaries(st.sampled_from(["a", "mass", "x"]), st.integers(0, 3),
                                  max_size=2))


def _near(default):
    """Values a user might plausibly write: the default scaled a little."""
    factors = st.sampled_from([0.5, 0.8, 0.95, 1.0, 1.05, 1.25, 2.0])
    if isinstance(default, list) and all(isinstance(v, float) for v in default):
        return st.tuples(*[factors] * len(default)).map(
            lambda fs: [v * f for v, f in zip(default, fs)])
    return factors.map(lambda f: default * f)


def value_for(meta, default):
    kind = meta.get("kind", "float")
    if kind in ("float", "optfloat"):
        base = numbers if math.isnan(default) else st.one_of(_near(default), numbers)
    elif kind == "int":
        base = st.one_of(st.just(default), st.integers(-3, 2000), st.sampled_from([10**30]))
    elif kind == "bool":
        base = st.booleans()
    elif kind == "str":
        base = st.one_of(st.sampled_from(list(meta.get("choices") or ["", "x"])),
                         st.text(max_size=12))
    elif kind == "vec3":
        base = st.one_of(_near(default), st.lists(numbers, min_size=2, max_size=4))
    else:  # matrix3
        row = st.lists(st.one_of(st.floats(-5, 5), numbers), min_size=3, max_size=3)
        base = st.lists(st.one_of(row, st.lists(numbers, max_size=4)), max_size=6)
    return st.one_of(base, base, base, wrong)  # mostly the right type


leaf = st.sampled_from(LEAVES)
assignment = leaf.flatmap(lambda kmd: st.tuples(st.just(kmd[0]), value_for(kmd[1], kmd[2])))


def _put(raw: dict, dotted: str, value) -> None:
    node = raw
    *parents, last = dotted.split(".")
    for part in parents:
        child = node.get(part)
        if not isinstance(child, dict):
            child = node[part] = {}
        node = child
    node[last] = value


@st.composite
def scenario_text(draw) -> tuple[bytes, set[str]]:
    """A scenario file (bytes) and the dotted keys that were changed in it."""
    base = draw(st.sampled_from(sorted(BASES) + [""]))
    raw = tomllib.loads(tomli_w.dumps(BASES[base])) if base else {}  # a deep copy
    changed = set()
    for key, value in draw(st.lists(assignment, max_size=3)):
        _put(raw, key, value)
        changed.add(key)
    if draw(st.integers(0, 9)) == 0:  # structural damage
        what = draw(st.sampled_from(["unknown", "section", "top"]))
        if what == "unknown":
            _put(raw, draw(st.sampled_from(SECTION_NAMES)) + ".bogus_key", 1)
        elif what == "section":
            raw[draw(st.sampled_from(sorted(SECTIONS)))] = draw(wrong)
        else:
            raw[draw(st.sampled_from(sorted(TOP_LEVEL) + [UNKNOWN_TOP]))] = draw(
                st.one_of(wrong, st.integers()))
        changed.add("*")
    try:
        text = tomli_w.dumps(raw)
    except (TypeError, ValueError):
        text = ""
    data = text.encode()
    damage = draw(st.integers(0, 14))
    if damage == 0:  # byte-level damage
        pos = draw(st.integers(0, max(len(data) - 1, 0)))
        data = data[:pos] + draw(st.binary(min_size=1, max_size=4)) + data[pos + 1:]
        changed.add("*")
    elif damage == 1:
        data += b"a = " + b"[" * draw(st.integers(30, 3000)) + b"\n"
        changed.add("*")
    elif damage == 2:  # an integer too long for Python's int parser
        data = b"seed = " + b"7" * draw(st.integers(4000, 6000)) + b"\n" + data
        changed.add("*")
    return data, changed


def set_text(value) -> str:
    """The TOML text of one value, as a user would type it after KEY=."""
    if isinstance(value, dict):  # an inline table
        return "{" + ", ".join(f"{k} = {set_text(v)}" for k, v in value.items()) + "}"
    try:
        return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()
    except (TypeError, ValueError, IndexError):
        return str(value)


set_item = st.one_of(
    assignment.map(lambda kv: (kv[0], f"{kv[0]}={set_text(kv[1])}")),
    st.tuples(st.sampled_from([k for k, _, _ in LEAVES]), st.text(max_size=15)).map(
        lambda kv: (kv[0], f"{kv[0]}={kv[1]}")),  # raw text: newlines, quotes, brackets
    st.text(max_size=20).map(lambda t: ("*", t)),  # no '=', odd keys
    # a second assignment smuggled after a newline: must be refused, never dropped
    st.tuples(assignment, assignment).map(
        lambda a: ("+", f"{a[0][0]}={set_text(a[0][1])}\n{a[1][0]}={set_text(a[1][1])}")),
)

KEYISH = re.compile(r"\[[a-z._]+\]|[a-z_]+\.[A-Za-z_]+")  # tables may hold "_"


def _concerns(message: str, key: str) -> bool:
    """Whether a rejection names ``key`` (dotted, ``[section] name``, or its name beside
    its section)."""
    section, _, name = key.rpartition(".")
    return (key in message or f"[{section}] {name}" in message
            or (name in message and (section in message or "--set" in message)))


def check(capsys, tmp_path, counter, data: bytes, changed: set[str], sets: list) -> None:
    i = next(counter)
    path = tmp_path / f"case{i}.toml"
    path.write_bytes(data)
    out_dir = tmp_path / f"out{i}"
    argv = ["run", str(path), *FLIGHT, "--out", str(out_dir)]
    argv += [f"--set={item}" for _, item in sets]
    capsys.readouterr()  # nothing left over from an example that failed
    code = cli.main(argv)  # an exception escaping main fails the example
    out, err = capsys.readouterr()
    assert code in (0, 2, 3) or (code == 1 and "could not write" in out), (code, out, err)
    if any(key == "+" for key, _ in sets):
        assert code == 2, ("text after a --set value was accepted", sets, out, err)
    if code == 2:
        assert err.startswith("error: "), err
        assert str(path) in err or "--set" in err or "--out" in err or "--duration" in err, err
        touched = changed | {k if k != "+" else "*" for k, _ in sets}
        if len(touched) == 1 and "*" not in touched:
            (key,) = touched
            assert _concerns(err, key), (key, err)
        else:
            assert (KEYISH.search(err) or "TOML" in err or "nested" in err or "UTF-8" in err
                    or "KEY" in err or any(f"{key} =" in err or f"'{key}'" in err
                                           for key in (*TOP_LEVEL, UNKNOWN_TOP))), err
    if code in (0, 3):
        assert (out_dir / "metrics.json").is_file(), (code, out, err)


FAST = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
MANY = settings(FAST, max_examples=3000)


def _fuzz(capsys, tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)  # a relative output path stays in tmp_path
    counter = itertools.count()

    @given(case)
    def inner(example):
        data, changed, sets = example
        check(capsys, tmp_path, counter, data, changed, sets)

    return inner


files_and_sets = st.tuples(scenario_text(), st.lists(set_item, max_size=2)).map(
    lambda t: (t[0][0], t[0][1], t[1]))
# a clean bundled file and only --set: exercises the override path and most flights
sets_only = st.tuples(st.sampled_from(sorted(BASES)), st.lists(set_item, min_size=1, max_size=2)
                      ).map(lambda t: ((SCENARIO_DIR / f"{t[0]}.toml").read_bytes(), set(),
                                       t[1]))


def test_fuzz_files(capsys, tmp_path, monkeypatch):
    FAST(_fuzz(capsys, tmp_path, monkeypatch, files_and_sets))()


def test_fuzz_set(capsys, tmp_path, monkeypatch):
    FAST(_fuzz(capsys, tmp_path, monkeypatch, sets_only))()


@pytest.mark.fuzz
@pytest.mark.slow
def test_fuzz_many(capsys, tmp_path, monkeypatch):
    MANY(_fuzz(capsys, tmp_path, monkeypatch, st.one_of(files_and_sets, sets_only)))()
