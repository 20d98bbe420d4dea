"""A sweep's results folder: rows as atomic Arrow IPC chunks while it runs
(:class:`ResultsDir`), the manifest that lets a folder resume only its own sweep."""

from __future__ import annotations

import json
import shlex
import tomllib
from pathlib import Path
from typing import Any, Sequence

import tomli_w

from quadformation.errors import OutputError
from quadformation.files import write_atomic
from quadformation.sweeps.spec import (Sample, SweepError, SweepSpec, _is_number,
                                       in_file_terms, toml_value)
from quadformation.sweeps.worker import _metric_fields


def _column_type(values: list):
    import pyarrow as pa

    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(_is_number(v) or isinstance(v, float) for v in values):
        return pa.float64()
    return pa.string()


def _cell(value: Any, kind) -> Any:
    import pyarrow as pa

    if kind == pa.string() and value is not None and not isinstance(value, str):
        return toml_value(value)  # (None: a cell the row has no value for, e.g. an error's)
    return value


def row_schema(spec: SweepSpec, samples: Sequence[Sample]):
    """The results table's schema: ids, swept values, overrides, outcome, metrics, times."""
    import pyarrow as pa

    cols = [("sample_id", pa.int64()), ("seed", pa.int64())]
    cols += [(k, _column_type([s.values[k] for s in samples])) for k in spec.axes]
    cols += [("overrides", pa.string()), ("status", pa.string()), ("message", pa.string()),
             ("success", pa.bool_())]
    kinds = {"int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}
    for name, typ in _metric_fields():
        cols.append((name, kinds.get(getattr(typ, "__name__", typ), pa.float64())))
    cols.append(("sample_wall_time_s", pa.float64()))
    return pa.schema(cols)


def _is_success(spec: SweepSpec, row: dict) -> bool:
    if row["status"] != "completed":
        return False
    return all(row.get(k) is not None and row[k] <= bound for k, bound in spec.success.items())


def make_row(spec: SweepSpec, sample: Sample, result: dict) -> dict:
    """The table row of a sample from its worker's result."""
    row = {"sample_id": sample.sample_id, "seed": sample.seed, **sample.values,
           "overrides": shlex.join(x for o in sample.overrides for x in ("--set", o))}
    row.update({k: v for k, v in result.items() if k != "sample_id"})
    if row.get("status") == "error" and row.get("message"):
        row["message"] = in_file_terms(spec, row["message"])
    row["success"] = _is_success(spec, row)
    return row


class ResultsDir:
    """The output folder of a sweep::

        sweep.toml          the sweep file as run (for --resume and sweep-plot)
        sweep.json          where it was read from, its base, and fingerprints of what
                            the samples read (the base's resolved values, vehicle files)
        samples.jsonl       the design: one line per sample (id, seed, values, overrides)
        rows/NNNNNN.arrow   finished rows, Arrow IPC chunks, each written atomically
        logs/               sample-NNNNNN.npz per kept sample (--keep-logs)
        results.parquet / results.csv / summary.md / *.png   at the end
    """

    def __init__(self, path: Path, schema):
        self.path = Path(path)
        self.rows_dir = self.path / "rows"
        self.logs_dir = self.path / "logs"
        self.schema = schema
        self._next: int | None = None  # index of the next chunk

    def chunk_paths(self) -> list[Path]:
        """The finished chunks; a temporary one left by a killed write (hidden, named by
        :func:`quadformation.files.atomic_path`) is not one of them."""
        return sorted(p for p in self.rows_dir.glob("*.arrow") if not p.name.startswith("."))

    def write_chunk(self, rows: list[dict]) -> Path | None:
        """Write rows as one new chunk (atomically: temp file, then os.replace)."""
        import pyarrow as pa

        if not rows:
            return None
        if self._next is None:
            existing = self.chunk_paths()
            self._next = int(existing[-1].stem) + 1 if existing else 0
        index, self._next = self._next, self._next + 1
        cols = {f.name: [_cell(r.get(f.name), f.type) for r in rows] for f in self.schema}
        table = pa.table(cols, schema=self.schema)

        def write(tmp: Path):
            with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, self.schema) as w:
                w.write_table(table)
        return write_atomic(self.rows_dir / f"{index:06d}.arrow", write)

    def read_rows(self):
        """Every chunk's rows as one table (the last row of a sample wins)."""
        import pyarrow as pa

        tables = []
        for p in self.chunk_paths():
            with pa.memory_map(str(p)) as src:
                tables.append(pa.ipc.open_file(src).read_all().cast(self.schema))
        if not tables:
            return self.schema.empty_table()
        t = pa.concat_tables(tables)
        ids = t.column("sample_id").to_pylist()
        last = {sid: i for i, sid in enumerate(ids)}
        keep = sorted(last.values(), key=lambda i: ids[i])
        return t.take(keep)


