"""Build the MuJoCo scene: ground, light, one leader and N followers, from the parameter set.

``models/quadrotor.xml`` supplies the layout (rotor directions, spin signs, visuals);
the parameter set supplies every magnitude (mass, inertia, arm length, d/b, thrust limit),
so a scenario's ``[quadrotor]`` overrides reach the physics.

The XML is parsed once per scene and what the scene leaves out (actuators of the wrench
path, geoms and sites without visuals) is deleted once; each distinct parameter set gets
one prepared copy, and every drone attaches (copies) its set's. A 128-drone batch of worlds
builds in ~30 ms instead of ~200 ms (benchmarks/bench_setup.py), to the same model byte for
byte as parsing and pruning the XML per drone (tests/test_scene.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from quadformation.errors import ParameterError
from quadformation.frames import euler_to_quat
from quadformation.layout import DRONE_COLOURS  # noqa: F401 - drawn in every view
from quadformation.config.vehicle import QuadrotorParams
from quadformation.resources import model_path

#: The bundled quadrotor model.
QUADROTOR_XML = model_path("quadrotor")


#: How rotor forces reach MuJoCo (see :func:`build_scene`).
ACTUATIONS = ("rotors", "wrench")

#: MuJoCo integrators by the names scenario files use.
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass(frozen=True)
class Scene:
    """A compiled scene and where each drone lives in it.

    Attributes
    ----------
    model : mujoco.MjModel
    n_drones : int, leader plus followers; drone 0 is the leader.
    names : tuple of str, body names (``leader``, ``follower1``, ...).
    body_ids : (N,) int, body index of each drone (contiguous).
    qpos_adr : (N,) int, start of each drone's 7 free-joint qpos entries.
    qvel_adr : (N,) int, start of each drone's 6 free-joint qvel entries.
    actuator_ids : (N, 4) int, actuator of rotor 1..4 of each drone ((N, 0) for "wrench").
    params : QuadrotorParams the scene was built from.
    actuation : "rotors" (four thrust motors per drone) or "wrench" (no actuators: the
        plant applies the same rotor wrench through ``qfrc_applied``; see plant.py).
    """

    model: mujoco.MjModel
    n_drones: int
    names: tuple[str, ...]
    body_ids: np.ndarray
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    actuator_ids: np.ndarray
    params: QuadrotorParams
    actuation: str = "rotors"


def _unit(v: np.ndarray, what: str, xml_path: Path = QUADROTOR_XML) -> np.ndarray:
    n = np.linalg.norm(v)
    if n == 0:
        raise ParameterError(f"{xml_path}: {what} sits at the body origin; "
                             "it needs a direction")
    return v / n


def _yaw_sign(act: mujoco.MjsActuator, xml_path: Path) -> float:
    """The spin sign of a rotor motor: the sign of its gear's yaw entry."""
    sign = np.sign(np.array(act.gear, dtype=float)[5])
    if sign == 0:
        raise ParameterError(f"{xml_path}: actuator {act.name} gear has no yaw entry; "
                             "expected '0 0 1 0 0 +-d/b'")
    return sign


def _parse(xml_path: Path) -> mujoco.MjSpec:
    if not Path(xml_path).is_file():
        raise ParameterError(f"quadrotor model {xml_path} not found: quadformation reads "
                             "models/ from its checkout; install it editable from the "
                             "repository (`pip install -e .`, as scripts/setup.sh does)")
    return mujoco.MjSpec.from_file(str(xml_path))


