"""The scenario's own sections: the simulation, the rule base, the control-law choice,
the leader's path, the formation and the outputs.

Each is a :class:`~quadformation.config.fields.Section` of :func:`key` fields; the vehicle
(``[quadrotor]``, ``[aero]``), the disturbances, the video and each law's own table are
declared beside their owners' concerns in this package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadformation.config.fields import LazyChoices, Section, key, subsection
from quadformation.config.registry import law_names, why_missing
from quadformation.config.strategies import formation_names
from quadformation.config.strategies import why_missing as why_formation_missing

#: MuJoCo integrators by scenario name (quadformation.scene maps them to MuJoCo's enum).
INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")
#: Leader path kinds.
PATHS = ("steps", "waypoints", "sine")
#: The paper's formation modes: potential fields (Eq. 30-36) or fixed offsets (Eq. 27);
#: ``formation.mode`` accepts every registered strategy (:mod:`quadformation.config.strategies`).
MODES = ("potential", "offsets")
#: Trim of the PDC's thrust: the rules' own trims, or the attitude's exact hover thrust.
TRIMS = ("rules", "attitude")
#: What the pre-flight check of the PDC / LQR design does with a predicted-unstable blend.
PREFLIGHTS = ("refuse", "warn")
#: Frame of the PDC / LQR's position and velocity errors: the world's, or the leader's heading.
FRAMES = ("world", "heading")
#: Largest formation, and largest custom rule base.
MAX_FOLLOWERS = 1000
MAX_RULES = 200


@dataclass(frozen=True)
class SimSection(Section):
    table = "sim"

    duration: float = key(40.0, "s", "simulated time", gt=0, le=86400.0)
    timestep: float = key(0.001, "s", "physics step of MuJoCo", ge=1e-5, le=0.01)
    control_rate: float = key(250.0, "Hz", "controller update rate; a whole number of physics "
                             "steps per update", ge=1.0, le=10000.0)
    integrator: str = key("euler", "-", "MuJoCo integrator", kind="str",
                         choices=INTEGRATORS)
    damping: str = key("implicit", "-", "how MuJoCo's Euler step takes the linear friction "
                      "(free-joint damping): implicit (its default: one factorization of M + h D "
                      "per step) or explicit (a force from the step's velocity, like every "
                      "other force; 15 % cheaper steps, moves the x case by 0.4 um); batched "
                      "sweeps fly with explicit; euler only", kind="str",
                      choices=("implicit", "explicit"))
    aero_update: str = key("control", "-", "recompute rotational friction and gyroscopic "
                          "torques every control update or every physics step", kind="str",
                          choices=("control", "physics"))
    engine: str = key("fast", "-", "fast: the compiled loop (quadformation/loop.py); "
                     "reference: the same per-drone functions run un-compiled (slow, "
                     "readable, debuggable)",
                     kind="str", choices=("fast", "reference"))
    actuation: str = key("auto", "-", "rotors: four thrust motors per drone (the paper's "
                        "scenes); wrench: the same total wrench through qfrc_applied (scales "
                        "to large formations); auto: rotors up to 16 drones", kind="str",
                        choices=("auto", "rotors", "wrench"))
    contacts: str = key("on", "-", "on: MuJoCo detects contacts (floor, drone against drone); "
                       "off: contact detection disabled (faster; a flight with no contact is "
                       "unchanged, and metrics.json flags one in which a contact would have "
                       "occurred); batched sweeps fly with off", kind="str",
                       choices=("on", "off"))
    final_window: float = key(5.0, "s", "window at the end of the run over which formation "
                             "metrics are taken", gt=0)
    max_tilt_deg: float = key(80.0, "deg", "a drone tilted beyond this is taken to have "
                             "crashed: the run stops as diverged", gt=0, le=89.0)
    max_distance: float = key(1000.0, "m", "a drone farther than this from the origin along "
                             "any axis is taken to have diverged", gt=0)
    min_altitude: float = key(0.05, "m", "a drone whose centre falls below this height "
                             "(the floor is at 0) is taken to have hit the ground: the run "
                             "stops as diverged (a value below 0, e.g. -1, turns the check "
                             "off)", le=0.3)

    def check(self) -> None:
        ratio = 1.0 / (self.control_rate * self.timestep)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            self.fail(("control_rate", "timestep"),
                      f"[sim] control_rate = {self.control_rate} Hz must be the physics rate "
                      f"1/timestep = {1 / self.timestep:g} Hz divided by a whole number (e.g. "
                      "250 Hz with timestep 0.001 s)")
        if self.damping == "explicit" and self.integrator != "euler":
            self.fail(("damping", "integrator"),
                      f"[sim] damping = 'explicit' is a choice of the Euler step only; "
                      f"integrator = {self.integrator!r} takes damping its own way (use "
                      "damping = 'implicit', or integrator = 'euler')")
        if self.final_window > self.duration:
            self.fail(("final_window", "duration"),
                      f"[sim] final_window = {self.final_window} s is longer than duration = "
                      f"{self.duration} s; set final_window too (at most the duration), or "
                      "give the duration as `quadformation run --duration`, which shortens "
                      "the window to fit")


@dataclass(frozen=True)
class FuzzySection(Section):
    table = "fuzzy"

    rule_base: str = key("paper", "-", "paper: the 9 operating points of Section 3.2; grid: "
                        "3 x 3 x 3 = 27 points; custom: centres_deg", kind="str",
                        choices=("paper", "grid", "custom"))
    tilt_spacing_deg: float = key(30.0, "deg", "roll/pitch operating points at 0 and +-this",
                                 ge=1.0, le=60.0)
    yaw_spacing_deg: float = key(60.0, "deg", "yaw operating points at 0 and +-this", ge=1.0,
                                le=180.0)
    sigma_tilt_deg: float = key(math.nan, "deg", "Gaussian width for roll and pitch (default: "
                               "spacing / (2 sqrt(2 ln 2)), neighbours cross at 0.5)",
                               kind="optfloat", ge=0.1, le=360.0)
    sigma_yaw_deg: float = key(math.nan, "deg", "Gaussian width for yaw (default as above)",
                              kind="optfloat", ge=0.1, le=360.0)
    centres_deg: list = key([], "deg", "custom rule base: list of [phi, theta, psi]",
                           kind="matrix3")

    def check(self) -> None:
        if len(self.centres_deg) > MAX_RULES:
            self.fail(("centres_deg",), f"[fuzzy] centres_deg lists {len(self.centres_deg)} "
                      f"operating points (at most {MAX_RULES})")
        for row in self.centres_deg:
            if abs(row[0]) >= 80 or abs(row[1]) >= 80 or abs(row[2]) > 360:
                self.fail(("centres_deg",), f"[fuzzy] centres_deg {row}: roll and pitch "
                          "operating points must lie within +-80 deg (the trim thrust m g / "
                          "(cos phi cos theta) grows without bound), yaw within +-360 deg")
        if self.rule_base == "custom" and not self.centres_deg:
            self.fail(("rule_base", "centres_deg"),
                      "[fuzzy] rule_base = 'custom' needs centres_deg")
        if self.rule_base != "custom" and self.centres_deg:
            self.fail(("centres_deg", "rule_base"),
                      f"[fuzzy] centres_deg is used only with rule_base = 'custom' (rule_base "
                      f"is {self.rule_base!r})")


@dataclass(frozen=True)
class ControlSection(Section):
    table = "control"

    law: str = key("pdc", "-", "pdc: the paper's T-S PDC (one LQR per rule, blended); lqr: one "
                  "LQR at hover with the same Q and R (the single-model baseline); pid: a "
                  "cascaded position-attitude-rate PID ([pid] gains)", kind="str",
                  choices=LazyChoices(law_names, why_missing))
    trim: str = key("attitude", "-", "rules: blend the rules' trims u_i (paper's form, ~1.4 cm "
                   "altitude bias); attitude: exact m g / (cos phi cos theta)", kind="str",
                   choices=TRIMS)
    preflight: str = key("refuse", "-", "pdc / lqr: what the pre-flight check does when the "
                        "blend linearized at hover at the leader's heading is unstable or slow "
                        "(max Re eig > -0.1 1/s): refuse to fly (an error), or warn: fly "
                        "anyway and record the value as the metric preflight_max_eig",
                        kind="str", choices=PREFLIGHTS)
    integral: bool = key(False, "-", "pdc / lqr: integral action (LQI): the T-S model "
                        "augmented with the three position-error integrals, one LQR gain per "
                        "rule on the 15-state model, integrators clamped ([lqr] pos_int_*, "
                        "int_limit_*); the PID has its own ([pid] pos_i_*)", kind="bool")
    frame: str = key("world", "-", "pdc / lqr: frame of the horizontal position and velocity "
                    "errors the gains act on: world (the paper's), or heading (rotated into the "
                    "leader's heading, a yaw-equivariant single model; lqr only)", kind="str",
                    choices=FRAMES)

    def check(self) -> None:
        if self.law == "pid" and self.integral:
            self.fail(("integral", "law"), "[control] integral = true is the LQI of the pdc and "
                      "lqr laws; the pid law has its own position integrators ([pid] pos_i_xy, "
                      "pos_i_z): set integral = false, or law = 'pdc' or 'lqr'")
        if self.frame == "heading" and self.law != "lqr":
            self.fail(("frame", "law"), f"[control] frame = 'heading' rotates the errors of the "
                      f"single hover LQR (law = 'lqr'); law = {self.law!r} "
                      + ("has yaw rules of its own, whose gains assume world-frame errors"
                         if self.law == "pdc" else "does not read it")
                      + ": set frame = 'world', or law = 'lqr'")


@dataclass(frozen=True)
class SineSection(Section):
    table = "leader.sine"

    centre: list = key([4.0, 2.0, 3.0], "m", "centre c of r(t) = c + A sin(w t + phi)",
                      kind="vec3")
    amplitude: list = key([3.0, 2.0, 1.0], "m", "amplitude A per axis", kind="vec3")
    omega: list = key([0.25, 0.35, 0.3], "rad/s", "angular frequency w per axis", kind="vec3")
    phase: list = key([-1.5707963267948966, -1.5707963267948966, -1.5707963267948966], "rad",
                     "phase phi per axis (-pi/2 starts at rest at c - A)", kind="vec3")


@dataclass(frozen=True)
class LeaderSection(Section):
    table = "leader"

    start: list = key([1.0, 0.0, 2.0], "m", "initial position (paper: (1, 0, 2))", kind="vec3")
    yaw_deg: float = key(0.0, "deg", "heading held by the leader", ge=-360.0, le=360.0)
    path: str = key("steps", "-", "steps: start to goal in steps of `step`; waypoints: the "
                   "`waypoints` list; sine: [leader.sine]", kind="str", choices=PATHS)
    goal: list = key([7.0, 0.0, 2.0], "m", "final position of a steps path", kind="vec3")
    step: float = key(1.0, "m", "largest step per axis of a steps path", ge=0.01)
    waypoints: list = key([], "m", "waypoints path: list of [x, y, z] after the start",
                         kind="matrix3")
    move_time: float = key(2.5, "s", "duration of each minimum-jerk move (down to 1 ms: a "
                          "step)", ge=0.001, le=1e5)
    dwell: float = key(1.5, "s", "hover at each waypoint before the next move", ge=0,
                     le=1e5)
    hold: float = key(2.0, "s", "hover at the start before moving", ge=0, le=1e5)
    feedforward: bool = key(True, "-", "give the leader's reference the roll and pitch that "
                           "its reference acceleration needs (not in the paper; removes the "
                           "tracking lag of a tilt-free reference)", kind="bool")
    sine: SineSection = subsection(SineSection)

    def check(self) -> None:
        if self.path == "waypoints" and not self.waypoints:
            self.fail(("path", "waypoints"), "[leader] path = 'waypoints' needs a waypoints list")


@dataclass(frozen=True)
class FormationSection(Section):
    table = "formation"

    mode: str = key("potential", "-", "the formation strategy (`quadformation formations`): "
                   "potential: Eq. (30)-(36), the paper's; offsets: Eq. (27); or another "
                   "registered one", kind="str",
                   choices=LazyChoices(formation_names, why_formation_missing))
    radius: float = key(1.5, "m", "R, leader-follower distance", gt=0)
    n_followers: int = key(3, "-", "followers placed on a polygon when `followers` is empty",
                          kind="int", gt=0, le=MAX_FOLLOWERS)
    neighbour_distance: float = key(math.nan, "m", "d between adjacent followers (default "
                                   "2 R sin(pi / n))", kind="optfloat", gt=0)
    k_att: float = key(1.0, "-", "attraction gain (m of reference shift per m of radial "
                      "error); stable range in docs/formation.md", ge=0,
                      le=1000.0)
    k_rep: float = key(1.0, "-", "repulsion gain (m per m)", ge=0, le=1000.0)
    k_damp: float = key(0.0, "s", "D_a: velocity-matching gain on v_leader - v_follower", ge=0,
                       le=1000.0)
    plane_gain: float = key(0.0, "-", "not in the paper: a vertical attraction to the leader's "
                           "altitude plus the offset's vertical component (m of reference "
                           "shift per m of out-of-plane error), both modes; 0 = off; stable "
                           "range in docs/formation.md", ge=0, le=1000.0)
    followers: list = key([], "m", "initial follower positions [x, y, z] (default: polygon of "
                         "radius R around the leader start)", kind="matrix3")
    offsets: list = key([], "m", "offsets mode: follower offsets from the leader (default: "
                       "horizontal polygon of radius R, its vertices given to the followers "
                       "in the order they start around the leader)", kind="matrix3")

    def check(self) -> None:
        n = len(self.followers) if self.followers else self.n_followers
        if len(self.followers) > MAX_FOLLOWERS:
            self.fail(("followers",), f"[formation] followers lists {len(self.followers)} "
                      f"positions (at most {MAX_FOLLOWERS})")
        if self.mode == "offsets" and self.offsets and len(self.offsets) != n:
            self.fail(("offsets", "followers", "n_followers"),
                      f"[formation] offsets has {len(self.offsets)} rows but there are {n} "
                      "followers")
        if self.followers and self.n_followers not in (3, len(self.followers)):
            self.fail(("n_followers", "followers"),
                      f"[formation] n_followers = {self.n_followers} but followers lists "
                      f"{len(self.followers)} positions; give one or the other")
        if not math.isnan(self.neighbour_distance) and self.neighbour_distance > 2 * self.radius:
            self.fail(("neighbour_distance", "radius"),
                      f"[formation] neighbour_distance = {self.neighbour_distance:g} m exceeds 2 "
                      f"x radius = {2 * self.radius:g} m: two followers at R from the leader are "
                      "at most 2 R apart")


@dataclass(frozen=True)
class OutputSection(Section):
    table = "output"

    dir: str = key("", "-", "output folder (default renders/<name>/, and "
                  "renders/<name>--KEY=VALUE.../ for a run with --set or --duration; relative "
                  "to the current directory)", kind="str")
    video: bool = key(True, "-", "render an MP4 of the run", kind="bool")
    csv: bool = key(True, "-", "also write trajectory.csv", kind="bool")
    figures: bool = key(True, "-", "write the figures", kind="bool")

