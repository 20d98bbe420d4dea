"""A run's results as a named object: time-major logs, status, and its file format
(save / load: the one place that writes and reads ``trajectory.npz`` and ``scenario.toml``).

This module imports neither MuJoCo nor numba: metrics, figures and the renderer read a
saved run through :meth:`SimResult.load` (loading the resolved scenario imports the
scenario schema).

On disk (``save``): ``trajectory.npz`` (every array below, names and units, the resolved
scenario as JSON) and ``scenario.toml`` (the resolved scenario, re-runnable).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomli_w

from quadformation.files import prepare_dir, write_atomic
from quadformation.layout import INPUT_NAMES, INPUT_UNITS, POS, STATE_NAMES, STATE_UNITS

if TYPE_CHECKING:  # pragma: no cover
    from quadformation.scenario import Scenario

#: Arrays of a result, in the order they are saved; optional ones may be None.
ARRAYS = ("t", "state", "measured", "qpos", "qvel", "ref", "u", "thrust", "rotor_speed",
          "rotor_speed_cmd", "saturated", "law_log", "wind", "leader_ref")
OPTIONAL = ("measured", "wind", "leader_ref")
#: The arrays of a flight's log (quadformation.loop.LogArrays and quadformation.logstore.LAYOUT
#: use these same names).
FROM_LOG = ("state", "measured", "qpos", "qvel", "ref", "u", "thrust", "rotor_speed_cmd",
            "rotor_speed", "saturated", "law_log")
#: Folder of a run's output where ``quadformation run`` streams the log while flying.
STREAMED = "log"
#: Its folder of the tables a long flight computes ahead of it (``inputs.INPUTS`` is this).
STREAMED_INPUTS = "inputs"


def jsonable(obj):
    """obj with non-finite floats as JSON-safe values (NaN -> null, inf -> "inf")."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


