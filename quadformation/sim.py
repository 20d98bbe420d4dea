"""The closed loop that wires plant, controller and formation; returns a named result.

Per control update (``control_rate`` Hz), for all drones at once:
state from MuJoCo -> leader reference and follower references -> PDC commands ->
mixer (saturation counted) -> rotor thrusts -> ``substeps`` MuJoCo steps.
The log is time-major and preallocated; a run that diverges or is interrupted keeps
everything computed up to that point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from quadformation.control import PDCController, design_lqr
from quadformation.dynamics import AeroSwitches
from quadformation.formation import FollowerReferences
from quadformation.frames import DPHI, DTHETA, NX, PHI, POS, PSI, THETA, VEL
from quadformation.fuzzy import TSModel
from quadformation.mixer import Mixer
from quadformation.plant import MujocoPlant
from quadformation.references import attitude_for_acceleration
from quadformation.scenario import Scenario
from quadformation.scene import Scene, build_scene

STATUSES = ("completed", "diverged", "interrupted")


@dataclass(frozen=True)
class SimResult:
    """A run: time-major logs of every drone (drone 0 is the leader) and its status.

    Attributes
    ----------
    scenario : the Scenario that was run.
    t : (T,) s, control-update times.
    state : (T, N, 12) paper state (Eq. 5) at t.
    qpos : (T, N, 7) MuJoCo free-joint qpos (m, quaternion w x y z) at t, for replay.
    ref : (T, N, 12) reference each drone tracked from t.
    u : (T, N, 4) PDC command (u1 N, u2 N, u3 N, u4 N m), before saturation.
    thrust : (T, N, 4) N, applied rotor thrusts (after saturation).
    rotor_speed : (T, N, 4) rad/s.
    saturated : (T, N, 4) bool, rotor command outside [0, b w_max^2].
    mu : (T, N, r) rule activations.
    status : "completed", "diverged" or "interrupted".
    message : why the run stopped early ("" when completed).
    wall_time_s : s of wall-clock time spent in the loop.
    """

    scenario: Scenario
    t: np.ndarray
    state: np.ndarray
    qpos: np.ndarray
    ref: np.ndarray
    u: np.ndarray
    thrust: np.ndarray
    rotor_speed: np.ndarray
    saturated: np.ndarray
    mu: np.ndarray
    status: str
    message: str
    wall_time_s: float

    @property
    def n_drones(self) -> int:
        return self.state.shape[1]

    @property
    def positions(self) -> np.ndarray:
        """(T, N, 3) m."""
        return self.state[:, :, POS]

    @property
    def sim_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


@dataclass
class Loop:
    """Everything a run needs, built once from a scenario (gains designed ahead of the loop)."""

    scenario: Scenario
    scene: Scene
    plant: MujocoPlant
    controller: PDCController
    mixer: Mixer
    followers: FollowerReferences

    @classmethod
    def build(cls, sc: Scenario) -> "Loop":
        p = sc.quadrotor
        scene = build_scene(p, sc.initial_positions,
                            initial_yaw=np.full(1 + sc.n_followers, np.deg2rad(sc.leader.yaw_deg)),
                            timestep=sc.sim.timestep, integrator=sc.sim.integrator,
                            trans_friction=sc.aero.trans_friction,
                            render_size=(sc.video.width, sc.video.height))
        aero = AeroSwitches(rot_friction=sc.aero.rot_friction,
                            trans_friction=sc.aero.trans_friction,
                            gyroscopic=sc.aero.gyroscopic)
        plant = MujocoPlant(scene, aero=aero, aero_update=sc.sim.aero_update)
        model = TSModel.build(sc.rule_base(), p)
        controller = PDCController(model, design_lqr(model, sc.lqr), trim=sc.control.trim)
        followers = FollowerReferences(sc.formation_config(), sc.n_followers)
        return cls(sc, scene, plant, controller, Mixer(p), followers)


def simulate(sc: Scenario, *, duration: float | None = None, progress: bool = True,
             loop: Loop | None = None) -> SimResult:
    """Fly a scenario on MuJoCo.

    Parameters
    ----------
    sc : Scenario.
    duration : s, overrides ``sc.sim.duration``.
    progress : show a progress bar on stderr.
    loop : a prebuilt :class:`Loop` (e.g. to reuse its scene for rendering).
    """
    loop = loop or Loop.build(sc)
    plant, ctrl, mixer, followers = loop.plant, loop.controller, loop.mixer, loop.followers
    T_end = sc.sim.duration if duration is None else float(duration)
    dt_c = 1.0 / sc.sim.control_rate
    nsub = sc.substeps
    n_steps = int(round(T_end / dt_c))
    n = 1 + sc.n_followers
    r = ctrl.model.rules.size
    path = sc.leader_path()
    yaw_ref = np.deg2rad(sc.leader.yaw_deg)
    max_cos_tilt = np.cos(np.deg2rad(sc.sim.max_tilt_deg))
    feedforward = sc.leader.feedforward
    g = sc.quadrotor.gravity

    T = n_steps + 1
    t_log = np.zeros(T)
    x_log = np.zeros((T, n, NX))
    q_log = np.zeros((T, n, 7))
    ref_log = np.zeros((T, n, NX))
    u_log = np.zeros((T, n, 4))
    f_log = np.zeros((T, n, 4))
    w_log = np.zeros((T, n, 4))
    sat_log = np.zeros((T, n, 4), dtype=bool)
    mu_log = np.zeros((T, n, r))
    x_ref = np.zeros((n, NX))

    status, message = "completed", ""
    bar = tqdm(total=n_steps, desc=f"{sc.name}: flying", unit="step", disable=not progress,
               leave=False, mininterval=0.5)
    wall0 = time.perf_counter()
    k = 0
    try:
        for k in range(T):
            t = k * dt_c
            x = plant.paper_state()
            # Divergence: non-finite state, a crash-like tilt, or a runaway position.
            cos_tilt = np.cos(x[:, PHI]) * np.cos(x[:, THETA])
            if (not np.isfinite(x).all() or (cos_tilt < max_cos_tilt).any()
                    or (np.abs(x[:, POS]) > sc.sim.max_distance).any()):
                bad = int(np.argmin(np.where(np.isfinite(cos_tilt), cos_tilt, -2)))
                status = "diverged"
                message = (f"drone {bad} ({loop.scene.names[bad]}) left the safe envelope at "
                           f"t = {t:.3f} s (tilt > {sc.sim.max_tilt_deg:g} deg, non-finite "
                           f"state, or |position| > {sc.sim.max_distance:g} m); the log up to "
                           "there is kept. Lower the formation gains or the leader's speed.")
                break
            ref = path.at(t)
            x_ref[0] = 0.0
            x_ref[0, POS] = ref.pos
            x_ref[0, VEL] = ref.vel
            x_ref[0, PSI] = yaw_ref
            if feedforward:
                phi_ff, theta_ff = attitude_for_acceleration(ref.acc, yaw_ref, g)
                nxt = attitude_for_acceleration(path.at(t + dt_c).acc, yaw_ref, g)
                x_ref[0, PHI], x_ref[0, THETA] = phi_ff, theta_ff
                x_ref[0, DPHI] = (nxt[0] - phi_ff) / dt_c
                x_ref[0, DTHETA] = (nxt[1] - theta_ff) / dt_c
            followers(x, out=x_ref[1:])
            out = ctrl.command(x, x_ref)
            mix = mixer.mix(out.u)
            plant.set_thrusts(mix.thrust)
            t_log[k] = t
            x_log[k] = x
            q_log[k] = plant.qpos
            ref_log[k] = x_ref
            u_log[k] = out.u
            f_log[k] = mix.thrust
            w_log[k] = mix.rotor_speed
            sat_log[k] = mix.saturated
            mu_log[k] = out.mu
            if k < n_steps:
                plant.step(nsub)
                if k % 100 == 99:
                    bar.update(100)
        else:
            k = T
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {k * dt_c:.3f} s"
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    keep = k if status != "completed" else T
    keep = max(keep, 1)
    return SimResult(scenario=sc, t=t_log[:keep], state=x_log[:keep], qpos=q_log[:keep],
                     ref=ref_log[:keep], u=u_log[:keep], thrust=f_log[:keep],
                     rotor_speed=w_log[:keep], saturated=sat_log[:keep], mu=mu_log[:keep],
                     status=status, message=message, wall_time_s=wall)
