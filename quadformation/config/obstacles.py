"""Obstacles as data, and the safety filter's options: ``[[obstacles]]`` entries, the
generated fields ``[obstacles_forest]`` and ``[obstacles_wall]``, and ``[safety]``.

Every obstacle is a static MuJoCo primitive with a vertical axis turned by ``yaw``; sizes
follow MuJoCo's own convention (half-sizes): a box's ``size`` is its three half-extents, a
cylinder's and a capsule's its radius and half-length along z, a sphere's its radius.
The fields turn into such primitives from the scenario seed (:mod:`quadformation.obstacles`).
Off means exactly off: no entries, a forest of ``count = 0`` and a wall of ``width = 0`` are
no obstacles, and the scene and the flight are today's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadformation.config.fields import Entries, Section, key

#: Obstacle primitives (MuJoCo geom types with a vertical axis).
KINDS = ("box", "cylinder", "sphere", "capsule")
#: Entries of ``size`` each kind reads (the rest must be left out).
SIZE_ENTRIES = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2}
#: What the entries of ``size`` are, by kind (for error messages and docs).
SIZE_MEANING = {"box": "[half-length x, half-width y, half-height z]",
                "cylinder": "[radius, half-height]", "sphere": "[radius]",
                "capsule": "[radius, half-length of the axis between the caps]"}
#: Largest number of obstacles a scenario may declare or generate.
MAX_OBSTACLES = 2000
#: What the safety filter does.
SAFETY_MODES = ("off", "centralized", "decentralized")


@dataclass(frozen=True)
class ObstacleEntry(Section):
    """One ``[[obstacles]]`` entry: a static primitive."""

    table = "obstacles"

    kind: str = key("box", "-", "primitive: box, cylinder, sphere or capsule (axis vertical)",
                    kind="str", choices=KINDS)
    pos: list = key([0.0, 0.0, 1.0], "m", "centre, world frame", kind="vec3")
    size: list = key([0.5, 0.5, 0.5], "m", "MuJoCo half-sizes: box [hx, hy, hz]; cylinder "
                     "[radius, half-height]; sphere [radius]; capsule [radius, half-length]",
                     kind="floats", gt=0, le=1000.0)
    yaw: float = key(0.0, "deg", "turn about the vertical axis", ge=-360.0, le=360.0)
    name: str = key("", "-", "name in messages and the scene (default: obstacle<i>)",
                    kind="str")

    def check(self) -> None:
        need = SIZE_ENTRIES[self.kind]
        if len(self.size) != need:
            self.fail(("size", "kind"), f"[[obstacles]] size = {self.size}: a {self.kind} "
                      f"takes {need} number(s), {SIZE_MEANING[self.kind]} (m, MuJoCo's "
                      "half-sizes)")
        if self.name and not all(c.isalnum() or c in "_-." for c in self.name):
            self.fail(("name",), f"[[obstacles]] name = {self.name!r}: letters, digits, '_', "
                      "'-' and '.' only (it names a MuJoCo geom)")


class ObstacleList(Entries):
    """The scenario's ``[[obstacles]]`` array."""

    table = "obstacles"
    entry = ObstacleEntry
    max_entries = MAX_OBSTACLES

    def check(self) -> None:
        from quadformation.config.fields import FieldError

        names = [e.name for e in self if e.name]
        if len(set(names)) != len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise FieldError(f"[[obstacles]] name {twice[0]!r} is given to more than one "
                             "obstacle; names must be unique", keys=("name",))


@dataclass(frozen=True)
class ForestSection(Section):
    """``[obstacles_forest]``: vertical cylinders (trunks) drawn from the scenario seed."""

    table = "obstacles_forest"

    count: int = key(0, "-", "number of trunks (0 = no forest)", kind="int", ge=0,
                     le=MAX_OBSTACLES)
    area: list = key([0.0, 10.0, -5.0, 5.0], "m", "where the trunks stand: [x_min, x_max, "
                     "y_min, y_max]", kind="floats")
    radius_min: float = key(0.1, "m", "smallest trunk radius", gt=0, le=100.0)
    radius_max: float = key(0.25, "m", "largest trunk radius (radii drawn uniformly)", gt=0,
                            le=100.0)
    height: float = key(6.0, "m", "trunk height above the floor", gt=0, le=1000.0)
    corridor: float = key(0.0, "m", "width of a clear corridor centred on the leader's path "
                          "(horizontal distance; 0 = none)", ge=0, le=1000.0)
    spacing: float = key(0.0, "m", "least gap between two trunks' surfaces", ge=0, le=100.0)

    def check(self) -> None:
        if len(self.area) != 4 or self.area[0] >= self.area[1] or self.area[2] >= self.area[3]:
            self.fail(("area",), f"[obstacles_forest] area = {self.area}: expected [x_min, "
                      "x_max, y_min, y_max] with x_min < x_max and y_min < y_max (m)")
        if self.radius_min > self.radius_max:
            self.fail(("radius_min", "radius_max"), f"[obstacles_forest] radius_min = "
                      f"{self.radius_min:g} m exceeds radius_max = {self.radius_max:g} m")

    @property
    def active(self) -> bool:
        return self.count > 0