@dataclass(frozen=True)
class SimResult:
    """A run: time-major logs of every drone (drone 0 is the leader) and its status.

    Attributes
    ----------
    scenario : the Scenario that was run.
    t : (T,) s, control-update times.
    state : (T, N, 12) true paper state (Eq. 5) at t.
    measured : (T, N, 12) the state the drones measured (sensor noise and bias), or None
        when they measured the true state.
    qpos : (T, N, 7) MuJoCo free-joint qpos (m, quaternion w x y z) at t.
    qvel : (T, N, 6) MuJoCo free-joint qvel (world linear velocity m/s, body rates rad/s).
    ref : (T, N, 12) reference each drone tracked from t.
    u : (T, N, 4) the law's command (u1 N, u2 N, u3 N, u4 N m), before saturation.
    thrust : (T, N, 4) N, rotor thrusts the plant applied (after saturation and motors).
    rotor_speed : (T, N, 4) rad/s, actual rotor speeds.
    rotor_speed_cmd : (T, N, 4) rad/s, the mixer's commanded speeds (equal to
        rotor_speed without motor dynamics).
    saturated : (T, N, 4) bool, rotor command outside [0, b w_max^2].
    law_log : (T, N, k) what the control law logged (the PDC: rule activations mu).
    wind : (T, N, 3) m/s world-frame wind at each drone, or None in still air.
    leader_ref : (T, 12) the leader's reference, the flight's own input table, carried only
        when ``ref`` was not kept (a batch flown for the arrays ``read`` names,
        :func:`quadformation.batch.simulate_batch`; ``ref`` then has no rows); else None.
        :attr:`leader_reference` reads whichever the result has.
    status : "completed", "diverged" or "interrupted".
    message : why the run stopped early ("" when completed).
    wall_time_s : s of wall-clock time spent in the loop.
    drone_names : (N,) names of the drones in the scene ("leader", "follower1", ...).
    law : the control law's name ("pdc", "lqr", "pid").
    law_log_name : name of ``law_log`` ("mu" for the PDC).
    """

    scenario: Scenario
    t: np.ndarray
    state: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ref: np.ndarray
    u: np.ndarray
    thrust: np.ndarray
    rotor_speed: np.ndarray
    rotor_speed_cmd: np.ndarray
    saturated: np.ndarray
    law_log: np.ndarray
    status: str
    message: str
    wall_time_s: float
    drone_names: tuple[str, ...] = ()
    law: str = "pdc"
    law_log_name: str = "mu"
    measured: np.ndarray | None = None
    wind: np.ndarray | None = None
    leader_ref: np.ndarray | None = None

    @property
    def n_drones(self) -> int:
        return self.state.shape[1]

    @property
    def positions(self) -> np.ndarray:
        """(T, N, 3) m."""
        return self.state[:, :, POS]

    @property
    def leader_reference(self) -> np.ndarray:
        """(T, 12) the reference the leader tracked: ``ref[:, 0]``, or :attr:`leader_ref`
        where ``ref`` was not kept (the same values: the loop copies the table's row into
        the leader's ``ref`` at every update)."""
        return self.ref[:, 0] if self.leader_ref is None else self.leader_ref

    @property
    def sim_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def mu(self) -> np.ndarray:
        """(T, N, r) rule activations of the PDC (the law's log under its PDC name)."""
        return self.law_log

    # --- files -------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """Every present array by name (the optional ones only when logged)."""
        return {name: getattr(self, name) for name in ARRAYS
                if getattr(self, name) is not None}

    def save(self, out_dir: str | Path) -> Path:
        """Write ``trajectory.npz`` and ``scenario.toml`` into out_dir; returns out_dir."""
        out_dir = prepare_dir(Path(out_dir))
        write_npz(self, out_dir / "trajectory.npz")
        write_scenario(self.scenario, out_dir / "scenario.toml", law=self.law)
        return out_dir

    @classmethod
    def load(cls, out_dir: str | Path) -> "SimResult":
        """Read a run written by :meth:`save` (or ``quadformation run``) back."""
        from quadformation.errors import OutputError
        from quadformation.scenario import load_scenario

        out_dir = Path(out_dir)
        if not out_dir.is_dir():
            raise OutputError(f"{out_dir} is not a saved run: "
                              + ("no such folder" if not out_dir.exists() else "not a folder"))
        npz, toml = out_dir / "trajectory.npz", out_dir / "scenario.toml"
        if not npz.is_file() and (out_dir / STREAMED / "progress.json").is_file():
            return cls.from_log(out_dir / STREAMED)
        for p in (npz, toml):
            if not p.is_file():
                raise OutputError(f"{out_dir} is not a saved run: {p.name} is missing")
        sc = load_scenario(toml)
        with np.load(npz) as z:
            data = {k: z[k] for k in z.files}
        kw: dict[str, Any] = {name: data.get(name) for name in ARRAYS}
        if kw["law_log"] is None and "mu" in data:  # logs of version 0.1
            kw["law_log"] = data["mu"]
        for name in ("qvel", "rotor_speed_cmd"):
            if kw[name] is None:
                raise OutputError(f"{npz}: no {name!r} array (written by an older version); "
                                  "fly the scenario again")
        meta = json.loads(str(data["meta"])) if "meta" in data else {}
        return cls(scenario=sc, status=str(data.get("status", "completed")),
                   message=str(data.get("message", "")),
                   wall_time_s=float(meta.get("wall_time_s", 0.0)),
                   drone_names=tuple(str(s) for s in data.get("drone_names", [])),
                   law=str(meta.get("law", "pdc")),
                   law_log_name=str(meta.get("law_log_name", "mu")), **kw)

    @classmethod
    def from_log_arrays(cls, scenario: Scenario, t: np.ndarray, arrays: dict, *, rows: int,
                        measured: bool, wind: np.ndarray | None,
                        leader_ref: np.ndarray | None = None, **facts) -> "SimResult":
        """A result from a flight's log arrays, named as the log names them
        (:data:`FROM_LOG`), cut to their first ``rows`` rows, as are ``wind`` and
        ``leader_ref`` (:attr:`leader_ref`); ``facts`` are the other fields (status,
        message, wall_time_s, drone_names, law, law_log_name)."""
        kw = {name: arrays[name][:rows] for name in FROM_LOG if name in arrays}
        if not measured:
            kw["measured"] = None  # the measured-state array is the true state itself
        return cls(scenario=scenario, t=t[:rows], wind=None if wind is None else wind[:rows],
                   leader_ref=None if leader_ref is None else leader_ref[:rows], **kw, **facts)

    @classmethod
    def from_log(cls, log_dir: str | Path) -> "SimResult":
        """The complete rows of a log streamed by ``simulate(..., log_dir=...)``, e.g. of a
        flight whose process was killed (its status then reads "flying") or of a run too
        large for trajectory.npz (``quadformation.outputs.write_run``), mapped from disk:
        its arrays are read-only views of the files, not copies."""
        from quadformation import logstore
        from quadformation.scenario import load_scenario

        log_dir = Path(log_dir)
        arrays, progress = logstore.read_log(log_dir)
        rows = int(progress["rows"])
        times = log_dir / STREAMED_INPUTS / "t.npy"  # a long flight's times, computed ahead
        t = (np.load(times, mmap_mode="r")[:rows] if times.is_file()
             else np.arange(rows) * float(progress["dt"]))  # the same values
        return cls.from_log_arrays(
            load_scenario(log_dir / "scenario.toml"), t,
            arrays, rows=rows, measured=bool(progress.get("measured", "measured" in arrays)),
            wind=arrays.get("wind"), status=str(progress["status"]),
            message=str(progress.get("message", "")),
            wall_time_s=float(progress.get("wall_time_s", 0.0)),
            drone_names=tuple(progress.get("drone_names", ())),
            law=str(progress.get("law", "pdc")),
            law_log_name=str(progress.get("law_log_name", "mu")))

    def meta(self) -> dict:
        """Scalar facts saved beside the arrays."""
        return {"wall_time_s": self.wall_time_s, "law": self.law,
                "law_log_name": self.law_log_name}


