"""The cascaded PD's per-drone kernel, on quadformation's compiled seam.

``pd_update(params, state, x, ref, thrust_ff, u, log)`` is what every compiled law is
(:mod:`quadformation.laws.base`): it runs inside the compiled loop and in batched worlds,
and un-compiled with ``sim.engine = "reference"``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadformation.frames import wrap
from quadformation.jit import kernel
from quadformation.laws import CompiledLaw


class PDParams(NamedTuple):
    kp_xy: float
    kd_xy: float
    kp_z: float
    kd_z: float
    kp_att: float
    kd_att: float
    kp_yaw: float
    kd_yaw: float
    tan_max_tilt: float
    mass: float
    gravity: float
    Ix: float
    Iy: float
    Iz: float
    arm_length: float


@kernel
def pd_update(p, state, x, ref, thrust_ff, u, log):
    """Commands u (4,) and the desired roll and pitch into log (2,), for one drone."""
    ax = p.kp_xy * (ref[6] - x[6]) + p.kd_xy * (ref[7] - x[7])
    ay = p.kp_xy * (ref[8] - x[8]) + p.kd_xy * (ref[9] - x[9])
    az = p.kp_z * (ref[10] - x[10]) + p.kd_z * (ref[11] - x[11])
    # small-angle inverse in the heading frame, tilt bounded
    c, s = math.cos(x[4]), math.sin(x[4])
    theta_d = (c * ax + s * ay) / p.gravity
    phi_d = (s * ax - c * ay) / p.gravity
    theta_d = max(-p.tan_max_tilt, min(p.tan_max_tilt, theta_d))
    phi_d = max(-p.tan_max_tilt, min(p.tan_max_tilt, phi_d))
    yaw_err = wrap(ref[4] - x[4])  # to (-pi, pi]
    tilt = math.cos(x[0]) * math.cos(x[2])
    u[0] = (p.mass * (p.gravity + az) + thrust_ff) / tilt
    u[1] = p.Ix * (p.kp_att * (phi_d - x[0]) - p.kd_att * x[1]) / p.arm_length
    u[2] = p.Iy * (p.kp_att * (theta_d - x[2]) - p.kd_att * x[3]) / p.arm_length
    u[3] = p.Iz * (p.kp_yaw * yaw_err - p.kd_yaw * x[5])
    log[0] = phi_d
    log[1] = theta_d


class PDController:
    """The cascaded PD for a batch of drones (a quadformation Controller)."""

    name = "pd"

    def __init__(self, params, gains):
        self._law = CompiledLaw(
            name="pd", update=pd_update,
            params=PDParams(gains.kp_xy, gains.kd_xy, gains.kp_z, gains.kd_z, gains.kp_att,
                            gains.kd_att, gains.kp_yaw, gains.kd_yaw,
                            math.tan(math.radians(gains.max_tilt_deg)), params.mass,
                            params.gravity, params.Ix, params.Iy, params.Iz,
                            params.arm_length),
            state_size=0, log_name="pd", log_size=2)

    def law(self) -> CompiledLaw:
        return self._law
