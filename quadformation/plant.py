"""MuJoCo stepping: rotor thrusts in, the paper's aerodynamic terms applied, state out.

How each term of the paper's model reaches MuJoCo
-------------------------------------------------
* Rotor thrust and yaw reaction torque: with ``actuation="rotors"`` (the paper's scenes)
  the four ``<motor>`` actuators per drone (``data.ctrl`` = per-rotor thrust, N); with
  ``"wrench"`` (large formations, batched worlds) the same total force and torque about the
  centre of mass, with the aerodynamic wrench below, written as the free joint's generalized
  force (world force, body torque) to ``data.qfrc_applied`` before every physics step (equal
  to the rotor path to rounding: ``tests/test_law.py``).
* Translational friction -K_ft v: free-joint damping on the world-frame linear velocity
  (set by :func:`quadformation.scene.build_scene`), integrated by MuJoCo at every step.
* Rotational friction -K_fa w|w| and the rotor gyroscopic torque J_r Omega_r (-q, p, 0):
  body torques written to ``data.xfrc_applied``. With ``aero_update="physics"`` they are
  recomputed before every physics step; with ``"control"`` (the default, fast) they are
  held over one control period (``mj_step(model, data, nstep)``), a zero-order hold of
  terms that are ~1e-4 of the rotor torques at the default rates (docs/model.md).
* The quadratic body drag against the air-relative velocity and the linear friction's wind
  part (``[wind]``, ``aero.body_drag``): world forces in ``data.xfrc_applied``, held alike
  (the wrench path adds both to its ``qfrc_applied`` rows instead).

The forces are the kernels of :mod:`quadformation.forces`; the physics steps are
:func:`quadformation.loop.physics_steps`, the same code the closed loop runs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from quadformation.dynamics import AeroSwitches, RigidState
from quadformation.errors import ParameterError
from quadformation.forces import PlantConstants, aero_wrenches, plant_constants
from quadformation.frames import mujoco_to_paper, paper_to_mujoco
from quadformation.loop import physics_steps
from quadformation import mjc
from quadformation.scene import Scene

AERO_UPDATES = ("control", "physics")


def _block_view(arr: np.ndarray, starts: np.ndarray, width: int):
    """A (N, width) view of ``arr`` if the blocks are contiguous, else None."""
    n = len(starts)
    s0 = int(starts[0])
    if np.array_equal(starts, s0 + width * np.arange(n)):
        return arr[s0:s0 + n * width].reshape(n, width)
    return None


class MujocoPlant:
    """The physical plant of a scene: one ``MjData`` for all drones.

    Parameters
    ----------
    scene : Scene from :func:`quadformation.scene.build_scene`.
    aero : which of the paper's extra terms act; translational friction is a scene
        property (free-joint damping) and is switched there.
    aero_update : "control" or "physics", see the module docstring.
    constants : the force kernels' constants (default: from the scene's parameters and
        ``aero``, no body drag).
    """

    def __init__(self, scene: Scene, *, aero: AeroSwitches = AeroSwitches(),
                 aero_update: str = "control", constants: PlantConstants | None = None):
        if aero_update not in AERO_UPDATES:
            raise ParameterError(f"aero_update must be one of {AERO_UPDATES}, got {aero_update!r}")
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.params = scene.params
        self.aero = aero
        self.aero_update = aero_update
        self.n = scene.n_drones
        n = self.n
        self.actuation = scene.actuation
        self._qpos = _block_view(self.data.qpos, scene.qpos_adr, 7)
        self._qvel = _block_view(self.data.qvel, scene.qvel_adr, 6)
        self._ctrl = (_block_view(self.data.ctrl, scene.actuator_ids[:, 0], 4)
                      if self.actuation == "rotors" else np.zeros((n, 4)))
        self._xfrc = _block_view(self.data.xfrc_applied.reshape(-1), 6 * scene.body_ids, 6)
        self._qfrc = _block_view(self.data.qfrc_applied, scene.qvel_adr, 6)
        if any(v is None for v in (self._qpos, self._qvel, self._ctrl, self._xfrc, self._qfrc)):
            raise ParameterError("scene layout is not one block per drone; "
                                 "build it with quadformation.scene.build_scene")
        self._rotor_speed = np.zeros((n, 4))
        #: Constants of the compiled force kernels
        self._c = constants if constants is not None else plant_constants(self.params, aero=aero)
        #: wind (N, 3) m/s, world frame, that :meth:`hold_aero` and :meth:`step` use (the
        #: closed loop passes its wind table to the kernels itself)
        self.wind = np.zeros((n, 3))
        c = self._c
        self._any_aero = bool(c.rot_friction or c.gyroscopic or c.body_drag)
        #: True when step() must act before every physics step (not only once per call)
        self.per_step_forces = self.actuation == "wrench" or (
            aero_update == "physics" and self._any_aero)
        # Where the aero torques of one control instant are held (world frame, columns
        # 3:6): straight in xfrc_applied when nothing else writes there, else a buffer.
        self._aero_held = (self._xfrc if self.actuation == "rotors" else np.zeros((n, 6)))
        mujoco.mj_forward(self.model, self.data)

    # --- state --------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def qpos(self) -> np.ndarray:
        """(N, 7) view: position (m, world) and quaternion (w, x, y, z) of each drone."""
        return self._qpos

    @property
    def ctrl(self) -> np.ndarray:
        """(N, 4) rotor thrusts, N: a view of ``data.ctrl`` ("rotors") or the plant's own
        buffer ("wrench"). Write through :meth:`set_thrusts` or a compiled kernel."""
        return self._ctrl

    @property
    def qfrc(self) -> np.ndarray:
        """(N, 6) view of each drone's free-joint ``qfrc_applied`` (world force N, body
        torque N m): where the wrench path writes."""
        return self._qfrc

    @property
    def constants(self) -> PlantConstants:
        """Constants of the compiled force kernels."""
        return self._c

    @property
    def qvel(self) -> np.ndarray:
        """(N, 6) view: linear velocity (m/s, world) and body angular velocity (rad/s)."""
        return self._qvel

    def paper_state(self) -> np.ndarray:
        """(N, 12) paper state of every drone (Eq. 5)."""
        return mujoco_to_paper(self._qpos, self._qvel)

    def rigid_state(self) -> RigidState:
        q = self._qpos
        v = self._qvel
        return RigidState(pos=q[:, :3].copy(), quat=q[:, 3:].copy(), vel=v[:, :3].copy(),
                          omega=v[:, 3:].copy())

    def set_paper_state(self, x: np.ndarray) -> None:
        """Place every drone at paper state x (N, 12)."""
        qpos, qvel = paper_to_mujoco(x)
        self._qpos[:] = qpos
        self._qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    def set_rigid_state(self, s: RigidState) -> None:
        self._qpos[:, :3] = s.pos
        self._qpos[:, 3:] = s.quat
        self._qvel[:, :3] = s.vel
        self._qvel[:, 3:] = s.omega
        mujoco.mj_forward(self.model, self.data)

    # --- inputs ---------------------------------------------------------------------
    def set_thrusts(self, thrust: np.ndarray) -> None:
        """Per-rotor thrusts (N, 4), N, within [0, b w_max^2] (the mixer saturates)."""
        self._ctrl[:] = thrust
        np.sqrt(self._ctrl / self.params.thrust_coeff, out=self._rotor_speed)

    @property
    def rotor_speed(self) -> np.ndarray:
        """(N, 4) rad/s of the current commands."""
        return self._rotor_speed

    @property
    def aero_buffer(self) -> np.ndarray:
        """(N, 6) array whose columns 3:6 hold the aero torques (world frame) over a control
        period when ``aero_update="control"``; the compiled loop writes them here."""
        return self._aero_held

    def hold_aero(self) -> None:
        """Compute the aerodynamic wrench at this instant into :attr:`aero_buffer`."""
        aero_wrenches(self._qpos, self._qvel, self._rotor_speed, self.wind, self._c,
                      self._aero_held)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps with the current thrusts."""
        if self.aero_update == "control":
            self.hold_aero()
        self.step_held(nstep)

    def step_held(self, nstep: int) -> None:
        """Like :meth:`step`, for a caller that has already written this control instant's
        aerodynamic wrench into :attr:`aero_buffer`: the closed loop's own physics kernel
        (:func:`quadformation.loop.physics_steps`)."""
        model, data = mjc.addresses(self.model, self.data)
        with mjc.untimed:
            physics_steps(model, data, int(nstep), self.per_step_forces,
                          self.aero_update == "physics", self.actuation == "wrench",
                          self._qpos, self._qvel, self._rotor_speed, self.wind, self._c,
                          self._aero_held, self._ctrl, self._qfrc)


def record_open_loop(plant: MujocoPlant, thrust: np.ndarray, seconds: float, *,
                     log_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Fly open loop with constant rotor thrusts and log the motion.

    Parameters
    ----------
    plant : MujocoPlant, from its current state.
    thrust : (N, 4) N, held for the whole flight.
    seconds : s of simulated time.
    log_rate : Hz; a whole number of physics steps per sample.

    Returns
    -------
    times (T,) s and qpos (T, N, 7), T = seconds * log_rate + 1 (the start included).
    """
    plant.set_thrusts(thrust)
    nstep = int(round(1.0 / (log_rate * plant.model.opt.timestep)))
    times, qpos = [], []
    for _ in range(int(round(seconds * log_rate)) + 1):
        times.append(plant.time)
        qpos.append(plant.qpos.copy())
        plant.step(nstep)
    return np.array(times), np.array(qpos)