def input_fingerprints(spec: SweepSpec, samples: Sequence[Sample]) -> dict:
    """What the samples read besides the sweep file, fingerprinted: the base scenario's
    resolved values (its vehicle's included) and each vehicle file the samples name, by
    SHA-256. A resume refuses a folder whose inputs changed since it was started: its rows
    would mix two designs."""
    import hashlib

    from quadformation.config.vehicle import vehicle_names
    from quadformation.errors import QuadformationError
    from quadformation.scenario import load_scenario

    def digest(data: bytes) -> str:
        return hashlib.sha256(data).hexdigest()

    try:
        base = digest(tomli_w.dumps(load_scenario(spec.base).resolved()).encode())
    except (QuadformationError, OSError, TypeError, ValueError) as exc:  # reported per row
        base = f"not loadable: {type(exc).__name__}"
    vehicles = {}
    for s in samples:
        for o in s.overrides:
            key, _, value = o.partition("=")
            if key != "vehicle":
                continue
            name = tomllib.loads(f"v = {value}")["v"]
            if isinstance(name, str) and name not in vehicle_names() and name not in vehicles:
                try:
                    vehicles[name] = digest(Path(name).read_bytes())
                except OSError as exc:
                    vehicles[name] = f"not readable: {exc.strerror or type(exc).__name__}"
    return {"base_values": base, "vehicle_files": vehicles}


