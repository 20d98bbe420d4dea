"""The ``[lqr]`` section: the diagonal LQR weights every rule of the PDC (and the single
LQR) is designed with."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from quadformation.config.fields import FieldError, Section, key

#: LQR weights are kept within [1 / WEIGHT_MAX, WEIGHT_MAX] (or 0 for Q).
WEIGHT_MAX = 1e8


def _w(default: float, unit: str, doc: str):
    return key(default, unit, doc, ge=0)


@dataclass(frozen=True)
class LqrWeights(Section):
    """Diagonal LQR weights Q (12 x 12) and R (4 x 4) (Eq. 21), chosen here (not in the paper).

    Bryson-style: each weight is 1 / (acceptable excursion)^2. The defaults were tuned
    for the paper's 1 m steps: settle in ~3 s, tilt under ~15 deg, no rotor saturation.
    """

    table = "lqr"

    angle: float = _w(4.0, "1/rad^2", "roll and pitch angle")
    angle_rate: float = _w(0.5, "s^2/rad^2", "roll and pitch rate")
    yaw: float = _w(4.0, "1/rad^2", "yaw angle")
    yaw_rate: float = _w(0.5, "s^2/rad^2", "yaw rate")
    pos_xy: float = _w(4.0, "1/m^2", "x and y position")
    vel_xy: float = _w(2.0, "s^2/m^2", "x and y velocity")
    pos_z: float = _w(16.0, "1/m^2", "z position")
    vel_z: float = _w(4.0, "s^2/m^2", "z velocity")
    thrust: float = _w(1.0, "1/N^2", "total thrust u1")
    torque: float = _w(100.0, "1/N^2", "roll and pitch force differences u2, u3")
    yaw_torque: float = _w(2000.0, "1/(N m)^2", "yaw torque u4")
    pos_int_xy: float = key(1.0, "1/(m s)^2", "control.integral: x and y position-error "
                            "integrals", gt=0)
    pos_int_z: float = key(4.0, "1/(m s)^2", "control.integral: z position-error integral",
                           gt=0)
    int_limit_xy: float = key(2.0, "m s", "control.integral: anti-windup clamp of the x and y "
                              "integrals (each held within +-this)", gt=0, le=1e4)
    int_limit_z: float = key(2.0, "m s", "control.integral: anti-windup clamp of the z "
                             "integral", gt=0, le=1e4)

    def check(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v == 0 and f.name in ("thrust", "torque", "yaw_torque"):
                raise FieldError(
                    f"lqr.{f.name} = {v!r}: Q weights must be >= 0 and R weights > 0 "
                    f"({f.metadata['unit']}, {f.metadata['doc']})", keys=(f.name,))
            if v > WEIGHT_MAX or (0 < v < 1.0 / WEIGHT_MAX):
                raise FieldError(
                    f"lqr.{f.name} = {v!r}: keep weights within [1e-8, 1e8] "
                    f"({f.metadata['unit']}); the Riccati solver is ill-conditioned beyond",
                    keys=(f.name,))

        for name in ("yaw", "pos_xy", "pos_z"):  # the others may be 0 (seen through these)
            if getattr(self, name) == 0:
                raise FieldError(
                    f"[lqr] {name} = 0 leaves the rules without a stable closed loop: the yaw, "
                    "pos_xy and pos_z weights must be > 0 (LQR does not regulate a state its "
                    "cost cannot see)", keys=(name,))

    @property
    def Q(self) -> np.ndarray:
        return np.diag([self.angle, self.angle_rate, self.angle, self.angle_rate,
                        self.yaw, self.yaw_rate, self.pos_xy, self.vel_xy,
                        self.pos_xy, self.vel_xy, self.pos_z, self.vel_z])

    @property
    def Q_int(self) -> np.ndarray:
        """(3, 3) weights of the position-error integrals (x, y, z) of the LQI design."""
        return np.diag([self.pos_int_xy, self.pos_int_xy, self.pos_int_z])

    @property
    def int_limit(self) -> np.ndarray:
        """(3,) m s, anti-windup clamps of the x, y, z integrals."""
        return np.array([self.int_limit_xy, self.int_limit_xy, self.int_limit_z])

    @property
    def R(self) -> np.ndarray:
        return np.diag([self.thrust, self.torque, self.torque, self.yaw_torque])
