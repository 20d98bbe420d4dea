"""Scenario files: TOML schema, documented defaults, validation and ``--set`` overrides.

Every key has a default, a unit and a description here; ``scenarios/README.md`` is
generated from this schema (``python -m quadformation.scenario``). Unknown keys, wrong
types and non-physical values raise :class:`ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadformation import disturbances, logstore
from quadformation.layout import NX
from quadformation.control import TRIMS, LqrWeights
from quadformation.dynamics import AeroSwitches
from quadformation.law import LAWS
from quadformation.errors import ParameterError, ScenarioError
from quadformation.formation import MODES, FormationConfig, neighbour_distance, polygon_offsets
from quadformation.fuzzy import RuleBase
from quadformation.params import QuadrotorParams
from quadformation.pid import PIDGains
from quadformation.references import SinePath, WaypointPath, step_waypoints
from quadformation.render import VideoOptions
from quadformation.resources import scenario_dir
from quadformation.schema import key as _f
from quadformation.scene import INTEGRATORS

#: Largest log a run may preallocate (the time-major arrays of every drone).
LOG_BUDGET_BYTES = 4 * 2**30
#: Largest scenario file read, bytes, and deepest nesting of arrays and inline tables in
#: it or in a ``--set`` value (checked before parsing: the TOML parser recurses).
MAX_FILE_BYTES = 2**20
MAX_NESTING = 32
#: Bounds of derived quantities, checked at load (see docs/reliability.md).
MAX_STEPS = 10_000          # waypoints of a steps path
MAX_RULES = 200             # custom rule-base centres
MAX_FOLLOWERS = 1000
MAX_THRUST_TO_WEIGHT = 1000.0
MAX_SINE_ACCEL = 10 * 9.81  # m/s^2, peak A w^2 of a sine path per axis
#: Plausible range of each [quadrotor] value alone (SI units of QuadrotorParams): values
#: beyond them make the LQR design or MuJoCo's compiler ill-conditioned, or overflow.
QUADROTOR_RANGES: dict[str, tuple[float, float]] = {
    "mass": (0.01, 100.0), "arm_length": (0.01, 5.0),
    "Ix": (1e-7, 100.0), "Iy": (1e-7, 100.0), "Iz": (1e-7, 100.0),
    "thrust_coeff": (1e-12, 1.0), "drag_coeff": (1e-14, 1.0), "rotor_inertia": (1e-12, 1.0),
    "Kfax": (0.0, 1.0), "Kfay": (0.0, 1.0), "Kfaz": (0.0, 1.0),
    "Kftx": (0.0, 100.0), "Kfty": (0.0, 100.0), "Kftz": (0.0, 100.0),
    "max_rotor_speed": (1.0, 1e5), "gravity": (0.5, 50.0),
    "drag_area_x": (0.0, 10.0), "drag_area_y": (0.0, 10.0), "drag_area_z": (0.0, 10.0),
    "air_density": (0.01, 100.0),
}
SCENARIO_DIR = scenario_dir()
PATHS = ("steps", "waypoints", "sine")


@dataclass(frozen=True)
class SimSection:
    duration: float = _f(40.0, "s", "simulated time", gt=0, le=86400.0)
    timestep: float = _f(0.001, "s", "physics step of MuJoCo", ge=1e-5, le=0.01)
    control_rate: float = _f(250.0, "Hz", "controller update rate; a whole number of physics "
                             "steps per update", ge=1.0, le=10000.0)
    integrator: str = _f("euler", "-", "MuJoCo integrator", kind="str",
                         choices=tuple(INTEGRATORS))
    damping: str = _f("implicit", "-", "how MuJoCo's Euler step takes the linear friction "
                      "(free-joint damping): implicit (its default: one factorization of M + h D "
                      "per step) or explicit (a force from the step's velocity, like every "
                      "other force; 15 % cheaper steps, moves the x case by 0.4 um); batched "
                      "sweeps fly with explicit; euler only", kind="str",
                      choices=("implicit", "explicit"))
    aero_update: str = _f("control", "-", "recompute rotational friction and gyroscopic "
                          "torques every control update or every physics step", kind="str",
                          choices=("control", "physics"))
    engine: str = _f("fast", "-", "fast: the compiled loop (quadformation/loop.py); "
                     "reference: the same per-drone functions run un-compiled (slow, "
                     "readable, debuggable)",
                     kind="str", choices=("fast", "reference"))
    actuation: str = _f("auto", "-", "rotors: four thrust motors per drone (the paper's "
                        "scenes); wrench: the same total wrench through qfrc_applied (scales "
                        "to large formations); auto: rotors up to 16 drones", kind="str",
                        choices=("auto", "rotors", "wrench"))
    contacts: str = _f("on", "-", "on: MuJoCo detects contacts (floor, drone against drone); "
                       "off: contact detection disabled (faster; a flight with no contact is "
                       "unchanged, and metrics.json flags one in which a contact would have "
                       "occurred); batched sweeps fly with off", kind="str",
                       choices=("on", "off"))
    final_window: float = _f(5.0, "s", "window at the end of the run over which formation "
                             "metrics are taken", gt=0)
    max_tilt_deg: float = _f(80.0, "deg", "a drone tilted beyond this is taken to have "
                             "crashed: the run stops as diverged", gt=0, le=89.0)
    max_distance: float = _f(1000.0, "m", "a drone farther than this from the origin along "
                             "any axis is taken to have diverged", gt=0)


@dataclass(frozen=True)
class FuzzySection:
    rule_base: str = _f("paper", "-", "paper: the 9 operating points of Section 3.2; grid: "
                        "3 x 3 x 3 = 27 points; custom: centres_deg", kind="str",
                        choices=("paper", "grid", "custom"))
    tilt_spacing_deg: float = _f(30.0, "deg", "roll/pitch operating points at 0 and +-this",
                                 ge=1.0, le=60.0)
    yaw_spacing_deg: float = _f(60.0, "deg", "yaw operating points at 0 and +-this", ge=1.0,
                                le=180.0)
    sigma_tilt_deg: float = _f(math.nan, "deg", "Gaussian width for roll and pitch (default: "
                               "spacing / (2 sqrt(2 ln 2)), neighbours cross at 0.5)",
                               kind="optfloat", ge=0.1, le=360.0)
    sigma_yaw_deg: float = _f(math.nan, "deg", "Gaussian width for yaw (default as above)",
                              kind="optfloat", ge=0.1, le=360.0)
    centres_deg: list = _f([], "deg", "custom rule base: list of [phi, theta, psi]",
                           kind="matrix3")


@dataclass(frozen=True)
class ControlSection:
    law: str = _f("pdc", "-", "pdc: the paper's T-S PDC (one LQR per rule, blended); lqr: one "
                  "LQR at hover with the same Q and R (the single-model baseline); pid: a "
                  "cascaded position-attitude-rate PID ([pid] gains)", kind="str",
                  choices=LAWS)
    trim: str = _f("attitude", "-", "rules: blend the rules' trims u_i (paper's form, ~1.4 cm "
                   "altitude bias); attitude: exact m g / (cos phi cos theta)", kind="str",
                   choices=TRIMS)


@dataclass(frozen=True)
class SineSection:
    centre: list = _f([4.0, 2.0, 3.0], "m", "centre c of r(t) = c + A sin(w t + phi)",
                      kind="vec3")
    amplitude: list = _f([3.0, 2.0, 1.0], "m", "amplitude A per axis", kind="vec3")
    omega: list = _f([0.25, 0.35, 0.3], "rad/s", "angular frequency w per axis", kind="vec3")
    phase: list = _f([-1.5707963267948966, -1.5707963267948966, -1.5707963267948966], "rad",
                     "phase phi per axis (-pi/2 starts at rest at c - A)", kind="vec3")


@dataclass(frozen=True)
class LeaderSection:
    start: list = _f([1.0, 0.0, 2.0], "m", "initial position (paper: (1, 0, 2))", kind="vec3")
    yaw_deg: float = _f(0.0, "deg", "heading held by the leader", ge=-360.0, le=360.0)
    path: str = _f("steps", "-", "steps: start to goal in steps of `step`; waypoints: the "
                   "`waypoints` list; sine: [leader.sine]", kind="str", choices=PATHS)
    goal: list = _f([7.0, 0.0, 2.0], "m", "final position of a steps path", kind="vec3")
    step: float = _f(1.0, "m", "largest step per axis of a steps path", ge=0.01)
    waypoints: list = _f([], "m", "waypoints path: list of [x, y, z] after the start",
                         kind="matrix3")
    move_time: float = _f(2.5, "s", "duration of each minimum-jerk move (down to 1 ms: a "
                          "step)", ge=0.001, le=1e5)
    dwell: float = _f(1.5, "s", "hover at each waypoint before the next move", ge=0,
                     le=1e5)
    hold: float = _f(2.0, "s", "hover at the start before moving", ge=0, le=1e5)
    feedforward: bool = _f(True, "-", "give the leader's reference the roll and pitch that "
                           "its reference acceleration needs (not in the paper; removes the "
                           "tracking lag of a tilt-free reference)", kind="bool")
    sine: SineSection = field(default_factory=SineSection)


@dataclass(frozen=True)
class FormationSection:
    mode: str = _f("potential", "-", "potential: Eq. (30)-(36); offsets: Eq. (27)", kind="str",
                   choices=MODES)
    radius: float = _f(1.5, "m", "R, leader-follower distance", gt=0)
    n_followers: int = _f(3, "-", "followers placed on a polygon when `followers` is empty",
                          kind="int", gt=0, le=MAX_FOLLOWERS)
    neighbour_distance: float = _f(math.nan, "m", "d between adjacent followers (default "
                                   "2 R sin(pi / n))", kind="optfloat", gt=0)
    k_att: float = _f(1.0, "-", "attraction gain (m of reference shift per m of radial "
                      "error); stable range in docs/formation.md", ge=0,
                      le=1000.0)
    k_rep: float = _f(1.0, "-", "repulsion gain (m per m)", ge=0, le=1000.0)
    k_damp: float = _f(0.0, "s", "D_a: velocity-matching gain on v_leader - v_follower", ge=0,
                       le=1000.0)
    followers: list = _f([], "m", "initial follower positions [x, y, z] (default: polygon of "
                         "radius R around the leader start)", kind="matrix3")
    offsets: list = _f([], "m", "offsets mode: follower offsets from the leader (default: "
                       "horizontal polygon of radius R, its vertices given to the followers "
                       "in the order they start around the leader)", kind="matrix3")


@dataclass(frozen=True)
class OutputSection:
    dir: str = _f("", "-", "output folder (default renders/<name>/; relative to the current "
                  "directory)", kind="str")
    video: bool = _f(True, "-", "render an MP4 of the run", kind="bool")
    csv: bool = _f(True, "-", "also write trajectory.csv", kind="bool")
    figures: bool = _f(True, "-", "write the figures", kind="bool")


#: Top-level sections and the dataclass of each (quadrotor and lqr use the model's own).
SECTIONS: dict[str, type] = {
    "sim": SimSection, "quadrotor": QuadrotorParams, "aero": AeroSwitches,
    "fuzzy": FuzzySection, "lqr": LqrWeights, "pid": PIDGains, "control": ControlSection,
    "leader": LeaderSection, "formation": FormationSection, "output": OutputSection,
    # [video] is the renderer's own options: their fields carry the schema metadata.
    "video": VideoOptions, **disturbances.SECTIONS,
}
TOP_LEVEL = {"name": "scenario name (default: the file name)",
             "description": "one line shown by `quadformation list`",
             "seed": "seed of every random draw (int >= 0): each feature (wind, sensors, links) "
                     "draws from its own generator derived from it (numpy SeedSequence.spawn), "
                     "so the same seed re-flies a noisy run exactly; flights without random "
                     "features draw nothing"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every section with defaults filled in."""

    name: str
    description: str
    seed: int
    sim: SimSection
    quadrotor: QuadrotorParams
    aero: AeroSwitches
    fuzzy: FuzzySection
    lqr: LqrWeights
    pid: PIDGains
    control: ControlSection
    leader: LeaderSection
    formation: FormationSection
    output: OutputSection
    video: VideoOptions
    wind: disturbances.WindSection
    sensors: disturbances.SensorsSection
    plant: disturbances.PlantSection
    motors: disturbances.MotorsSection
    links: disturbances.LinksSection
    source: str = ""

    # Derived values --------------------------------------------------------------
    @property
    def n_followers(self) -> int:
        return len(self.follower_start)

    @property
    def follower_start(self) -> np.ndarray:
        """(n, 3) m initial follower positions."""
        f = self.formation
        if f.followers:
            return np.asarray(f.followers, dtype=float)
        return np.asarray(self.leader.start) + polygon_offsets(f.radius, f.n_followers,
                                                               phase=-np.pi / 2)

    @property
    def initial_positions(self) -> np.ndarray:
        """(1 + n, 3) m, leader first."""
        return np.vstack([np.asarray(self.leader.start, dtype=float), self.follower_start])

    @property
    def d(self) -> float:
        f = self.formation
        if math.isnan(f.neighbour_distance):
            return neighbour_distance(f.radius, self.n_followers)
        return f.neighbour_distance

    def formation_config(self) -> FormationConfig:
        f = self.formation
        if f.offsets:
            offsets = np.asarray(f.offsets, dtype=float)
        else:
            # A polygon whose vertices go to the followers in the order they start around
            # the leader, the first at its own bearing: nobody crosses the formation.
            rel = self.follower_start - np.asarray(self.leader.start, dtype=float)
            bearing = np.arctan2(rel[:, 1], rel[:, 0])
            order = np.argsort(bearing, kind="stable")
            offsets = np.empty((self.n_followers, 3))
            offsets[order] = polygon_offsets(f.radius, self.n_followers,
                                             phase=float(bearing[order[0]]))
        return FormationConfig(mode=f.mode, radius=f.radius, neighbour_distance=self.d,
                               k_att=f.k_att, k_rep=f.k_rep, k_damp=f.k_damp, offsets=offsets)

    def rule_base(self) -> RuleBase:
        z = self.fuzzy
        return RuleBase.make(
            z.rule_base, tilt_deg=z.tilt_spacing_deg, yaw_deg=z.yaw_spacing_deg,
            sigma_tilt_deg=None if math.isnan(z.sigma_tilt_deg) else z.sigma_tilt_deg,
            sigma_yaw_deg=None if math.isnan(z.sigma_yaw_deg) else z.sigma_yaw_deg,
            centres_deg=np.asarray(z.centres_deg) if z.centres_deg else None)

    def leader_path(self) -> WaypointPath | SinePath:
        ld = self.leader
        start = np.asarray(ld.start, dtype=float)
        if ld.path == "sine":
            s = ld.sine
            return SinePath(centre=np.asarray(s.centre), amplitude=np.asarray(s.amplitude),
                            omega=np.asarray(s.omega), phase=np.asarray(s.phase), hold=ld.hold)
        if ld.path == "steps":
            wp = step_waypoints(start, np.asarray(ld.goal, dtype=float), ld.step)
        else:
            wp = np.vstack([start, np.asarray(ld.waypoints, dtype=float).reshape(-1, 3)])
        return WaypointPath(waypoints=wp, move_time=ld.move_time, dwell=ld.dwell, hold=ld.hold)

    @property
    def substeps(self) -> int:
        return int(round(1.0 / (self.sim.control_rate * self.sim.timestep)))

    def output_dir(self, override: str | None = None) -> Path:
        if override:
            return Path(override)
        if self.output.dir:
            return Path(self.output.dir)
        return Path("renders") / self.name

    def resolved(self) -> dict:
        """The scenario as a plain dict with every computed default written out."""
        def plain(obj):
            if dataclasses.is_dataclass(obj):
                return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
            if isinstance(obj, np.ndarray):
                return obj.tolist()
            if isinstance(obj, list):
                return [plain(v) for v in obj]
            return obj
        out: dict[str, Any] = {"name": self.name, "description": self.description,
                               "seed": self.seed}
        for key in SECTIONS:
            section = getattr(self, key)
            out[key] = plain(disturbances.resolved_section(section)
                             if key in disturbances.SECTIONS else section)
        rb = self.rule_base()
        out["fuzzy"]["sigma_tilt_deg"] = float(np.rad2deg(rb.sigmas[0]))
        out["fuzzy"]["sigma_yaw_deg"] = float(np.rad2deg(rb.sigmas[2]))
        out["formation"]["neighbour_distance"] = self.d
        out["formation"]["followers"] = self.follower_start.tolist()
        out["formation"]["n_followers"] = self.n_followers
        out["formation"]["offsets"] = self.formation_config().offsets.tolist()
        return out