@dataclass(frozen=True)
class WallSection(Section):
    """``[obstacles_wall]``: a wall across the path with one rectangular window, made of four
    boxes (left, right, below and above the window)."""

    table = "obstacles_wall"

    width: float = key(0.0, "m", "length of the wall along its face (0 = no wall)", ge=0,
                       le=1000.0)
    height: float = key(5.0, "m", "height of the wall above the floor", gt=0, le=1000.0)
    thickness: float = key(0.2, "m", "thickness of the wall", gt=0, le=100.0)
    centre: list = key([4.0, 0.0], "m", "[x, y] of the middle of the wall's base", kind="floats")
    yaw: float = key(0.0, "deg", "heading of the wall's normal (0: the wall faces +x, lying "
                     "along y)", ge=-360.0, le=360.0)
    gap_centre: list = key([0.0, 2.0], "m", "the window's centre: [offset along the wall "
                           "from its middle, height above the floor]", kind="floats")
    gap_size: list = key([1.2, 1.2], "m", "the window's [width, height]", kind="floats",
                         gt=0)

    def check(self) -> None:
        for name in ("centre", "gap_centre", "gap_size"):
            if len(getattr(self, name)) != 2:
                self.fail((name,), f"[obstacles_wall] {name} = {getattr(self, name)}: expected "
                          "two numbers")
        if not self.active:
            return
        (u, z), (w, h) = self.gap_centre, self.gap_size
        if abs(u) + w / 2 >= self.width / 2 or z - h / 2 <= 0 or z + h / 2 >= self.height:
            self.fail(("gap_centre", "gap_size", "width", "height"),
                      f"[obstacles_wall] the window (gap_centre = {self.gap_centre}, gap_size = "
                      f"{self.gap_size} m) must lie inside the wall (width = {self.width:g} m, "
                      f"height = {self.height:g} m) with wall on every side")

    @property
    def active(self) -> bool:
        return self.width > 0


@dataclass(frozen=True)
class SafetySection(Section):
    """``[safety]``: the barrier-certificate safety filter (docs/obstacles.md)."""

    table = "safety"

    mode: str = key("off", "-", "off; centralized: one QP over every follower's acceleration "
                    "per control update; decentralized: each follower its own QP, sharing "
                    "each pairwise constraint by halves (Wang, Ames & Egerstedt 2017)",
                    kind="str", choices=SAFETY_MODES)
    radius: float = key(math.nan, "m", "least distance the filter keeps between two drones' "
                        "centres, and (minus the drone's collision radius) between a drone's "
                        "envelope and an obstacle (default: twice sim.collision_radius plus "
                        "margin)", kind="optfloat", gt=0, le=100.0)
    margin: float = key(0.1, "m", "added to the default radius, and kept from obstacles",
                        ge=0, le=10.0)
    accel_max: float = key(4.0, "m/s^2", "bound of each follower's acceleration per axis in "
                           "the filter's model, and the braking its barriers assume (alpha in "
                           "h = sqrt(2 alpha (d - D)) + d_dot)", gt=0, le=100.0)
    gamma: float = key(2.0, "1/s", "class-K gain: the filter keeps h_dot >= -gamma h",
                       gt=0, le=1000.0)
    kp: float = key(2.0, "1/s^2", "stiffness of the double-integrator model of the tracking "
                    "loop, a = kp (p_ref - p) + kv (v_ref - v): a change da of the acceleration "
                    "becomes the position-reference change da / kp", gt=0, le=1000.0)
    kv: float = key(2.5, "1/s", "damping of that model", ge=0, le=1000.0)
    range: float = key(5.0, "m", "obstacles whose surface is within this of a follower enter "
                       "its constraints (and its sensing, [formation] k_obs)", gt=0, le=1000.0)
    leader: bool = key(True, "-", "also keep the followers off the leader (which does not "
                       "take part: each follower carries the whole constraint)", kind="bool")
    slack_weight: float = key(1e6, "-", "penalty of the QP's slack (a constraint that cannot "
                              "be met is violated as little as this allows, never dropped)",
                              gt=0, le=1e12)

    @property
    def active(self) -> bool:
        return self.mode != "off"


#: Reach of the rotor disks beyond the arm, m (models/quadrotor.xml: prop radius 0.1 m).
PROP_RADIUS = 0.1


def collision_radius(sc) -> float:
    """m, radius of the sphere that holds a drone (``sim.collision_radius``, or the arm
    plus the rotor disk's radius)."""
    r = sc.sim.collision_radius
    return float(sc.quadrotor.arm_length + PROP_RADIUS if math.isnan(r) else r)


def safety_radius(sc) -> float:
    """m, the least centre distance the safety filter keeps between two drones
    (``safety.radius``, or twice the collision radius plus the margin)."""
    r = sc.safety.radius
    return float(2 * collision_radius(sc) + sc.safety.margin if math.isnan(r) else r)


def has_obstacles(sc) -> bool:
    """True when the scenario declares or generates any obstacle."""
    return bool(sc.obstacles) or sc.obstacles_forest.active or sc.obstacles_wall.active


def collision_checked(sc) -> bool:
    """True when the flight checks collisions (``sim.collision_check``; auto: with
    obstacles or a safety filter)."""
    mode = sc.sim.collision_check
    if mode != "auto":
        return mode == "on"
    return has_obstacles(sc) or sc.safety.active


#: The obstacle and safety tables, in file order.
SECTIONS = {"obstacles": ObstacleList, "obstacles_forest": ForestSection,
            "obstacles_wall": WallSection, "safety": SafetySection}
