"""A cascaded PD law as a quadformation plug-in: the declaration (light to import).

``LAW`` says what quadformation needs to know: the law's name, its scenario table
(:class:`PDGains`, declared with :func:`quadformation.config.key` like every section), how
to build it from a scenario, and what it logs. The kernel lives in :mod:`.kernel` and is
imported only when a flight builds the law.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadformation.config import Section, key
from quadformation.laws import Law


@dataclass(frozen=True)
class PDGains(Section):
    """``[pd]``: gains of the cascaded PD (accelerations per error, model-free)."""

    table = "pd"

    kp_xy: float = key(2.0, "1/s^2", "x and y position gain: m/s^2 per m", gt=0)
    kd_xy: float = key(2.5, "1/s", "x and y velocity gain: m/s^2 per m/s", gt=0)
    kp_z: float = key(4.0, "1/s^2", "z position gain", gt=0)
    kd_z: float = key(3.0, "1/s", "z velocity gain", gt=0)
    kp_att: float = key(60.0, "1/s^2", "roll and pitch angle gain: rad/s^2 per rad", gt=0)
    kd_att: float = key(12.0, "1/s", "roll and pitch rate gain: rad/s^2 per rad/s", gt=0)
    kp_yaw: float = key(6.0, "1/s^2", "yaw angle gain", gt=0)
    kd_yaw: float = key(2.5, "1/s", "yaw rate gain", gt=0)
    max_tilt_deg: float = key(30.0, "deg", "largest tilt asked for", gt=0, le=60.0)

    def check(self) -> None:
        if self.kd_xy ** 2 < 2 * self.kp_xy * 0.5:
            self.fail(("kd_xy", "kp_xy"), "[pd] kd_xy is too small for kp_xy: keep "
                      "kd_xy^2 >= kp_xy (damping ratio >= 0.5)")


def _build(sc):
    from quadformation_pd.kernel import PDController

    return PDController(sc.quadrotor, sc.pd)


LAW = Law(name="pd", build=_build, sections={"pd": PDGains}, log_name="pd", log_size=2,
          doc="example plug-in: a cascaded PD (position, then attitude) compiled by numba")