# --- loading ---------------------------------------------------------------------

@dataclass(frozen=True)
class _Origin:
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


def _check_value(where: str, key: str, value: Any, meta: dict) -> Any:
    """Type- and range-check one value against its schema metadata; return it normalized."""
    kind = meta.get("kind", "float")
    unit = meta.get("unit", "")
    unit_txt = f" ({unit})" if unit and unit != "-" else ""

    def shown(v) -> str:
        text = repr(v)
        return text if len(text) <= 60 else text[:40] + "..." + text[-10:]

    def bad(expected: str):
        raise ScenarioError(f"{where} {key} = {shown(value)}: expected {expected}{unit_txt}")

    def number(v) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            bad("a number")
        try:  # an int beyond float range overflows here, not later
            x = float(v)
        except OverflowError:
            bad("a finite number")
        if not math.isfinite(x):
            bad("a finite number")
        return x

    if kind in ("float", "optfloat"):
        value = number(value)
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            bad("a whole number")
    elif kind == "bool":
        if not isinstance(value, bool):
            bad("true or false")
    elif kind == "str":
        if not isinstance(value, str):
            bad("a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise ScenarioError(f"{where} {key} = {shown(value)}: accepted values are "
                                f"{', '.join(map(repr, meta['choices']))}")
    elif kind == "floats":
        if not isinstance(value, list):
            bad("a list of numbers")
        value = [number(v) for v in value]
        for i, v in enumerate(value):
            _check_value(where, f"{key}[{i}]", v, {**meta, "kind": "float"})
    elif kind == "vec3":
        if not isinstance(value, list) or len(value) != 3:
            bad("a list of three numbers")
        value = [number(v) for v in value]
    elif kind == "matrix3":
        if not isinstance(value, list) or not all(isinstance(r, list) and len(r) == 3
                                                  for r in value):
            bad("a list of [x, y, z] triples")
        value = [[number(v) for v in r] for r in value]
    if kind in ("float", "optfloat", "int"):
        if meta.get("gt") is not None and not value > meta["gt"]:
            raise ScenarioError(f"{where} {key} = {shown(value)}: must be > {meta['gt']}"
                                f"{unit_txt}")
        if meta.get("ge") is not None and not value >= meta["ge"]:
            raise ScenarioError(f"{where} {key} = {shown(value)}: must be >= {meta['ge']}"
                                f"{unit_txt}")
        if meta.get("le") is not None and not value <= meta["le"]:
            raise ScenarioError(f"{where} {key} = {shown(value)}: must be <= {meta['le']}"
                                f"{unit_txt}")
    return value


