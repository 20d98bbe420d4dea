"""MuJoCo stepping: rotor thrusts in, the paper's aerodynamic terms applied, state out.

How each term of the paper's model reaches MuJoCo
-------------------------------------------------
* Rotor thrust and yaw reaction torque: the four ``<motor>`` actuators per drone
  (``data.ctrl`` = per-rotor thrust, N).
* Translational friction -K_ft v: free-joint damping on the world-frame linear velocity
  (set by :func:`quadformation.scene.build_scene`), integrated by MuJoCo at every step.
* Rotational friction -K_fa w|w| and the rotor gyroscopic torque J_r Omega_r (-q, p, 0):
  body torques written to ``data.xfrc_applied``. With ``aero_update="physics"`` they are
  recomputed before every physics step; with ``"control"`` (the default, fast) they are
  held over one control period (``mj_step(model, data, nstep)``), a zero-order hold of
  terms that are ~1e-4 of the rotor torques at the default rates (docs/model.md).
"""

from __future__ import annotations

import mujoco
import numpy as np

from quadformation.dynamics import AeroSwitches, RigidState, aero_body_torque
from quadformation.errors import ParameterError
from quadformation.frames import mujoco_to_paper, paper_to_mujoco, quat_to_rotmat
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
    """

    def __init__(self, scene: Scene, *, aero: AeroSwitches = AeroSwitches(),
                 aero_update: str = "control"):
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
        self._qpos = _block_view(self.data.qpos, scene.qpos_adr, 7)
        self._qvel = _block_view(self.data.qvel, scene.qvel_adr, 6)
        self._ctrl = _block_view(self.data.ctrl, scene.actuator_ids[:, 0], 4)
        self._xfrc = _block_view(self.data.xfrc_applied.reshape(-1), 6 * scene.body_ids, 6)
        if any(v is None for v in (self._qpos, self._qvel, self._ctrl, self._xfrc)):
            raise ParameterError("scene layout is not one block per drone; "
                                 "build it with quadformation.scene.build_scene")
        self._thrust = np.zeros((n, 4))
        self._rotor_speed = np.zeros((n, 4))
        self._any_aero = aero.rot_friction or aero.gyroscopic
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

    # --- inputs -------------------------------------------------------------------
    def set_thrusts(self, thrust: np.ndarray) -> None:
        """Per-rotor thrusts (N, 4), N, within [0, b w_max^2] (the mixer saturates)."""
        self._thrust[:] = thrust
        self._ctrl[:] = thrust
        np.sqrt(self._thrust / self.params.thrust_coeff, out=self._rotor_speed)

    @property
    def rotor_speed(self) -> np.ndarray:
        """(N, 4) rad/s of the current commands."""
        return self._rotor_speed

    def _apply_aero(self) -> None:
        if not self._any_aero:
            return
        omega = self._qvel[:, 3:]
        tau_body = aero_body_torque(omega, self._rotor_speed, self.params, self.aero)
        R = quat_to_rotmat(self._qpos[:, 3:])
        self._xfrc[:, 3:] = np.einsum("nij,nj->ni", R, tau_body)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps with the current thrusts."""
        if self.aero_update == "control":
            self._apply_aero()
            mujoco.mj_step(self.model, self.data, nstep)
        else:
            for _ in range(nstep):
                self._apply_aero()
                mujoco.mj_step(self.model, self.data)