def _apply_params(spec: mujoco.MjSpec, params: QuadrotorParams, xml_path: Path) -> mujoco.MjSpec:
    """Set the parameter set's magnitudes on the quadrotor in ``spec`` (in place).

    Directions and spin signs are read from the elements as parsed; elements a scene left
    out (actuators of the wrench path, geoms and sites without visuals) are skipped.
    """
    body = spec.body("quadrotor")
    body.explicitinertial = True
    body.mass = params.mass
    body.inertia = np.array(params.inertia)
    body.ipos = np.zeros(3)
    for i in range(1, 5):
        site = spec.site(f"rotor{i}")
        if site is not None:
            site.pos = params.arm_length * _unit(np.array(site.pos), f"site rotor{i}", xml_path)
        act = spec.actuator(f"rotor{i}")
        if act is not None:
            act.gear = np.array([0, 0, 1, 0, 0, _yaw_sign(act, xml_path)
                                 * params.yaw_torque_per_thrust])
            act.ctrlrange = np.array([0.0, params.max_rotor_thrust])
    # Rotor visuals follow the arm length.
    for i in range(1, 5):
        geom = spec.geom(f"prop{i}")
        if geom is not None:
            d = _unit(np.array(geom.pos[:2].tolist() + [0.0]), f"geom prop{i}", xml_path)
            geom.pos = np.array([d[0] * params.arm_length, d[1] * params.arm_length,
                                 geom.pos[2]])
    for axis in ("x", "y"):
        geom = spec.geom(f"arm_{axis}")
        if geom is not None:
            e = np.array([1.0, 0, 0]) if axis == "x" else np.array([0, 1.0, 0])
            geom.fromto = np.concatenate([-params.arm_length * e, params.arm_length * e])
    return spec


def _drone_template(xml_path: Path, *, actuators: bool, visual: bool,
                    timestep: float) -> mujoco.MjSpec:
    """The parsed quadrotor, checked, with what the scene leaves out deleted (once).

    Each distinct parameter set gets a copy of it (:func:`_apply_params`), attached once
    per drone; parsing and pruning it per drone cost 1.4 ms a drone (128-drone batch).
    """
    spec = _parse(xml_path)
    spec.option.timestep = timestep  # the scene's value: no attach conflict to report
    for i in range(1, 5):  # the layout is checked whatever the scene keeps of it
        _unit(np.array(spec.site(f"rotor{i}").pos), f"site rotor{i}", xml_path)
        _unit(np.array(spec.geom(f"prop{i}").pos[:2].tolist() + [0.0]), f"geom prop{i}",
              xml_path)
        _yaw_sign(spec.actuator(f"rotor{i}"), xml_path)
    if not actuators:
        for i in range(1, 5):
            spec.delete(spec.actuator(f"rotor{i}"))
    if not visual:
        for element in list(spec.geoms) + list(spec.sites):
            spec.delete(element)
    return spec


def _world_spec(*, gravity: float, timestep: float, integrator: str, contacts: bool,
                damping: str = "implicit",
                render_size: tuple[int, int], floor_size: float) -> mujoco.MjSpec:
    """The scene without its drones: options, floor, sky, light (see :func:`build_scene`)."""
    spec = mujoco.MjSpec()
    spec.modelname = "quadformation"
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = np.array([0.0, 0.0, -gravity])
    if damping == "explicit":  # the Euler step's damping as a force (mjDSBL_EULERDAMP)
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    if not contacts:
        # No contacts and nothing else to constrain (free joints, no equality, limit or
        # friction loss): MuJoCo's constraint stage is skipped whole, the same arithmetic.
        spec.option.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                                     | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
                                     | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    spec.visual.global_.offwidth = int(render_size[0])
    spec.visual.global_.offheight = int(render_size[1])
    spec.visual.map.zfar = 200.0
    spec.stat.extent = 10.0
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     mark=mujoco.mjtMark.mjMARK_EDGE, rgb1=[0.82, 0.84, 0.86],
                     rgb2=[0.76, 0.78, 0.80], markrgb=[0.35, 0.38, 0.42],
                     width=512, height=512)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.72, 0.90],
                     rgb2=[0.92, 0.95, 0.98], width=256, height=1536)
    spec.add_material(name="floor", textures=["", "grid"], texrepeat=[floor_size, floor_size],
                      reflectance=0.0)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            # third size: render-grid spacing; coarse cells draw 2x faster
                            size=[floor_size, floor_size, floor_size / 4], material="floor")
    spec.worldbody.add_light(name="sun", pos=[0, 0, 25], dir=[0, 0, -1],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7],
                             specular=[0.1, 0.1, 0.1], castshadow=False)
    return spec