def _quadrotor_checks(p: dict, origin: _Origin) -> None:
    """Combinations of [quadrotor] values that are legal alone but not together.

    ``p`` holds every field (defaults filled in), already range-checked.
    """
    def fail(keys: tuple[str, ...], text: str):
        names = ", ".join(f"quadrotor.{k}" for k in keys)
        raise ScenarioError(f"{origin.of(*(f'quadrotor.{k}' for k in keys))}: {names} "
                            f"together: {text}")

    weight = p["mass"] * p["gravity"]
    ratio = 4 * p["thrust_coeff"] * p["max_rotor_speed"] ** 2 / weight
    combo = ("mass", "gravity", "thrust_coeff", "max_rotor_speed")
    if ratio <= 1.0:
        hover = math.sqrt(weight / (4 * p["thrust_coeff"]))
        fail(combo, f"the rotors' largest thrust 4 b w_max^2 is {ratio:.3g} x the weight m g "
             f"(hover needs w = sqrt(m g / (4 b)) = {hover:.4g} rad/s, above max_rotor_speed "
             f"= {p['max_rotor_speed']:g} rad/s): lower mass or raise max_rotor_speed or "
             "thrust_coeff")
    if ratio > MAX_THRUST_TO_WEIGHT:
        fail(combo, f"the rotors' largest thrust 4 b w_max^2 is {ratio:.3g} x the weight m g "
             f"(at most {MAX_THRUST_TO_WEIGHT:g}; the default is 4): lower max_rotor_speed or "
             "thrust_coeff, or raise mass")
    for axis in ("Ix", "Iy", "Iz"):
        gyration = math.sqrt(p[axis] / p["mass"])
        if not 0.01 * p["arm_length"] <= gyration <= 10 * p["arm_length"]:
            fail(("mass", axis, "arm_length"),
                 f"the radius of gyration sqrt({axis} / mass) = {gyration:.3g} m must lie "
                 f"within [0.01, 10] x arm_length = [{0.01 * p['arm_length']:.3g}, "
                 f"{10 * p['arm_length']:.3g}] m (default 0.44 x) for a rigid quadrotor")
    yaw_arm = p["drag_coeff"] / p["thrust_coeff"]
    if not 1e-4 <= yaw_arm <= p["arm_length"]:
        fail(("drag_coeff", "thrust_coeff", "arm_length"),
             f"the yaw torque per newton of thrust d / b = {yaw_arm:.3g} m must lie within "
             f"[1e-4, arm_length = {p['arm_length']:g}] m (default 0.038 m)")
    if p["rotor_inertia"] > min(p["Ix"], p["Iy"], p["Iz"]):
        fail(("rotor_inertia", "Ix", "Iy", "Iz"),
             "a rotor's inertia J_r must not exceed the body's smallest moment")
    for axis in ("Kftx", "Kfty", "Kftz"):
        if p[axis] / p["mass"] > 100.0:
            fail((axis, "mass"), f"the friction rate {axis} / mass = "
                 f"{p[axis] / p['mass']:.3g} 1/s is above 100 1/s (a 10 ms time constant, "
                 "faster than the controller)")


