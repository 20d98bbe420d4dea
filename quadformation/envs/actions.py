"""Action modes: what a follower's action in [-1, 1] commands, and the commands it gives.

Every mode maps an action ``a`` (n, dim) of the n followers, each entry in [-1, 1], to the
loop's commands u (u1 N, u2 N, u3 N, u4 N m; :mod:`quadformation.laws.host`) through the
*controller's* model of the quadrotor (``[quadrotor]``: m g, b, w_max, d / b):

=============== === ===========================================================================
mode            dim what a = 0 gives, and the scale of a = +-1
=============== === ===========================================================================
thrust_torque   4   hover: u1 = m g + a1 s1, s1 = min(m g, 4 f_max - m g) N; u2 = a2 m g / 2 N,
                    u3 = a3 m g / 2 N; u4 = a4 (d / b) m g / 2 N m
rotor_speeds    4   hover speeds: w_j = w_h + a_j min(w_h, w_max - w_h) rad/s, u by Eq. (3)
attitude        4   collective thrust u1 as in thrust_torque; roll and pitch set-points
                    a2, a3 times ``pid.max_tilt_deg``; a yaw-rate set-point a4 times
                    :data:`YAW_RATE_SCALE` rad/s; tracked by the PID baseline's attitude and
                    body-rate loops (``[pid]`` gains)
reference       3   the scenario's own law on its own reference: the position reference of
                    each follower moved by a times :data:`REFERENCE_SCALE` m (x, y, z, world)
=============== === ===========================================================================

The leader is always flown by the scenario's law on its own path.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel
from quadformation.laws.base import command
from quadformation.laws.pid.law import PIDController, PIDParams, body_rate_loop
from quadformation.layout import NU, X, Y, Z

MODES = ("thrust_torque", "rotor_speeds", "attitude", "reference")
#: Entries of a follower's action in each mode.
ACTION_DIM = {"thrust_torque": 4, "rotor_speeds": 4, "attitude": 4, "reference": 3}
#: m, the largest position-reference correction of the ``reference`` mode, per axis
#: (assumed: a third of the paper's formation radius R = 1.5 m).
REFERENCE_SCALE = 0.5
#: rad/s, the largest yaw-rate set-point of the ``attitude`` mode (assumed: about 57 deg/s,
#: a gentle yaw for a 0.5 kg quadrotor).
YAW_RATE_SCALE = 1.0


@kernel
def shift_references(ref, a, scale):
    """``reference`` mode: the followers' position references ref[1:] (N, 12) moved by
    ``scale * a`` (a (n, 3) their actions, world x, y, z), in place, unless every entry of
    a is 0 (then ref is left exactly as it is). Returns whether it moved them. The one
    implementation for the single env (:meth:`Commander.commands`) and the batched vector
    env (:func:`quadformation.envs.batched.command_worlds`)."""
    moved = False
    for i in range(a.shape[0]):
        for q in range(3):
            if a[i, q] != 0.0:
                moved = True
    if moved:
        for i in range(a.shape[0]):
            ref[1 + i, X] += scale * a[i, 0]
            ref[1 + i, Y] += scale * a[i, 1]
            ref[1 + i, Z] += scale * a[i, 2]
    return moved


class AttitudeScales(NamedTuple):
    """Scales of the ``attitude`` mode (compiled as a typed tuple)."""

    hover_thrust: float  #: N, m g of the controller's model
    thrust_span: float  #: N, u1 per unit of a1
    max_tilt: float  #: rad, roll and pitch set-point per unit of a2, a3
    max_yaw_rate: float  #: rad/s, yaw-rate set-point per unit of a4


@kernel
def attitude_command_of(p, s, state, x, a, u):
    """Commands u (4,) of one drone for attitude set-points ``a`` (4,) in [-1, 1]:
    collective thrust, roll, pitch (rad) and yaw rate (rad/s), through the PID baseline's
    attitude P loop and body-rate PID (:func:`quadformation.laws.pid.law.pid_update`, steps
    3-4: its :func:`~quadformation.laws.pid.law.body_rate_loop`); ``state`` (10,) the PID's
    per-drone state.

    Parameters
    ----------
    p : PIDParams.  s : AttitudeScales.  x : (12,) measured state.
    """
    phi, theta = x[0], x[2]
    u[0] = s.hover_thrust + a[0] * s.thrust_span
    rd_phi = p.att_p[0] * (a[1] * s.max_tilt - phi)
    rd_theta = p.att_p[1] * (a[2] * s.max_tilt - theta)
    rd_psi = a[3] * s.max_yaw_rate
    body_rate_loop(p, state, x, rd_phi, rd_theta, rd_psi, u)


@kernel
def _attitude_rows(p, s, state, x, a, u):
    for i in range(a.shape[0]):
        attitude_command_of(p, s, state[i], x[i], a[i], u[i])


class Commander:
    """Commands of every drone of one world for the followers' actions in one mode.

    Parameters
    ----------
    mode : one of :data:`MODES`.
    sc : the scenario (its controller model, ``[pid]`` gains, control rate).
    controller : the scenario's own law (flies the leader; in ``reference`` mode, all).
    """

    def __init__(self, mode: str, sc, controller):
        p = sc.quadrotor
        self.mode = mode
        self.controller = controller
        self.law = controller.law()
        self.n = 1 + sc.n_followers
        self.params = p
        hover = self.hover = float(p.hover_thrust)
        self.thrust_span = min(hover, 4.0 * p.max_rotor_thrust - hover)
        self.torque_scale = np.array([hover / 2, hover / 2, p.yaw_torque_per_thrust * hover / 2])
        w_h = float(p.hover_rotor_speed)
        self.speed_hover, self.speed_span = w_h, min(w_h, p.max_rotor_speed - w_h)
        self.b = float(p.thrust_coeff)
        self.thrust_to_input = _thrust_to_input(p)
        if mode == "attitude":
            pid = PIDController.from_scenario(sc)
            self.pid_params: PIDParams = pid.law().params
            self.scales = AttitudeScales(hover_thrust=hover, thrust_span=self.thrust_span,
                                         max_tilt=math.radians(sc.pid.max_tilt_deg),
                                         max_yaw_rate=YAW_RATE_SCALE)
        self.reset()

    def reset(self) -> None:
        """Fresh law states (start of an episode)."""
        self.law_state = self.law.new_state(self.n)
        self.baseline_state = self.law.new_state(self.n)
        if self.mode == "attitude":
            self.pid_state = np.zeros((self.n - 1, 10))

    def commands(self, x: np.ndarray, ref: np.ndarray, thrust_ff: float, a: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u (N, 4), law log (N, log_size), reference (N, 12) the law tracked) for measured
        states x (N, 12), the loop's references ref (N, 12) and actions a (n, dim)."""
        if self.mode == "reference":
            if a.any():  # a zero action leaves the reference exactly as it is
                ref = ref.copy()
                shift_references(ref, a, REFERENCE_SCALE)
            out = command(self.controller, x, ref, thrust_ff=thrust_ff, state=self.law_state)
            return out.u, out.log, ref
        lead = command(self.controller, x[:1], ref[:1], thrust_ff=thrust_ff,
                       state=self.law_state[:1])
        u = np.empty((self.n, NU))
        u[0] = lead.u[0]
        log = np.zeros((self.n, self.law.log_size))
        log[0] = lead.log[0]
        self.follower_commands(x, a, u[1:])
        return u, log, ref

    def law_actions(self, x: np.ndarray, ref: np.ndarray, thrust_ff: float) -> np.ndarray:
        """The followers' actions (n, 4) in [-1, 1] that ask for what the scenario's own law
        commands (``thrust_torque``: its u; ``rotor_speeds``: the mixer's saturated rotor
        speeds of its u), clipped: the law as a policy of this mode, with a law state of
        its own (call once per step)."""
        if self.mode not in ("thrust_torque", "rotor_speeds"):
            raise ValueError(f"the scenario's law is a policy of the thrust_torque and "
                             f"rotor_speeds modes; in {self.mode!r} mode "
                             + ("a zero action is the law itself" if self.mode == "reference"
                                else "it has no attitude set-points to give"))
        u = command(self.controller, x, ref, thrust_ff=thrust_ff,
                    state=self.baseline_state).u[1:]
        if self.mode == "thrust_torque":
            a = np.empty_like(u)
            a[:, 0] = (u[:, 0] - self.hover) / self.thrust_span
            a[:, 1:] = u[:, 1:] / self.torque_scale
        else:
            from quadformation.mixer import Mixer

            w = Mixer(self.params).mix(u).rotor_speed
            a = (w - self.speed_hover) / self.speed_span
        return np.clip(a, -1.0, 1.0)

    def follower_commands(self, x: np.ndarray, a: np.ndarray, u: np.ndarray) -> None:
        """The followers' commands u (n, 4), written in place, for actions a (n, 4) in the
        modes other than ``reference``; x (N, 12) the measured states, leader first."""
        if self.mode == "thrust_torque":
            u[:, 0] = self.hover + a[:, 0] * self.thrust_span
            u[:, 1:] = a[:, 1:] * self.torque_scale
        elif self.mode == "rotor_speeds":
            w = self.speed_hover + a * self.speed_span
            u[:] = (self.b * w * w) @ self.thrust_to_input.T
        elif self.mode == "attitude":
            _attitude_rows(self.pid_params, self.scales, self.pid_state,
                           np.ascontiguousarray(x[1:]), np.ascontiguousarray(a, dtype=float), u)
        else:
            raise ValueError("the reference mode's followers are flown by the law")


def _thrust_to_input(p) -> np.ndarray:
    from quadformation.mixer import Mixer

    return Mixer(p).thrust_to_input


__all__ = ["ACTION_DIM", "MODES", "REFERENCE_SCALE", "YAW_RATE_SCALE", "Commander",
           "shift_references"]