#: Collision bits of obstacles and of the drones' envelopes (the floor and the drones' hulls
#: keep MuJoCo's default bit 1, so they touch as ever and the envelopes do not touch the floor).
OBSTACLE_BIT = 2
#: Geom group of the drones' envelopes (not drawn: the renderer shows groups 0-2).
ENVELOPE_GROUP = 3
#: Colour of obstacles in the video (half transparent).
OBSTACLE_RGBA = (0.55, 0.45, 0.35, 0.55)  # see-through: the drones stay in view
_GEOM_TYPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
               "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}


def _add_obstacles(spec: mujoco.MjSpec, obstacles) -> None:
    """Each obstacle as a static geom of the world body (colliding with the drones'
    envelopes through :data:`OBSTACLE_BIT`)."""
    for o in obstacles.items:
        half = o.yaw / 2
        spec.worldbody.add_geom(name=o.name, type=_GEOM_TYPES[o.kind],
                                size=list(o.size) + [0.0] * (3 - len(o.size)),
                                pos=list(o.pos), quat=[np.cos(half), 0.0, 0.0, np.sin(half)],
                                rgba=list(OBSTACLE_RGBA), contype=OBSTACLE_BIT,
                                conaffinity=OBSTACLE_BIT)


def build_scene(
    params: QuadrotorParams | Sequence[QuadrotorParams],
    initial_positions: np.ndarray,
    *,
    initial_yaw: np.ndarray | None = None,
    timestep: float = 0.001,
    integrator: str = "euler",
    trans_friction: bool = True,
    render_size: tuple[int, int] = (1280, 720),
    floor_size: float = 60.0,
    actuation: str = "rotors",
    contacts: bool = True,
    visual: bool = True,
    damping: str = "implicit",
    obstacles=None,
    envelope: float | None = None,
) -> Scene:
    """Compile a scene of ``len(initial_positions)`` drones; the first is the leader.

    Parameters
    ----------
    params : QuadrotorParams shared by every drone, or one per drone (batched worlds: each
        drone its own mass, inertia, arm; gravity must be the same for all).
    initial_positions : (N, 3) m, world frame; the model's ``qpos0``.
    initial_yaw : (N,) rad, optional initial heading of each drone.
    timestep : physics step, s.
    integrator : one of :data:`INTEGRATORS`.
    trans_friction : apply the paper's linear translational friction -K_ft v as free-joint
        damping on the world-frame linear velocity (exact, integrated by MuJoCo each step).
    render_size : (width, height) of the off-screen framebuffer, px.
    floor_size : half-size of the floor plane, m.
    actuation : "rotors" (the paper's scenes: four site ``<motor>`` per drone) or "wrench"
        (no actuators; for large formations, whose site-actuator transmissions dominate
        MuJoCo's step: docs/performance.md).
    contacts : False disables contact detection and forces (``mjDSBL_CONTACT``, and the then
        empty constraint stage): a flight in which no contact occurs is unchanged, and drones
        (or whole worlds) may overlap.
    visual : False leaves out the drones' geoms and sites (with contacts off and the wrench
        path nothing physical reads them: mass and inertia are explicit), which MuJoCo would
        otherwise place at every step; for batched worlds that are never rendered.
    damping : "implicit" (MuJoCo's Euler default: the free-joint damping, the linear
        friction, integrated implicitly through a factorization of M + h D each step) or
        "explicit" (``mjDSBL_EULERDAMP``: the damping force from the step's velocity, like
        every other force; a cheaper step). Euler only.
    obstacles : :class:`quadformation.obstacles.Obstacles`, static geoms of the world body
        (None or empty: none, today's scene).
    envelope : m, a sphere of this radius around each drone (geom ``envelope``, group
        :data:`ENVELOPE_GROUP`, not drawn, no mass) that collides with the obstacles and
        the other drones' envelopes: the collision checks' sphere, as MuJoCo's contacts see
        it. None: no envelope (today's drones).
    """
    pos0 = np.asarray(initial_positions, dtype=float)
    if pos0.ndim != 2 or pos0.shape[1] != 3 or len(pos0) < 1:
        raise ParameterError(f"initial positions must be (N, 3) with N >= 1, got {pos0.shape}")
    n = len(pos0)
    per_drone = [params] * n if isinstance(params, QuadrotorParams) else list(params)
    if len(per_drone) != n:
        raise ParameterError(f"{len(per_drone)} parameter sets for {n} drones")
    if len({p.gravity for p in per_drone}) != 1:
        raise ParameterError("every drone of a scene must have the same gravity")
    params = per_drone[0]
    yaw0 = np.zeros(n) if initial_yaw is None else np.asarray(initial_yaw, dtype=float)
    if integrator not in INTEGRATORS:
        raise ParameterError(f"unknown integrator {integrator!r}; accepted: "
                             f"{', '.join(INTEGRATORS)}")
    if damping not in ("implicit", "explicit") or (damping == "explicit"
                                                   and integrator != "euler"):
        raise ParameterError(f"damping {damping!r} with integrator {integrator!r}: accepted "
                             "'implicit', or 'explicit' with the Euler integrator")
    if actuation not in ACTUATIONS:
        raise ParameterError(f"unknown actuation {actuation!r}; accepted: {', '.join(ACTUATIONS)}")
    if not (timestep > 0 and np.isfinite(timestep)):
        raise ParameterError(f"physics timestep must be > 0 s, got {timestep!r}")

    if not visual and (actuation != "wrench" or contacts):
        raise ParameterError("a scene without visual geoms needs the wrench path "
                             "and contacts off")

    spec = _world_spec(gravity=params.gravity, timestep=timestep, integrator=integrator,
                       contacts=contacts, damping=damping, render_size=render_size, floor_size=floor_size)
    if obstacles is not None and len(obstacles):
        _add_obstacles(spec, obstacles)

    names = tuple(["leader"] + [f"follower{i}" for i in range(1, n)])
    quat0 = euler_to_quat(np.stack([np.zeros(n), np.zeros(n), yaw0], axis=-1))
    template = _drone_template(QUADROTOR_XML, actuators=actuation == "rotors", visual=visual,
                               timestep=timestep)
    children: dict[QuadrotorParams, mujoco.MjSpec] = {}  # one per distinct parameter set
    spec.copy_during_attach = True  # each attach copies: one child serves many drones
    for i, name in enumerate(names):
        child = children.get(per_drone[i])
        if child is None:
            child = children[per_drone[i]] = _apply_params(template.copy(), per_drone[i],
                                                           QUADROTOR_XML)
            if envelope is not None:
                child.body("quadrotor").add_geom(
                    name="envelope", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[envelope, 0, 0],
                    group=ENVELOPE_GROUP, contype=OBSTACLE_BIT, conaffinity=OBSTACLE_BIT,
                    rgba=[1.0, 1.0, 1.0, 0.0])
        if visual:
            rgba = DRONE_COLOURS[i % len(DRONE_COLOURS)]
            child.geom("hull").rgba = np.array(rgba)
            child.geom("prop1").rgba = np.array(rgba[:3] + (0.5,))
        frame = spec.worldbody.add_frame(pos=pos0[i], quat=quat0[i])
        frame.attach_body(child.body("quadrotor"), f"{name}/", "")

    model = spec.compile()
    body_ids = np.array([model.body(f"{nm}/quadrotor").id for nm in names])
    if actuation == "wrench" and np.any(model.body_ipos[body_ids] != 0.0):
        raise ParameterError("the wrench path writes each drone's wrench as its free joint's "
                             "generalized force, which needs the centre of mass at the body "
                             "origin (body_ipos = 0); models/quadrotor.xml was changed")
    jnt_ids = np.array([model.joint(f"{nm}/root").id for nm in names])
    act_ids = (np.array([[model.actuator(f"{nm}/rotor{k}").id for k in range(1, 5)]
                         for nm in names]) if actuation == "rotors" else
               np.zeros((n, 0), dtype=int))
    qvel_adr = model.jnt_dofadr[jnt_ids].copy()
    if trans_friction:
        for a, p in zip(qvel_adr, per_drone):
            model.dof_damping[a:a + 3] = p.trans_friction
    return Scene(model=model, n_drones=n, names=names, body_ids=body_ids,
                 qpos_adr=model.jnt_qposadr[jnt_ids].copy(), qvel_adr=qvel_adr,
                 actuator_ids=act_ids, params=params, actuation=actuation)
