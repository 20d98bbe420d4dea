"""The disturbance sections: ``[wind]``, ``[sensors]``, ``[plant]``, ``[motors]``, ``[links]``.

Each is a :class:`~quadformation.config.fields.Section`; at its defaults (zero level) it
is inactive (``active`` is False) and its feature is exactly off. The tables they drive
are computed by :mod:`quadformation.disturbances`; docs/disturbances.md describes the
models, their parameters and sources.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from quadformation.config.fields import FieldError, Section, key
from quadformation.layout import ANGLES, NX, POS, RATES, VEL

KNOT = 0.514444  #: m/s per knot
FOOT = 0.3048  #: m per foot

#: Wind speed at 20 ft, W20, of the low-altitude turbulence severities (MIL-F-8785C), kt.
TURBULENCE_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
TURBULENCE = ("off", "light", "moderate", "severe", "custom")
FIELDS = ("shared", "per_drone")
#: State groups of the sensor model and their indices in the paper's 12-state.
SENSOR_GROUPS = {"attitude": ANGLES, "rates": RATES, "position": POS, "velocity": VEL}


@dataclass(frozen=True)
class WindSection(Section):
    """``[wind]``: mean wind, discrete 1 - cos gusts and Dryden turbulence (world frame).

    The wind velocity is the velocity of the air, world frame, z up: ``mean = [3, 0, 0]``
    blows towards +x. Gusts are given as parallel lists, one entry per gust. Turbulence is
    the MIL-F-8785C low-altitude Dryden model; its u component lies along the horizontal
    mean wind (world x when there is none), v horizontal to its left, w up.
    """

    table = "wind"

    mean: list = key([0.0, 0.0, 0.0], "m/s", "mean wind velocity, world frame (the "
                    "direction the air moves to)", kind="vec3")
    gust_start: list = key([], "s", "start time of each gust", kind="floats", ge=0)
    gust_duration: list = key([], "s", "duration of each gust (1 - cos from zero back to "
                             "zero, peak at start + duration / 2)", kind="floats", gt=0)
    gust_amplitude: list = key([], "m/s", "peak wind speed of each gust", kind="floats", ge=0)
    gust_direction: list = key([], "-", "direction of each gust's air motion, world frame "
                              "[x, y, z] (normalized)", kind="matrix3")
    turbulence: str = key("off", "-", "Dryden turbulence: a MIL-F-8785C severity (W20 = 15, "
                         "30, 45 kt), custom (sigma_u, sigma_v, sigma_w given) or off",
                         kind="str", choices=TURBULENCE)
    sigma_u: float = key(math.nan, "m/s", "RMS turbulence along the mean wind (default: from "
                        "the severity and altitude)", kind="optfloat", ge=0)
    sigma_v: float = key(math.nan, "m/s", "RMS lateral turbulence (default as sigma_u)",
                        kind="optfloat", ge=0)
    sigma_w: float = key(math.nan, "m/s", "RMS vertical turbulence (default 0.1 W20)",
                        kind="optfloat", ge=0)
    L_u: float = key(math.nan, "m", "length scale along the mean wind (default h / (0.177 + "
                    "0.000823 h)^1.2, h in ft)", kind="optfloat", gt=0)
    L_v: float = key(math.nan, "m", "lateral length scale (default as L_u)", kind="optfloat",
                    gt=0)
    L_w: float = key(math.nan, "m", "vertical length scale (default h)", kind="optfloat", gt=0)
    altitude: float = key(5.0, "m", "height h at which intensities and length scales are "
                         "taken (the low-altitude model holds for 10 to 1000 ft)",
                         ge=3.048, le=304.8)
    airspeed: float = key(5.0, "m/s", "speed V at which the frozen turbulence field passes "
                         "the drone (time scales L / V); for a hovering drone, the mean wind "
                         "speed", gt=0)
    field: str = key("shared", "-", "shared: one turbulence field for the formation; "
                    "per_drone: independent draws per drone", kind="str", choices=FIELDS)

    def check(self) -> None:
        n = len(self.gust_start)
        lengths = {"gust_duration": len(self.gust_duration),
                   "gust_amplitude": len(self.gust_amplitude),
                   "gust_direction": len(self.gust_direction)}
        for key, m in lengths.items():
            if m != n:
                raise FieldError(f"[wind] {key} has {m} entries but gust_start has {n}: "
                                     "give start, duration, amplitude and direction for "
                                     "every gust", keys=(key, "gust_start"))
        for i, d in enumerate(self.gust_direction):
            if not any(d):
                raise FieldError(f"[wind] gust_direction[{i}] = {d}: a direction must not "
                                     "be the zero vector", keys=("gust_direction",))
        sigmas = (self.sigma_u, self.sigma_v, self.sigma_w)
        if self.turbulence == "custom" and any(math.isnan(s) for s in sigmas):
            raise FieldError("[wind] turbulence = 'custom' needs sigma_u, sigma_v and "
                                 "sigma_w (m/s); or choose light, moderate or severe",
                             keys=("turbulence", "sigma_u", "sigma_v", "sigma_w"))
        given = [k for k in ("sigma_u", "sigma_v", "sigma_w", "L_u", "L_v", "L_w")
                 if not math.isnan(getattr(self, k))]
        if self.turbulence == "off" and given:
            raise FieldError(f"[wind] {', '.join(given)} given but turbulence = 'off'; "
                                 "set turbulence to light, moderate, severe or custom",
                             keys=tuple(given))

    @property
    def active(self) -> bool:
        """True when any part of the wind is non-zero."""
        return (any(self.mean) or any(a > 0 for a in self.gust_amplitude)
                or self.turbulence != "off")


@dataclass(frozen=True)
class SensorsSection(Section):
    """``[sensors]``: additive white Gaussian noise and constant bias on the measured state.

    Per state group (attitude phi, theta, psi; their rates; world position; world
    velocity), the error is ``bias + noise``: ``noise`` is drawn afresh at every control
    update with the given std (per sample, as MuJoCo's sensor ``noise`` attribute);
    the bias is the fixed vector ``*_bias`` plus, per drone and axis, a value drawn once at
    the start with std ``*_bias_std``.
    """

    table = "sensors"

    attitude_noise: float = key(0.0, "rad", "white noise std of phi, theta, psi", ge=0)
    rates_noise: float = key(0.0, "rad/s", "white noise std of the Euler rates", ge=0)
    position_noise: float = key(0.0, "m", "white noise std of x, y, z", ge=0)
    velocity_noise: float = key(0.0, "m/s", "white noise std of the world velocity", ge=0)
    attitude_bias: list = key([0.0, 0.0, 0.0], "rad", "fixed bias of (phi, theta, psi), "
                             "every drone", kind="vec3")
    rates_bias: list = key([0.0, 0.0, 0.0], "rad/s", "fixed bias of the Euler rates",
                          kind="vec3")
    position_bias: list = key([0.0, 0.0, 0.0], "m", "fixed bias of (x, y, z)", kind="vec3")
    velocity_bias: list = key([0.0, 0.0, 0.0], "m/s", "fixed bias of the world velocity",
                             kind="vec3")
    attitude_bias_std: float = key(0.0, "rad", "std of a bias drawn once per drone and axis",
                                  ge=0)
    rates_bias_std: float = key(0.0, "rad/s", "std of a bias drawn once per drone and axis",
                               ge=0)
    position_bias_std: float = key(0.0, "m", "std of a bias drawn once per drone and axis",
                                  ge=0)
    velocity_bias_std: float = key(0.0, "m/s", "std of a bias drawn once per drone and axis",
                                  ge=0)

    def _vector(self, suffix: str) -> np.ndarray:
        out = np.zeros(NX)
        for group, idx in SENSOR_GROUPS.items():
            out[idx] = getattr(self, f"{group}_{suffix}")
        return out

    @property
    def noise_std(self) -> np.ndarray:
        """(12,) white-noise std per state, paper order."""
        return self._vector("noise")

    @property
    def bias(self) -> np.ndarray:
        """(12,) fixed bias per state, paper order."""
        return self._vector("bias")

    @property
    def bias_std(self) -> np.ndarray:
        """(12,) std of the per-drone drawn bias per state, paper order."""
        return self._vector("bias_std")

    @property
    def active(self) -> bool:
        return bool(self.noise_std.any() or self.bias.any() or self.bias_std.any())


@dataclass(frozen=True)
class PlantSection(Section):
    """``[plant]``: the flown drone relative to the controller's ``[quadrotor]`` model.

    Each value multiplies the matching ``[quadrotor]`` parameter for the MuJoCo scene; the
    T-S model and the gains keep ``[quadrotor]``. ``mass = 1.2`` flies a drone 20 % heavier
    than the one the controller was designed for.
    """

    table = "plant"

    mass: float = key(1.0, "-", "factor on the mass", gt=0)
    inertia: float = key(1.0, "-", "factor on Ix, Iy, Iz", gt=0)
    inertia_axes: list = key([1.0, 1.0, 1.0], "-", "further factors on Ix, Iy, Iz",
                            kind="vec3", gt=0)
    thrust_coeff: float = key(1.0, "-", "factor on the lift coefficient b", gt=0)
    drag_coeff: float = key(1.0, "-", "factor on the rotor drag coefficient d", gt=0)
    arm_length: float = key(1.0, "-", "factor on the arm length l", gt=0)
    friction: float = key(1.0, "-", "factor on the rotational and translational friction "
                         "coefficients Kfa, Kft", ge=0)

    @property
    def active(self) -> bool:
        return any(getattr(self, f.name) != 1.0 for f in dataclasses.fields(self)
                   if f.name != "inertia_axes") or any(v != 1.0 for v in self.inertia_axes)


@dataclass(frozen=True)
class MotorsSection(Section):
    """``[motors]``: first-order rotor-speed lag and rate limit between command and rotor.

    ``d omega / dt = (omega_cmd - omega) / tau``, with ``|d omega / dt|`` at most
    ``rate_limit``; tau = 0 and rate_limit = 0 switch each part off.
    """

    table = "motors"

    tau: float = key(0.0, "s", "rotor-speed time constant (0 = instant rotors)", ge=0, le=1.0)
    rate_limit: float = key(0.0, "rad/s^2", "largest rotor acceleration (0 = unlimited)",
                           ge=0)

    @property
    def active(self) -> bool:
        return self.tau > 0 or self.rate_limit > 0


@dataclass(frozen=True)
class LinksSection(Section):
    """``[links]``: delay and packet loss of the states the followers receive.

    The leader's state reaches each follower ``leader_delay`` seconds late, rounded to the
    nearest whole number of control periods; each packet is lost with probability
    ``leader_loss``, independently per receiver and update, and a lost packet leaves the
    last one received in use. Follower-to-follower neighbour states, used by the potential
    fields, have their own delay and loss.
    """

    table = "links"

    leader_delay: float = key(0.0, "s", "leader-to-follower delay (whole control periods)",
                             ge=0, le=10.0)
    leader_loss: float = key(0.0, "-", "probability that a leader packet is lost, in [0, 1)",
                            ge=0)
    neighbour_delay: float = key(0.0, "s", "follower-to-follower delay (whole control "
                                "periods)", ge=0, le=10.0)
    neighbour_loss: float = key(0.0, "-", "probability that a neighbour packet is lost, in "
                               "[0, 1)", ge=0)

    def check(self) -> None:
        for key in ("leader_loss", "neighbour_loss"):
            if not getattr(self, key) < 1.0:
                raise FieldError(f"[links] {key} = {getattr(self, key)!r}: must be in "
                                     "[0, 1) (1 would never deliver a packet)", keys=(key,))

    @property
    def active(self) -> bool:
        return any((self.leader_delay, self.leader_loss, self.neighbour_delay,
                    self.neighbour_loss))


@dataclass(frozen=True)
class DrydenParams:
    """Resolved Dryden turbulence parameters (what a ``[wind]`` section amounts to)."""

    sigma_u: float  #: m/s, RMS along the mean wind
    sigma_v: float  #: m/s, RMS lateral
    sigma_w: float  #: m/s, RMS vertical
    L_u: float  #: m, length scale along the mean wind
    L_v: float  #: m, lateral length scale
    L_w: float  #: m, vertical length scale
    airspeed: float  #: m/s, speed V of the turbulence field past the drone

    @property
    def sigmas(self) -> np.ndarray:
        """(3,) m/s, (sigma_u, sigma_v, sigma_w)."""
        return np.array([self.sigma_u, self.sigma_v, self.sigma_w])

    @property
    def lengths(self) -> np.ndarray:
        """(3,) m, (L_u, L_v, L_w)."""
        return np.array([self.L_u, self.L_v, self.L_w])


def dryden_params(cfg: WindSection) -> DrydenParams | None:
    """Intensities and length scales of the low-altitude Dryden model (MIL-F-8785C).

    With h the altitude in ft (10 ft <= h <= 1000 ft) and W20 the wind speed at 20 ft of the
    severity: sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2. Values given in the section replace
    the computed ones.

    Returns
    -------
    DrydenParams or None
        None when ``turbulence = 'off'``.
    """
    if cfg.turbulence == "off":
        return None
    h_ft = cfg.altitude / FOOT
    c = 0.177 + 0.000823 * h_ft
    if cfg.turbulence == "custom":
        sigma_w = sigma_uv = math.nan  # all three are given (checked by the section)
    else:
        sigma_w = 0.1 * TURBULENCE_W20_KT[cfg.turbulence] * KNOT
        sigma_uv = sigma_w / c**0.4
    length_uv = h_ft / c**1.2 * FOOT

    def pick(given, computed):
        return computed if math.isnan(given) else given

    return DrydenParams(sigma_u=pick(cfg.sigma_u, sigma_uv), sigma_v=pick(cfg.sigma_v, sigma_uv),
                        sigma_w=pick(cfg.sigma_w, sigma_w), L_u=pick(cfg.L_u, length_uv),
                        L_v=pick(cfg.L_v, length_uv), L_w=pick(cfg.L_w, cfg.altitude),
                        airspeed=cfg.airspeed)


def resolved_section(section) -> dict:
    """A section as the plain mapping the resolved ``scenario.toml`` writes.

    Computed defaults are written out (the Dryden intensities and length scales of a
    severity), and the not-a-number placeholders of switched-off turbulence are left out,
    since TOML has no "computed" value to read back. Loading the mapping again gives a
    section with the same tables.
    """
    out = {f.name: getattr(section, f.name) for f in dataclasses.fields(section)}
    if isinstance(section, WindSection):
        params = dryden_params(section)
        for key in ("sigma_u", "sigma_v", "sigma_w", "L_u", "L_v", "L_w"):
            if params is None:
                del out[key]
            else:
                out[key] = getattr(params, key)
    return out


#: The sections by scenario table name.
SECTIONS: dict[str, type] = {"wind": WindSection, "sensors": SensorsSection,
                             "plant": PlantSection, "motors": MotorsSection,
                             "links": LinksSection}