__all__ = ["SimResult", "ARRAYS", "jsonable", "STATE_NAMES", "STATE_UNITS", "INPUT_NAMES",
           "INPUT_UNITS"]


# --- the run's file format -----------------------------------------------------------------

def write_npz(res: SimResult, path: Path) -> Path:
    """The run's arrays, names, units, status and resolved scenario as ``trajectory.npz``."""
    return write_atomic(path, lambda tmp: _savez(res, tmp))


def _savez(res: SimResult, path: Path) -> None:
    sc = res.scenario
    np.savez_compressed(
        path, **res.arrays(), drone_names=np.array(res.drone_names),
        meta=np.array(json.dumps(jsonable(res.meta()))),
        state_names=np.array(STATE_NAMES), state_units=np.array(STATE_UNITS),
        input_names=np.array(INPUT_NAMES), input_units=np.array(INPUT_UNITS),
        status=np.array(res.status), message=np.array(res.message),
        scenario=np.array(json.dumps(jsonable(sc.resolved()))))


def write_scenario(sc, path: Path, *, law: str = "") -> Path:
    """The resolved Scenario ``sc`` as TOML (every default written out, re-runnable).

    ``law``: the name of the law that flew, when it was not ``[control] law`` (an object
    given to ``simulate(law=...)``): the header says so, since running the file would fly
    ``[control] law`` instead."""
    if law and law != sc.control.law:
        text = (f"# Resolved scenario: every default written out. Flown with the law object "
                f"{law!r} given to\n# simulate(law=...), not [control] law = "
                f"{sc.control.law!r} below: `quadformation run` on this file\n# flies "
                f"[control] law; fly it again from Python, with the same law object.\n")
    else:
        text = ("# Resolved scenario: every default written out. Re-run with\n"
                f"#   quadformation run {path}\n")
    if sc.vehicle.endswith(".toml"):
        text += (f"# [quadrotor]: every value, from the vehicle file {sc.vehicle} and the "
                 "scenario's own keys\n")
    text += tomli_w.dumps(sc.resolved())
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