def _check_inputs(path: Path, spec: SweepSpec, samples: Sequence[Sample]) -> None:
    try:
        old = json.loads((path / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return  # a folder started before sweep.json was written: nothing to compare
    if "base_values" not in old:
        return  # started before the inputs were fingerprinted
    new = input_fingerprints(spec, samples)
    if old["base_values"] != new["base_values"]:
        raise SweepError(f"{path}: the base scenario {spec.base} is not the one this folder was "
                         "started with (its resolved values differ: sweep.json); its rows "
                         "would mix two designs. Restore it, or choose another --out")
    for name, was in old.get("vehicle_files", {}).items():
        if new["vehicle_files"].get(name) != was:
            raise SweepError(f"{path}: the vehicle file {name} is not the one this folder was "
                             "started with (sweep.json); its rows would mix two designs. "
                             "Restore it, or choose another --out")


def _write_manifest(path: Path, spec: SweepSpec, samples: Sequence[Sample]) -> None:
    lines = [json.dumps({"sample_id": s.sample_id, "seed": s.seed,
                         "overrides": list(s.overrides)}) for s in samples]
    write_atomic(path / "samples.jsonl",
                  lambda tmp: tmp.write_text("\n".join(lines) + "\n", encoding="utf-8"))


def _check_manifest(path: Path, samples: Sequence[Sample]) -> None:
    try:
        lines = (path / "samples.jsonl").read_text(encoding="utf-8").splitlines()
        old = [(d["sample_id"], d["seed"], tuple(d["overrides"])) for d in map(json.loads, lines)]
    except (OSError, ValueError, KeyError) as exc:
        raise SweepError(f"{path}/samples.jsonl: cannot read the design of the sweep to resume "
                         f"({exc}); start again with another --out") from None
    new = [(s.sample_id, s.seed, s.overrides) for s in samples]
    if old != new:
        from quadformation.batch import BATCH_SETTINGS

        batch = {f"{k}={toml_value(v)}" for k, v in BATCH_SETTINGS.items()}

        def unbatched(design):
            return [(i, seed, tuple(o for o in ov if o not in batch)) for i, seed, ov in design]

        if unbatched(old) == unbatched(new):  # the same samples, flown another way
            was = any(o in batch for _, _, ov in old for o in ov)
            raise SweepError(
                f"{path}: this folder's samples flew "
                + ("batched (worlds of one model: contacts off, the wrench path)" if was else
                   "each alone (--batch 1: contacts on)")
                + "; resume them the same way ("
                + ("without --batch 1" if was else "--batch 1") + "), or choose another --out")
        raise SweepError(f"{path}: the sweep file's samples differ from those this folder was "
                         "started with (samples.jsonl); resume with the same file, or choose "
                         "another --out")


def keep_log_ids(option: str | None, n_samples: int) -> set[int]:
    """Sample ids whose logs to keep: None -> none, "all" -> every one, "1,5,9" -> those."""
    if option is None:
        return set()
    if option == "all":
        return set(range(n_samples))
    try:
        ids = {int(x) for x in option.split(",") if x.strip()}
    except ValueError:
        raise SweepError(f"--keep-logs {option!r}: expected no value (every sample) or a comma "
                         "list of sample ids, e.g. 0,5,12") from None
    bad = sorted(i for i in ids if not 0 <= i < n_samples)
    if bad:
        raise SweepError(f"--keep-logs: sample ids {bad} are outside 0..{n_samples - 1}")
    return ids


def prepare_out_dir(spec: SweepSpec, samples: Sequence[Sample], out_dir: Path, *,
                    resume: bool) -> ResultsDir:
    """Create (or check, when resuming) a results folder for this sweep."""
    out_dir = Path(out_dir)
    rd = ResultsDir(out_dir, row_schema(spec, samples))
    started = (out_dir / "samples.jsonl").exists()
    if started and not resume:
        raise SweepError(f"{out_dir} already holds a sweep; pass --resume to continue it, or "
                         "choose another --out")
    from quadformation.outputs import RUN_FILES

    held = [name for name in RUN_FILES if (out_dir / name).exists()]
    if not started and held:
        raise SweepError(f"{out_dir} holds a run ({', '.join(held[:3])}); a sweep's table and "
                         "figures would mix with its files: choose another --out")
    try:
        rd.rows_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the sweep folder {out_dir}: {exc.strerror or exc}; "
                          "choose another with --out") from None
    if started:
        _check_manifest(out_dir, samples)
        _check_success(out_dir, spec)
        _check_inputs(out_dir, spec, samples)
    return rd


def _check_success(path: Path, spec: SweepSpec) -> None:
    """A resumed sweep judges its new rows by the folder's [success] bounds: the table's
    success column and the summary's counts would otherwise mix two of them."""
    stored = path / "sweep.toml"
    try:
        old = tomllib.loads(stored.read_text(encoding="utf-8")).get("success", {})
    except FileNotFoundError:
        return  # a folder started before sweep.toml was written: nothing to compare
    except (OSError, ValueError) as exc:
        raise SweepError(f"{stored}: cannot read the sweep this folder was started with "
                         f"({exc}); start again with another --out") from None
    new = dict(spec.success)
    if {k: float(v) for k, v in old.items()} != {k: float(v) for k, v in new.items()}:
        raise SweepError(f"{path}: the sweep file's [success] ({_bounds(new)}) differs from the "
                         f"one this folder was started with ({_bounds(old)}, sweep.toml); "
                         "resume with the same bounds, or choose another --out")


def _bounds(success: dict) -> str:
    return ", ".join(f"{k} <= {v:g}" for k, v in sorted(success.items())) or "none"


def start_out_dir(spec: SweepSpec, samples: Sequence[Sample], rd: ResultsDir) -> None:
    """Write the design into a new results folder (once the executor is up, so that a
    scheduler that cannot be reached leaves no half-started sweep behind)."""
    out_dir = rd.path
    if not (out_dir / "samples.jsonl").exists():
        src = Path(spec.source)
        text = src.read_text(encoding="utf-8") if src.is_file() else tomli_w.dumps(
            {"base": spec.base, "success": dict(spec.success)})
        write_atomic(out_dir / "sweep.toml", lambda tmp: tmp.write_text(text, encoding="utf-8"))
        info = json.dumps({"source": spec.source, "base": spec.base,
                           **input_fingerprints(spec, samples)}, indent=1) + "\n"
        write_atomic(out_dir / "sweep.json", lambda tmp: tmp.write_text(info, encoding="utf-8"))
        _write_manifest(out_dir, spec, samples)
