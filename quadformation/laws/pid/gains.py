"""The ``[pid]`` section: gains of the cascaded PID baseline, and the names of what it
keeps and logs per drone."""

from __future__ import annotations

from dataclasses import dataclass

from quadformation.config.fields import FieldError, Section, key

#: Per-drone state of :func:`pid_update` (``CompiledLaw.state_size`` entries).
STATE_FIELDS = ("int_x", "int_y", "int_z",  # m s, integral of the position error (world)
                "int_p", "int_q", "int_r",  # rad, integral of the body-rate error
                "prev_p", "prev_q", "prev_r",  # rad/s, body rate at the previous update
                "primed")  # 1 once prev_* hold a measurement (the rate D term starts then)
#: What the law logs per update (``log_name = "pid"``).
LOG_FIELDS = ("phi_des", "theta_des", "thrust_des")  # rad, rad, N (= u1)


@dataclass(frozen=True)
class PIDGains(Section):
    """Gains of the cascaded PID (scenario section ``[pid]``).

    Every gain is model-free: the outer loop's are accelerations per position, velocity
    and integrated error; the inner loops' are rates per angle error and angular
    accelerations per rate error. The defaults are tuned for the Table 1 quadrotor at
    250 Hz by pole placement with bandwidths ~2 (position) : ~10 (attitude) : ~40 rad/s
    (rate); docs/control.md gives the design and the measured step responses.
    """

    table = "pid"

    pos_p_xy: float = key(5.2, "1/s^2", "x and y position P gain: m/s^2 per m of error",
                         ge=0)
    pos_d_xy: float = key(4.3, "1/s", "x and y velocity-error (D) gain: m/s^2 per m/s",
                         ge=0)
    pos_i_xy: float = key(1.2, "1/s^3", "x and y position integral gain: m/s^2 per m s",
                         ge=0)
    pos_p_z: float = key(12.0, "1/s^2", "z position P gain", ge=0)
    pos_d_z: float = key(6.5, "1/s", "z velocity-error (D) gain", ge=0)
    pos_i_z: float = key(4.5, "1/s^3", "z position integral gain (removes the altitude "
                        "error of a mass or thrust mismatch)", ge=0)
    integral_limit: float = key(3.0, "m/s^2", "anti-windup: largest acceleration the "
                               "position integrator may contribute, per axis", ge=0)
    max_tilt_deg: float = key(35.0, "deg", "largest tilt the position loop may ask for",
                             gt=0, le=80.0)
    min_thrust_ratio: float = key(0.2, "-", "lowest vertical thrust the position loop may "
                                 "ask for, as a fraction of m g (keeps the desired tilt "
                                 "defined in a fast descent)", gt=0, le=1.0)
    att_p: float = key(8.0, "1/s", "roll and pitch angle P gain: rad/s per rad", ge=0)
    yaw_p: float = key(4.0, "1/s", "yaw angle P gain: rad/s per rad", ge=0)
    rate_p: float = key(40.0, "1/s", "roll and pitch body-rate P gain: rad/s^2 per rad/s",
                       ge=0)
    rate_i: float = key(0.0, "1/s^2", "roll and pitch body-rate integral gain", ge=0)
    rate_d: float = key(0.0, "-", "roll and pitch body-rate D gain (on the measured rate): "
                       "rad/s^2 per rad/s^2", ge=0)
    yaw_rate_p: float = key(20.0, "1/s", "yaw body-rate P gain", ge=0)
    yaw_rate_i: float = key(0.0, "1/s^2", "yaw body-rate integral gain", ge=0)
    yaw_rate_d: float = key(0.0, "-", "yaw body-rate D gain", ge=0)
    rate_integral_limit: float = key(20.0, "rad/s^2", "anti-windup: largest angular "
                                    "acceleration the rate integrator may contribute, per "
                                    "axis", ge=0)
    attitude_feedforward: bool = key(True, "-", "add the reference's acceleration (read from "
                                    "its roll and pitch) and its angular rates as "
                                    "feedforward", kind="bool")

    def check(self) -> None:
        for axis in ("xy", "z"):
            kp, kd, ki = (getattr(self, f"pos_{k}_{axis}") for k in "pdi")
            # Routh-Hurwitz of s^3 + kd s^2 + kp s + ki (double integrator, perfect inner loop)
            if kp <= 0 or kd <= 0 or kd * kp <= ki:
                raise FieldError(
                    f"pid.pos_p_{axis} = {kp:g}, pos_d_{axis} = {kd:g}, pos_i_{axis} = "
                    f"{ki:g}: the position loop s^3 + d s^2 + p s + i is stable only with "
                    f"p > 0, d > 0 and d p > i; raise pos_d_{axis} or lower pos_i_{axis}",
                    keys=(f"pos_p_{axis}", f"pos_d_{axis}", f"pos_i_{axis}"))
        if self.att_p <= 0 or self.rate_p <= 0 or self.yaw_p <= 0 or self.yaw_rate_p <= 0:
            raise FieldError(
                "pid.att_p, yaw_p, rate_p and yaw_rate_p must be > 0: without them the "
                f"attitude is not held (got {self.att_p:g}, {self.yaw_p:g}, "
                f"{self.rate_p:g}, {self.yaw_rate_p:g} 1/s)",
                keys=("att_p", "yaw_p", "rate_p", "yaw_rate_p"))
