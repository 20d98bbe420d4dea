"""The vehicle: quadrotor physical parameters (``[quadrotor]``) and aerodynamic switches
(``[aero]``).

Every constant carries its unit and its source: paper Table 1, or "assumed" with the
reason (docs/model.md, "Errata and readings"). Scenario files override them by the plain
field names used here (``[quadrotor] mass = 0.5``); ``[quadrotor] vehicle`` picks a bundled
parameter set (``vehicles/*.toml``) that the other keys then override.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import tomllib
from pathlib import Path

from quadformation.config.fields import FieldError, Section, key, suggest
from quadformation.errors import ParameterError

#: Standard gravity, m/s^2 (world z up; docs/model.md, Errata and readings).
GRAVITY = 9.81
#: Largest ratio of the rotors' full thrust to the weight.
MAX_THRUST_TO_WEIGHT = 1000.0


def _p(default: float, unit: str, source: str, doc: str, *, positive: bool = True,
       range: tuple[float, float]):  # noqa: A002
    """A [quadrotor] field: > 0 (or >= 0 for friction and drag), within ``range``, the
    plausible values the model is checked for (beyond them the LQR design or MuJoCo's
    compiler is ill-conditioned, or overflows)."""
    return key(default, unit, doc, source=source, range=range,
               **({"gt": 0} if positive else {"ge": 0}))


@dataclass(frozen=True)
class QuadrotorParams(Section):
    """Physical parameters of one quadrotor (all drones of a scene share them).

    Fields are SI; ``metadata`` on each field gives unit, source and a description
    (``QuadrotorParams.describe()`` prints them). Values marked "assumed" are not in
    the paper's Table 1; docs/model.md ("Errata and readings") gives each one's reason.
    """

    table = "quadrotor"

    mass: float = _p(0.486, "kg", "Table 1", "mass of the quadrotor", range=(0.01, 100.0))
    arm_length: float = _p(0.225, "m", "Table 1", "rotor distance from the centre, l",
                           range=(0.01, 5.0))
    Ix: float = _p(4.856e-3, "kg m^2", "Table 1", "moment of inertia about body x",
                   range=(1e-7, 100.0))
    Iy: float = _p(4.856e-3, "kg m^2", "Table 1", "moment of inertia about body y",
                   range=(1e-7, 100.0))
    Iz: float = _p(8.801e-3, "kg m^2", "Table 1", "moment of inertia about body z",
                   range=(1e-7, 100.0))
    thrust_coeff: float = _p(2.923e-5, "N s^2/rad^2", "Table 1",
                             "lift coefficient b: rotor thrust f = b w^2", range=(1e-12, 1.0))
    drag_coeff: float = _p(1.12e-6, "N m s^2/rad^2", "Table 1",
                           "drag coefficient d: rotor yaw torque d w^2", range=(1e-14, 1.0))
    rotor_inertia: float = _p(
        2.8385e-5, "kg m^2",
        "assumed (Bouabdallah-type identification of a 0.486 kg quadrotor)",
        "rotor inertia J_r of the gyroscopic term", range=(1e-12, 1.0))
    Kfax: float = _p(5.567e-4, "N m s^2/rad^2", "assumed (same source as J_r)",
                     "rotational friction about x, quadratic in roll rate", positive=False,
                     range=(0.0, 1.0))
    Kfay: float = _p(5.567e-4, "N m s^2/rad^2", "assumed (same source as J_r)",
                     "rotational friction about y, quadratic in pitch rate", positive=False,
                     range=(0.0, 1.0))
    Kfaz: float = _p(6.354e-4, "N m s^2/rad^2", "assumed (same source as J_r)",
                     "rotational friction about z, quadratic in yaw rate", positive=False,
                     range=(0.0, 1.0))
    Kftx: float = _p(5.567e-4, "N s/m", "assumed (same source as J_r)",
                     "translational friction along world x, linear", positive=False,
                     range=(0.0, 100.0))
    Kfty: float = _p(5.567e-4, "N s/m", "assumed (same source as J_r)",
                     "translational friction along world y, linear", positive=False,
                     range=(0.0, 100.0))
    Kftz: float = _p(6.354e-4, "N s/m", "assumed (same source as J_r)",
                     "translational friction along world z, linear", positive=False,
                     range=(0.0, 100.0))
    max_rotor_speed: float = _p(
        405.0, "rad/s", "assumed (about 2 x hover speed, 202 rad/s: room above hover)",
        "rotor speed limit w_max; thrust per rotor is at most b w_max^2", range=(1.0, 1e5))
    gravity: float = _p(GRAVITY, "m/s^2", "assumed (standard gravity)",
                        "gravitational acceleration", range=(0.5, 50.0))
    drag_area_x: float = _p(0.01, "m^2", "assumed (order of a 0.5 kg quadrotor's frontal "
                            "area times C_d ~ 1; docs/disturbances.md)",
                            "body drag C_d A along body x (used when aero.body_drag)",
                            positive=False, range=(0.0, 10.0))
    drag_area_y: float = _p(0.01, "m^2", "assumed (as drag_area_x)",
                            "body drag C_d A along body y", positive=False, range=(0.0, 10.0))
    drag_area_z: float = _p(0.02, "m^2", "assumed (the rotor disc side, about twice the "
                            "frontal area)", "body drag C_d A along body z", positive=False,
                            range=(0.0, 10.0))
    air_density: float = _p(1.225, "kg/m^3", "assumed (ISA sea level)",
                            "air density rho of the body drag", range=(0.01, 100.0))

    def check(self) -> None:
        """Values legal alone but not together: a rigid body, a drone that can hover and
        is not absurdly overpowered, radii of gyration, yaw arm and friction rates."""
        ix, iy, iz = self.Ix, self.Iy, self.Iz
        if ix + iy < iz or iy + iz < ix or ix + iz < iy:
            raise FieldError(
                f"quadrotor.Ix, Iy, Iz = ({ix}, {iy}, {iz}) kg m^2: the inertia violates the "
                "triangle inequality (each moment must be <= the sum of the other two)",
                keys=("Ix", "Iy", "Iz"))

        def fail(keys: tuple[str, ...], text: str):
            names = ", ".join(f"quadrotor.{k}" for k in keys)
            raise FieldError(f"{names} together: {text}", keys=keys)

        weight = self.mass * self.gravity
        ratio = 4 * self.thrust_coeff * self.max_rotor_speed ** 2 / weight
        combo = ("mass", "gravity", "thrust_coeff", "max_rotor_speed")
        if ratio <= 1.0:
            fail(combo, f"the rotors' largest thrust 4 b w_max^2 is {ratio:.3g} x the weight "
                 f"m g (hover needs w = sqrt(m g / (4 b)) = {self.hover_rotor_speed:.4g} "
                 f"rad/s, above max_rotor_speed = {self.max_rotor_speed:g} rad/s): lower mass "
                 "or raise max_rotor_speed or thrust_coeff")
        if ratio > MAX_THRUST_TO_WEIGHT:
            fail(combo, f"the rotors' largest thrust 4 b w_max^2 is {ratio:.3g} x the weight "
                 f"m g (at most {MAX_THRUST_TO_WEIGHT:g}; the default is 4): lower "
                 "max_rotor_speed or thrust_coeff, or raise mass")
        for axis in ("Ix", "Iy", "Iz"):
            gyration = math.sqrt(getattr(self, axis) / self.mass)
            if not 0.01 * self.arm_length <= gyration <= 10 * self.arm_length:
                fail(("mass", axis, "arm_length"),
                     f"the radius of gyration sqrt({axis} / mass) = {gyration:.3g} m must lie "
                     f"within [0.01, 10] x arm_length = [{0.01 * self.arm_length:.3g}, "
                     f"{10 * self.arm_length:.3g}] m (default 0.44 x) for a rigid quadrotor")
        yaw_arm = self.drag_coeff / self.thrust_coeff
        if not 1e-4 <= yaw_arm <= self.arm_length:
            fail(("drag_coeff", "thrust_coeff", "arm_length"),
                 f"the yaw torque per newton of thrust d / b = {yaw_arm:.3g} m must lie "
                 f"within [1e-4, arm_length = {self.arm_length:g}] m (default 0.038 m)")
        if self.rotor_inertia > min(ix, iy, iz):
            fail(("rotor_inertia", "Ix", "Iy", "Iz"),
                 "a rotor's inertia J_r must not exceed the body's smallest moment")
        for axis in ("Kftx", "Kfty", "Kftz"):
            if getattr(self, axis) / self.mass > 100.0:
                fail((axis, "mass"), f"the friction rate {axis} / mass = "
                     f"{getattr(self, axis) / self.mass:.3g} 1/s is above 100 1/s (a 10 ms "
                     "time constant, faster than the controller)")

    # Derived quantities -----------------------------------------------------------
    @property
    def hover_rotor_speed(self) -> float:
        """w_eq = sqrt(m g / (4 b)), rad/s (paper Eq. 16)."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_coeff))

    @property
    def hover_thrust(self) -> float:
        """Total thrust m g that holds a level hover, N."""
        return self.mass * self.gravity

    @property
    def max_rotor_thrust(self) -> float:
        """Largest thrust of one rotor, b w_max^2, N."""
        return self.thrust_coeff * self.max_rotor_speed**2

    @property
    def yaw_torque_per_thrust(self) -> float:
        """d / b, m: yaw reaction torque per newton of rotor thrust."""
        return self.drag_coeff / self.thrust_coeff

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal moments (Ix, Iy, Iz), kg m^2."""
        return (self.Ix, self.Iy, self.Iz)

    @property
    def rot_friction(self) -> tuple[float, float, float]:
        """(Kfax, Kfay, Kfaz), N m s^2/rad^2."""
        return (self.Kfax, self.Kfay, self.Kfaz)

    @property
    def trans_friction(self) -> tuple[float, float, float]:
        """(Kftx, Kfty, Kftz), N s/m."""
        return (self.Kftx, self.Kfty, self.Kftz)

    @property
    def drag_area(self) -> tuple[float, float, float]:
        """(C_d A)_x, _y, _z, m^2, body axes."""
        return (self.drag_area_x, self.drag_area_y, self.drag_area_z)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_mapping(cls, values: dict, *, where: str = "[quadrotor]") -> "QuadrotorParams":
        """Build from a mapping of field names, rejecting unknown names."""
        names = cls.field_names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ParameterError(
                f"{where}: unknown key(s) {', '.join(unknown)}; accepted: {', '.join(names)}"
            )
        return cls(**values)

    @classmethod
    def describe(cls) -> str:
        """A table of every field with default, unit and source (for docs and --help)."""
        rows = []
        for f in dataclasses.fields(cls):
            rows.append(f"{f.name:16s} {f.default:<12g} {f.metadata['unit']:16s} "
                        f"{f.metadata['source']}: {f.metadata['doc']}")
        return "\n".join(rows)


#: The vehicle of a scenario that names none: the paper's Table 1 quadrotor (the defaults).
DEFAULT_VEHICLE = "table1"
#: Descriptive keys of a vehicle file (every other key is a QuadrotorParams field).
VEHICLE_INFO = ("name", "description")


def vehicle_names() -> list[str]:
    """The bundled vehicles (``vehicles/*.toml``), by name."""
    from quadformation.resources import vehicle_dir

    return sorted(p.stem for p in vehicle_dir().glob("*.toml"))


def vehicle_path(vehicle: str, *, relative_to: Path | None = None) -> Path:
    """The file of a vehicle: a bundled name's (``crazyflie2``), or the path of a vehicle
    TOML file, relative to ``relative_to`` (the scenario's folder) when not absolute.

    Raises
    ------
    ParameterError
        for a name that is neither, naming the accepted ones.
    """
    from quadformation.resources import vehicle_dir

    names = vehicle_names()
    if vehicle in names:
        return vehicle_dir() / f"{vehicle}.toml"
    if vehicle.endswith(".toml"):
        path = Path(vehicle)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        return path
    raise ParameterError(f"vehicle = {vehicle!r}: accepted values are "
                         f"{', '.join(map(repr, names))} (bundled), or the path of a "
                         f"vehicle .toml file{suggest(vehicle, names)}")


def vehicle_values(vehicle: str, *, relative_to: Path | None = None) -> dict[str, float]:
    """The [quadrotor] values of a vehicle (:func:`vehicle_path`).

    A vehicle file is data: a flat table of :class:`QuadrotorParams` fields (a subset: the
    others keep the Table 1 defaults) plus ``name`` and ``description``.

    Raises
    ------
    ParameterError
        naming the vehicle, the file and the accepted names or keys.
    """
    path = vehicle_path(vehicle, relative_to=relative_to)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParameterError(f"vehicle = {vehicle!r}: {path} cannot be read "
                             f"({exc.strerror or exc})") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise ParameterError(f"vehicle = {vehicle!r}: {path} is not valid TOML ({exc})") from None
    for info in VEHICLE_INFO:
        if info in data and not isinstance(data[info], str):
            raise ParameterError(f"vehicle = {vehicle!r}: {path}: {info} = "
                                 f"{str(data[info])[:60]}: expected a string")
    values = {k: v for k, v in data.items() if k not in VEHICLE_INFO}
    unknown = sorted(set(values) - set(QuadrotorParams.field_names()))
    if unknown:
        accepted = ("name", "description", *QuadrotorParams.field_names())
        raise ParameterError(f"vehicle = {vehicle!r}: {path}: unknown key(s) "
                             f"{', '.join(unknown)}; accepted: {', '.join(accepted)}"
                             f"{suggest(unknown[0], accepted)}")
    return values


def _switch(default: bool, doc: str):
    return key(default, "-", doc, kind="bool")


@dataclass(frozen=True)
class AeroSwitches(Section):
    """Which aerodynamic terms act (each can be switched off); the scenario's ``[aero]``.

    Attributes
    ----------
    rot_friction : quadratic rotational friction -K_fa w|w| (body axes).
    trans_friction : linear translational friction -K_ft v (world axes).
    gyroscopic : rotor gyroscopic torque J_r Omega_r (-q, p, 0) (body axes).
    body_drag : quadratic body drag -1/2 rho (C_d A)_a |v_rel| v_rel,a per body axis, with
        v_rel the velocity relative to the air (not in the paper; off by default).
    """

    table = "aero"

    rot_friction: bool = _switch(True, "quadratic rotational friction -K_fa w|w|")
    trans_friction: bool = _switch(True, "linear translational friction -K_ft v")
    gyroscopic: bool = _switch(True, "rotor gyroscopic torque J_r Omega_r")
    body_drag: bool = _switch(False, "quadratic body drag 1/2 rho C_d A |v_rel| v_rel per body "
                              "axis against the air-relative velocity (not in the paper; "
                              "quadrotor.drag_area_*, quadrotor.air_density)")