def _section(cls: type, table: Any, origin: _Origin, prefix: str) -> Any:
    """Build one section dataclass from a TOML table, rejecting unknown keys.

    ``prefix`` is the section's dotted path (``quadrotor``, ``leader.sine``).
    """
    if not isinstance(table, dict):
        raise ScenarioError(f"{origin.of(prefix)}: [{prefix}] must be a table, got "
                            f"{type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        shown = ", ".join(repr(k) if len(k) <= 40 else repr(k[:40] + "...") for k in unknown[:5])
        raise ScenarioError(f"{origin.of(*(f'{prefix}.{k}' for k in unknown))}: [{prefix}]: "
                            f"unknown key(s) {shown}; accepted: {', '.join(fields)}")
    values = {}
    for key, value in table.items():
        f = fields[key]
        if dataclasses.is_dataclass(f.default_factory() if f.default_factory
                                    is not dataclasses.MISSING else None):
            values[key] = _section(f.default_factory().__class__, value, origin,
                                   f"{prefix}.{key}")
            continue
        meta = dict(f.metadata)
        if "kind" not in meta:  # QuadrotorParams, LqrWeights: plain numbers
            meta["kind"] = "float"
        if cls is QuadrotorParams:  # physical sign first, then the model's range
            meta["gt" if meta["positive"] else "ge"] = 0
        where = f"{origin.of(f'{prefix}.{key}')}: [{prefix}]"
        values[key] = _check_value(where, key, value, meta)
        if cls is QuadrotorParams:
            lo, hi = QUADROTOR_RANGES[key]
            if not lo <= values[key] <= hi:
                raise ScenarioError(f"{where} {key} = {values[key]!r}: outside [{lo:g}, {hi:g}] "
                                    f"{meta['unit']}, the range this model is checked for "
                                    f"(default {getattr(QuadrotorParams(), key):g})")
    if cls is QuadrotorParams:
        _quadrotor_checks({**QuadrotorParams().as_dict(), **values}, origin)
    try:
        return cls(**values)
    except ParameterError as exc:
        where = origin.of(*(f"{prefix}.{k}" for k in values)) if values else origin.source
        raise ScenarioError(f"{where}: [{prefix}] {exc}") from None


_TOKENS = re.compile(r'"""(?:\\.|[^\\])*?"""|\'\'\'.*?\'\'\'|"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'|'
                     r'#[^\n]*|[\[\]{}]', re.S)


def _nesting_depth(text: str) -> int:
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


def _parse_toml(text: str, where: str) -> dict:
    """tomllib.loads with the nesting bounded first (the parser recurses)."""
    depth = _nesting_depth(text)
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


def _apply_override(raw: dict, item: str) -> str:
    """Apply one ``KEY=VALUE`` to the raw mapping; return the dotted key.

    VALUE is exactly one TOML value (``0.5``, ``[1, 0, 2]``, ``"text"``) or a bare word
    taken as a string (``rk4``); anything after the value (a newline and more keys) is an
    error, never silently dropped.
    """
    if "=" not in item:
        raise ScenarioError(f"--set {item[:80]!r}: expected KEY=VALUE, e.g. quadrotor.mass=0.5")
    key, text = item.split("=", 1)
    key = key.strip()
    if not _KEY.fullmatch(key):
        raise ScenarioError(f"--set {item[:80]!r}: KEY must be a dotted path of key names "
                            "(letters, digits, '_', '-'), e.g. quadrotor.mass")
    if _nesting_depth(text) > MAX_NESTING:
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
    parts = key.split(".")
    node = raw
    for i, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {key}: {'.'.join(parts[:i + 1])} is not a table")
    node[parts[-1]] = doc["v"]
    return key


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
    origin = _Origin(source, frozenset(overridden))
    unknown = sorted(set(raw) - set(SECTIONS) - set(TOP_LEVEL))
    if unknown:
        shown = ", ".join(repr(k) if len(k) <= 40 else repr(k[:40] + "...") for k in unknown[:5])
        raise ScenarioError(f"{origin.of(*unknown)}: unknown key(s) or table(s) {shown}; "
                            f"accepted: {', '.join(list(TOP_LEVEL) + list(SECTIONS))}")
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not _NAME.fullmatch(name) or set(name) == {"."}:
        raise ScenarioError(f"{origin.of('name')}: name = {str(name)[:60]!r}: expected a plain "
                            "name of letters, digits, '_', '-' and '.' (it names the output "
                            "folder renders/<name>/)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{origin.of('description')}: description must be a string")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ScenarioError(f"{origin.of('seed')}: seed = {str(seed)[:60]}: expected a whole "
                            "number in [0, 2**64)")
    sections = {key: _section(cls, raw.get(key, {}), origin, key)
                for key, cls in SECTIONS.items()}
    # errors found later (sim.Loop.build) name the file and the keys --set changed
    label = source + (f" with --set {', '.join(sorted(overridden))}" if overridden else "")
    sc = Scenario(name=name, description=description, seed=seed, source=label, **sections)
    _cross_checks(sc, origin)
    return sc


def _cross_checks(sc: Scenario, origin: _Origin | None = None) -> None:
    """Checks across keys and of derived quantities; each error names the key(s) involved."""
    origin = origin or _Origin(sc.source)

    def fail(keys: tuple[str, ...], text: str):
        raise ScenarioError(f"{origin.of(*keys)}: {text}")

    ratio = 1.0 / (sc.sim.control_rate * sc.sim.timestep)
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        fail(("sim.control_rate", "sim.timestep"),
             f"[sim] control_rate = {sc.sim.control_rate} Hz must be the physics rate "
             f"1/timestep = {1 / sc.sim.timestep:g} Hz divided by a whole number (e.g. 250 Hz "
             "with timestep 0.001 s)")
    if sc.sim.damping == "explicit" and sc.sim.integrator != "euler":
        fail(("sim.damping", "sim.integrator"),
             f"[sim] damping = 'explicit' is a choice of the Euler step only; integrator = "
             f"{sc.sim.integrator!r} takes damping its own way (use damping = 'implicit', or "
             "integrator = 'euler')")
    if sc.sim.final_window > sc.sim.duration:
        fail(("sim.final_window", "sim.duration"),
             f"[sim] final_window = {sc.sim.final_window} s is longer than duration = "
             f"{sc.sim.duration} s")
    f = sc.formation
    if len(f.followers) > MAX_FOLLOWERS:
        fail(("formation.followers",), f"[formation] followers lists {len(f.followers)} "
             f"positions (at most {MAX_FOLLOWERS})")
    if len(sc.fuzzy.centres_deg) > MAX_RULES:
        fail(("fuzzy.centres_deg",), f"[fuzzy] centres_deg lists {len(sc.fuzzy.centres_deg)} "
             f"operating points (at most {MAX_RULES})")
    table_bytes = input_table_bytes(sc)
    if table_bytes > LOG_BUDGET_BYTES:
        fail(("sim.duration", "sim.control_rate", "formation.n_followers", "formation.followers"),
             f"[sim] duration, control_rate and the formation's size: the disturbance tables "
             f"([sensors], [links], [wind]) of {sc.sim.duration:g} s at "
             f"{sc.sim.control_rate:g} Hz for {1 + sc.n_followers} drones would take "
             f"{table_bytes / 2**30:.1f} GiB of memory (limit {LOG_BUDGET_BYTES / 2**30:.0f} "
             "GiB); shorten [sim] duration, lower control_rate, or switch a feature off")
    v = sc.video  # even sizes and every bound: VideoOptions checks them itself
    if v.fps > sc.sim.control_rate:
        fail(("video.fps", "sim.control_rate"), f"[video] fps = {v.fps:g} is above [sim] "
             f"control_rate = {sc.sim.control_rate:g} Hz, the control rate at which the motion is "
             "logged")
    for row in sc.fuzzy.centres_deg:
        if abs(row[0]) >= 80 or abs(row[1]) >= 80 or abs(row[2]) > 360:
            fail(("fuzzy.centres_deg",), f"[fuzzy] centres_deg {row}: roll and pitch operating "
                 "points must lie within +-80 deg (the trim thrust m g / (cos phi cos theta) "
                 "grows without bound), yaw within +-360 deg")
    if f.mode == "offsets" and f.offsets and len(f.offsets) != sc.n_followers:
        fail(("formation.offsets", "formation.followers", "formation.n_followers"),
             f"[formation] offsets has {len(f.offsets)} rows but there are {sc.n_followers} "
             "followers")
    if sc.leader.path == "waypoints" and not sc.leader.waypoints:
        fail(("leader.path", "leader.waypoints"),
             "[leader] path = 'waypoints' needs a waypoints list")
    if sc.fuzzy.rule_base == "custom" and not sc.fuzzy.centres_deg:
        fail(("fuzzy.rule_base", "fuzzy.centres_deg"),
             "[fuzzy] rule_base = 'custom' needs centres_deg")
    if sc.fuzzy.rule_base != "custom" and sc.fuzzy.centres_deg:
        fail(("fuzzy.centres_deg", "fuzzy.rule_base"),
             f"[fuzzy] centres_deg is used only with rule_base = 'custom' (rule_base is "
             f"{sc.fuzzy.rule_base!r})")
    if f.followers and f.n_followers not in (3, len(f.followers)):
        fail(("formation.n_followers", "formation.followers"),
             f"[formation] n_followers = {f.n_followers} but followers lists "
             f"{len(f.followers)} positions; give one or the other")
    if f.radius >= sc.sim.max_distance:
        fail(("formation.radius", "sim.max_distance"), f"[formation] radius = {f.radius:g} m "
             f"is beyond [sim] max_distance = {sc.sim.max_distance:g} m")
    if not math.isnan(f.neighbour_distance) and f.neighbour_distance > 2 * f.radius:
        fail(("formation.neighbour_distance", "formation.radius"),
             f"[formation] neighbour_distance = {f.neighbour_distance:g} m exceeds 2 x radius "
             f"= {2 * f.radius:g} m: two followers at R from the leader are at most 2 R apart")
    for key in ("yaw", "pos_xy", "pos_z"):  # the others may be 0 (seen through these)
        if getattr(sc.lqr, key) == 0:
            fail((f"lqr.{key}",), f"[lqr] {key} = 0 leaves the rules without a stable closed "
                 "loop: the yaw, pos_xy and pos_z weights must be > 0 (LQR does not regulate "
                 "a state its cost cannot see)")
    _check_output_dir(sc.output.dir, origin)
    _check_start(sc, fail)
    _check_path(sc, fail)
    try:
        sc.rule_base()
        sc.formation_config()
        path = sc.leader_path()
    except ParameterError as exc:
        fail(("leader", "fuzzy", "formation"), str(exc))
    pos = sc.initial_positions
    jump = float(np.linalg.norm(np.asarray(path.at(0.0).pos) - pos[0]))
    if jump > 0.05:
        fail(("leader.start", "leader.sine"),
             f"[leader] the path starts at {np.round(path.at(0.0).pos, 3).tolist()} m, "
             f"{jump:.2f} m from leader.start = {list(sc.leader.start)}; make them meet (for a "
             "sine: centre + amplitude * sin(phase) = start, e.g. phase = -pi/2 and centre = "
             "start + amplitude)")


def _check_output_dir(text: str, origin: _Origin) -> None:
    """[output] dir must be a usable path: no NUL or control characters, not too long."""
    where = origin.of("output.dir")
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise ScenarioError(f"{where}: [output] dir = {text[:60]!r} holds a NUL or control "
                            "character; give a plain folder path")
    if len(os.fsencode(text)) > 4000 or any(len(os.fsencode(part)) > 255
                                            for part in Path(text).parts):
        raise ScenarioError(f"{where}: [output] dir = {text[:60]!r}...: the path or one of its "
                            "names is too long (at most 4000 bytes, 255 per name)")


def _check_start(sc: Scenario, fail) -> None:
    """Initial positions: apart, above the floor, inside max_distance; name the keys."""
    f = sc.formation
    if f.followers:
        f_keys, f_txt = ("formation.followers",), "[formation] followers"
    else:
        f_keys = ("formation.radius", "formation.n_followers")
        f_txt = (f"[formation] radius = {f.radius:g} m with n_followers = {f.n_followers} "
                 "(the default polygon around leader.start)")
    pos = sc.initial_positions
    lim = sc.sim.max_distance
    if (np.abs(pos) >= lim).any():
        who = "[leader] start" if (np.abs(pos[0]) >= lim).any() else f_txt
        fail(("sim.max_distance", "leader.start") + f_keys,
             f"{who}: a drone starts beyond [sim] max_distance = {lim:g} m; move it or "
             "raise max_distance")
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(len(pos)) * 1e300
    if dist.min() < 0.5:
        i, j = sorted(np.unravel_index(np.argmin(dist), dist.shape))
        keys = (("leader.start",) if i == 0 else ()) + f_keys
        who = ("[leader] start and " if i == 0 else "") + f_txt
        fail(keys, f"{who}: drones {i} and {j} start {dist.min():.2f} m apart; keep at least "
             "0.5 m (two arm spans) between initial positions")
    if (pos[:, 2] < 0.3).any():
        who = "[leader] start" if pos[0, 2] < 0.3 else f_txt
        fail(("leader.start",) + f_keys,
             f"{who}: every drone must start at z >= 0.3 m (above the floor)")


def _check_path(sc: Scenario, fail) -> None:
    """The leader's path: a bounded number of steps, inside max_distance, finite accelerations."""
    ld, lim = sc.leader, sc.sim.max_distance
    start = np.asarray(ld.start)
    if ld.path == "steps":
        if (np.abs(ld.goal) >= lim).any():
            fail(("leader.goal", "sim.max_distance"), f"[leader] goal = {ld.goal} lies beyond "
                 f"[sim] max_distance = {lim:g} m")
        k = float(np.abs(np.asarray(ld.goal) - start).max() / ld.step)
        if k > MAX_STEPS:
            fail(("leader.goal", "leader.step", "leader.start"),
                 f"[leader] goal, start and step give {k:.3g} steps (at most {MAX_STEPS}); "
                 "raise step")
    elif ld.path == "waypoints":
        wp = np.asarray(ld.waypoints)
        if len(wp) > MAX_STEPS:
            fail(("leader.waypoints",), f"[leader] waypoints lists {len(wp)} points (at most "
                 f"{MAX_STEPS})")
        if (np.abs(wp) >= lim).any():
            fail(("leader.waypoints", "sim.max_distance"), "[leader] waypoints: a waypoint "
                 f"lies beyond [sim] max_distance = {lim:g} m")
    else:
        s = ld.sine
        c, a, w = np.asarray(s.centre), np.abs(s.amplitude), np.abs(s.omega)
        if (np.abs(c) + a >= lim).any():
            fail(("leader.sine.centre", "leader.sine.amplitude", "sim.max_distance"),
                 "[leader.sine] centre and amplitude: the path leaves [sim] max_distance = "
                 f"{lim:g} m")
        if (a * w**2 > MAX_SINE_ACCEL).any():
            fail(("leader.sine.amplitude", "leader.sine.omega"),
                 f"[leader.sine] amplitude and omega: peak acceleration A w^2 = "
                 f"{float((a * w**2).max()):.3g} m/s^2 (at most {MAX_SINE_ACCEL:.3g} m/s^2, "
                 "10 g)")
        if (np.abs(s.phase) > 1e6).any():
            fail(("leader.sine.phase",), "[leader.sine] phase: keep each within +-1e6 rad")


def _read_text(p: Path) -> str:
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


def control_updates(sc: Scenario) -> int:
    """Rows of the flight's log: control updates including t = 0."""
    return int(round(sc.sim.duration * sc.sim.control_rate)) + 1


def input_table_bytes(sc: Scenario) -> int:
    """Memory of the disturbance tables computed ahead of the flight, bytes."""
    T, n = control_updates(sc), 1 + sc.n_followers
    return T * n * ((NX * 8 if sc.sensors.active else 0) + (n * 4 if sc.links.active else 0)
                    + (3 * 8 if sc.wind.active else 0))


def law_log_size(sc: Scenario) -> int:
    """Entries the control law logs per drone and update (the PDC: its rule count)."""
    if sc.control.law == "pid":
        from quadformation.pid import LOG_FIELDS

        return len(LOG_FIELDS)
    if sc.control.law == "lqr":
        return 1
    return sc.rule_base().size


def log_bytes(sc: Scenario) -> int:
    """Size of the flight's log, bytes, from the log's own layout (:mod:`logstore`)."""
    return control_updates(sc) * logstore.bytes_per_row(
        1 + sc.n_followers, law_log_size(sc), measured=sc.sensors.active)


def load_scenario(path: str | Path, overrides: list[str] | None = None, *,
                  duration: float | None = None) -> Scenario:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : a TOML file, or the name of a bundled scenario (``x``, ``xy``, ``xyz``, ``sine``).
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
        if not p.exists() and (SCENARIO_DIR / f"{path}.toml").exists():
            p = SCENARIO_DIR / f"{path}.toml"
        found = p.is_file()
    except OSError as exc:
        raise ScenarioError(f"{text[:200]}: cannot be opened ({exc.strerror or exc})") from None
    if not found:
        bundled = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.toml")))
        what = "a folder, not a scenario file" if p.is_dir() else "no such scenario file"
        raise ScenarioError(f"{text[:200]}: {what} (bundled: {bundled})")
    raw = _parse_toml(_read_text(p), str(p))
    overridden = {_apply_override(raw, item) for item in overrides or []}
    if duration is not None and isinstance(raw.setdefault("sim", {}), dict):
        sim = raw["sim"]
        sim["duration"] = duration
        window = sim.get("final_window", SimSection().final_window)
        if (isinstance(window, (int, float)) and not isinstance(window, bool)
                and isinstance(duration, (int, float)) and window > duration):
            sim["final_window"] = duration
        overridden |= {"sim.duration", "sim.final_window"}
    return scenario_from_dict(raw, source=str(p), default_name=p.stem, overridden=overridden)


#: A follower farther than this from the plane through the leader that best fits the
#: followers' start counts as off-plane (preflight_warnings).
PLANE_TOLERANCE = 0.01


def preflight_warnings(sc: Scenario) -> list[str]:
    """Legal scenarios whose flight may not do what the user expects; the CLI prints them.

    Today: with n >= 4 followers in potential mode, followers that do not start in a plane
    through the leader may settle into a non-regular shape where the potential is already
    zero (docs/formation.md), so the formation is not the polygon.
    """
    out = []
    n = sc.n_followers
    if sc.formation.mode == "potential" and n >= 4:
        rel = sc.follower_start - np.asarray(sc.leader.start, dtype=float)
        normal = np.linalg.svd(rel)[2][-1]  # of the best plane through the leader
        off = float(np.abs(rel @ normal).max())
        if off > PLANE_TOLERANCE:
            out.append(f"{sc.source}: [formation] followers: the {n} followers do not start in "
                       f"a plane through the leader (one is {off:.2f} m off the best such "
                       "plane); with 4 or more followers the potential fields may then settle "
                       "into a shape that is not the regular polygon (docs/formation.md). Start "
                       "them in a plane through the leader, or use formation.mode = 'offsets'; "
                       "metrics.json's shape_residual_max_m tells how far the result is")
    return out


def bundled_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


def describe_schema() -> str:
    """Markdown reference of every key: the body of scenarios/README.md."""
    lines = ["| key | default | unit | meaning |", "| --- | --- | --- | --- |"]
    for key, doc in TOP_LEVEL.items():
        lines.append(f"| `{key}` | | | {doc} |")

    def rows(prefix: str, cls: type):
        inst = cls()
        for f in dataclasses.fields(cls):
            value = getattr(inst, f.name)
            if dataclasses.is_dataclass(value):
                rows(f"{prefix}.{f.name}", type(value))
                continue
            meta = f.metadata
            default = "computed" if isinstance(value, float) and math.isnan(value) else (
                "[]" if value == [] else repr(value).replace("'", '"'))
            if isinstance(value, bool):
                default = str(value).lower()
            doc = meta.get("doc", "")
            if meta.get("choices"):
                doc += " (one of: " + ", ".join(meta["choices"]) + ")"
            if meta.get("source"):
                doc += f"; source: {meta['source']}"
            lines.append(f"| `{prefix}.{f.name}` | {default} | {meta.get('unit', '')} | {doc} |")

    for key, cls in SECTIONS.items():
        rows(key, cls)
    return "\n".join(lines)


README_MARKER = "<!-- generated: python -m quadformation.scenario --write-readme -->"


def write_readme(path: Path | None = None) -> None:
    """Regenerate the key table of scenarios/README.md (everything after the marker)."""
    path = scenario_dir() / "README.md" if path is None else path
    text = path.read_text(encoding="utf-8")
    head = text.split(README_MARKER)[0]
    path.write_text(head + README_MARKER + "\n\n" + describe_schema() + "\n", encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--write-readme" in sys.argv:
        write_readme()
    else:
        print(describe_schema())
