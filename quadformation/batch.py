"""Many worlds in one MuJoCo model: K samples of the same structure flown in one ``MjData``.

A sweep of small formations is dominated by MuJoCo's fixed cost per ``mj_step`` call, not
by the drones (docs/performance.md). Here K samples with the same number of drones, physics
step, control rate, integrator and control law become K disjoint worlds of one model:

* every drone carries its own mass, inertia and arm (``[plant]`` per sample) in the model;
* contact detection is off (``sim.contacts = "off"``): the worlds overlap in space without
  touching, and each drone's rigid-body step is the same arithmetic as in a model of its
  own world alone, so every sample's log equals its single-world run **bit for bit** (the
  single run with :data:`BATCH_SETTINGS`, which a batched sweep records in each row's
  overrides; ``tests/test_batch.py``);
* the linear friction is taken explicitly by MuJoCo's Euler step (``sim.damping =
  "explicit"``: no factorization of M + h D per step; the x case moves by 0.4 um);
* rotor forces go through the wrench path (site actuators cost actuators x DOF);
* each world has its own gains, rule base, references, formation, disturbance tables and
  log, and the same per-update law (:func:`quadformation.loop.control_step`);
* a world that diverges or reaches its end is *parked*: held still at its last state with
  its weight balanced, so it never disturbs the others, while they fly on.

:func:`simulate_batch` returns one :class:`SimResult` per sample, in order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import types
from numba.extending import overload

from quadformation import loop as loop_kernel
from quadformation import logstore, mjc
from quadformation.disturbances import plant_params
from quadformation.errors import ParameterError
from quadformation.forces import joint_forces
from quadformation.forces import plant_constants
from quadformation.jit import kernel
from quadformation.layout import NX
from quadformation.mixer import Mixer
from quadformation.config.vehicle import QuadrotorParams
from quadformation.scenario import Scenario
from quadformation.scene import build_scene
from quadformation.logstore import LogBuffers
from quadformation.sim import (allocate_log, build_controller, build_formation, flight_inputs,
                               mujoco_warnings, outcome, result_of)

#: Keys every sample of a batch must share, and the value each batched flight uses.
BATCH_SETTINGS = {"sim.actuation": "wrench", "sim.contacts": "off", "sim.damping": "explicit"}


def structure_key(sc: Scenario) -> tuple:
    """Samples with the same key can be flown as worlds of one model."""
    from quadformation.scenario import law_log_size

    return (1 + sc.n_followers, sc.sim.timestep, sc.sim.control_rate, sc.sim.integrator,
            sc.sim.damping,
            sc.sim.aero_update, sc.sim.engine, sc.control.law, law_log_size(sc),
            sc.quadrotor.gravity, sc.formation.mode)


def _is_record(value) -> bool:
    return isinstance(value, tuple) and hasattr(value, "_fields")


def stack_records(records: list):
    """One record (NamedTuple) of the records' class whose every field holds all records'
    values along a new first axis: arrays stacked (each zero-padded to the largest shape
    along every axis: shorter flights' tables, features off in some worlds), scalars as
    (W,) arrays, nested records stacked alike. :func:`world_of` takes record w back out.

    Padding is never read: a table row past a world's last update, or the table of a
    feature that is off in that world, is not looked at (a wind table padded from one row
    to T reads zeros, as the one row of still air did).
    """
    first = records[0]
    fields = []
    for name in first._fields:
        values = [getattr(r, name) for r in records]
        if _is_record(values[0]):
            fields.append(stack_records(values))
        elif isinstance(values[0], np.ndarray):
            if len({v.dtype for v in values}) != 1 or len({v.ndim for v in values}) != 1:
                raise ParameterError(f"batched worlds differ in the kind of {name!r}")
            shape = tuple(max(v.shape[a] for v in values) for a in range(values[0].ndim))
            out = np.zeros((len(values),) + shape, dtype=values[0].dtype)
            for i, v in enumerate(values):
                out[(i,) + tuple(slice(0, m) for m in v.shape)] = v
            fields.append(out)
        else:
            fields.append(np.array(values))
    return type(first)(*fields)


def world_of(stacked, w):
    """World w's record out of a :func:`stack_records` record: its own class, every array
    field a view of row w (no copy), every scalar field a scalar again."""
    return type(stacked)(*(world_of(v, w) if _is_record(v) else v[w] for v in stacked))


@overload(world_of, jit_options={"_nrt": False})
def _world_of_compiled(stacked, w):
    """:func:`world_of` in compiled code: the record rebuilt from its fields' rows (views
    and scalars, nothing counted or copied), generated per record type."""
    if not isinstance(stacked, types.BaseNamedTuple):
        return None
    parts = [f"world_of(stacked[{i}], w)" if isinstance(ty, types.BaseNamedTuple)
             else f"stacked[{i}][w]" for i, ty in enumerate(stacked.types)]
    namespace = {"cls": stacked.instance_class, "world_of": world_of}
    exec(f"def impl(stacked, w):\n    return cls({', '.join(parts)})\n", namespace)
    return namespace["impl"]


def batchable(sc: Scenario) -> bool:
    """True when a sample can fly in a batch at all (else it flies alone)."""
    return (sc.sim.actuation == "wrench" and sc.sim.contacts == "off"
            and sc.sim.aero_update == "control" and sc.sim.engine == "fast")


@dataclass
class _World:
    """One sample's part of the batch: the same pieces a single flight builds."""

    sc: Scenario
    law: object
    formation: object  #: the formation strategy (a CompiledFormation)
    law_state: np.ndarray
    consts: loop_kernel.LoopConstants
    tables: loop_kernel.Tables
    log: loop_kernel.LogArrays
    t: np.ndarray
    names: tuple[str, ...]
    flown: QuadrotorParams  #: the drone MuJoCo flies (``[quadrotor]`` times ``[plant]``)


def _world(sc: Scenario) -> _World:
    p = sc.quadrotor
    flown = plant_params(p, sc.plant)
    controller = build_controller(sc)
    if not hasattr(controller, "law"):
        raise ParameterError(f"control.law = {sc.control.law!r} is a plain-Python law: it flies "
                             "one world at a time (batched worlds run compiled laws)")
    law = controller.law()
    formation = build_formation(sc)
    if not hasattr(formation, "params"):
        raise ParameterError(f"formation.mode = {sc.formation.mode!r} is a plain-Python "
                             "strategy: it flies one world at a time (batched worlds run "
                             "compiled strategies)")
    n = 1 + sc.n_followers
    t, tables, consts = flight_inputs(
        sc, mixer=Mixer(p).constants, formation=formation,
        plant=plant_constants(flown, aero=sc.aero, controller_thrust_coeff=p.thrust_coeff))
    names = tuple(["leader"] + [f"follower{i}" for i in range(1, n)])
    return _World(sc=sc, law=law, formation=formation, law_state=law.new_state(n),
                  consts=consts, tables=tables,
                  log=None, t=t, names=names, flown=flown)


@kernel(cache=False)
def _park(w, pose, qpos, qvel, weight, ctrl, qfrc, parked):
    """Hold world w still at ``pose`` (N, 7: its drones' qpos) with its weight balanced: a
    world whose flight ended takes no part in the others' physics (contacts are off), but
    its state must stay finite, as MuJoCo's checks of the shared data see every world."""
    for i in range(qpos.shape[1]):
        for j in range(7):
            qpos[w, i, j] = pose[i, j]
        for j in range(6):
            qvel[w, i, j] = 0.0
            qfrc[w, i, j] = 0.0
        for m in range(4):
            ctrl[w, i, m] = 0.0
        qfrc[w, i, 2] = weight
    parked[w] = True


@kernel(cache=False)
def fly_batch_chunk(k0, k1, k_last, model, data, nsub, qpos, qvel, update, params, state,
                    formation, formation_params, consts, tables, log, seen, ctrl, aero, qfrc,
                    weights, start, active, parked, rows, status, drone):
    """Control updates k0 .. k1 - 1 of every active world, then the physics of all at once.

    qpos (W, N, 7), qvel (W, N, 6) and qfrc (W, N, 6) are views of the one MjData (qfrc: the
    drones' free-joint rows of ``qfrc_applied``); ctrl (W, N, 4) and aero (W, N, 6) the
    worlds' thrust and held aerodynamic wrench; formation the strategy's kernel,
    formation_params its worlds' constants stacked (their states are in the tables);
    params, consts, tables, log the worlds' law
    constants, loop constants, tables and logs stacked (:func:`stack_records`; world w's
    own are :func:`world_of`), state (W, N, state_size) the laws' states; k_last (W,) the
    last row of each world; weights (W,) N, m g of a drone of each world; start (W, N, 7)
    the worlds' starting qpos; active (W,) bool; parked (W,) bool, held still at its start
    with its weight balanced (:func:`_park`: no log row is read back, so a sweep's batch
    need not keep the qpos log, :data:`quadformation.logstore.READ_BACK`); rows, status,
    drone (W,) are written when a world stops. Returns the next k.
    """
    W = qpos.shape[0]
    for k in range(k0, k1):
        flying = 0
        for w in range(W):
            if not active[w]:
                continue
            wlog = world_of(log, w)
            s, d = loop_kernel.control_step(k, qpos[w], qvel[w], update, world_of(params, w),
                                            state[w], formation,
                                            world_of(formation_params, w), world_of(consts, w),
                                            world_of(tables, w), wlog, seen, ctrl[w],
                                            aero[w])
            if s != loop_kernel.OK:
                active[w] = False
                rows[w], status[w], drone[w] = k, s, d
                _park(w, start[w], qpos, qvel, weights[w], ctrl, qfrc, parked)
            elif k == k_last[w]:
                active[w] = False
                rows[w], status[w], drone[w] = k + 1, loop_kernel.OK, -1
                _park(w, start[w], qpos, qvel, weights[w], ctrl, qfrc, parked)
            else:
                flying += 1
        if flying == 0:
            return k + 1
        for _ in range(nsub):
            for w in range(W):
                if not parked[w]:
                    joint_forces(qpos[w], ctrl[w], aero[w], world_of(consts.plant, w),
                                 qfrc[w])
            mjc.mj_step(model, data)
    return k1


def batched_scene(scenarios: list[Scenario], flown: list[QuadrotorParams]):
    """The one MuJoCo scene of batched worlds: every scenario's drones, each world's with
    its flown parameters (``flown[w]``, ``[quadrotor]`` times ``[plant]``), wrench path,
    contacts off, no visual geoms; the linear friction per world as it would be alone."""
    n = 1 + scenarios[0].n_followers
    sc0 = scenarios[0]
    per_drone = [p for p in flown for _ in range(n)]
    positions = np.vstack([sc.initial_positions for sc in scenarios])
    yaw = np.concatenate([np.full(n, np.deg2rad(sc.leader.yaw_deg)) for sc in scenarios])
    scene = build_scene(per_drone, positions, initial_yaw=yaw, timestep=sc0.sim.timestep,
                        integrator=sc0.sim.integrator, damping=sc0.sim.damping,
                        trans_friction=True,
                        render_size=(64, 64), actuation="wrench", contacts=False,
                        visual=False)
    if not all(sc.aero.trans_friction for sc in scenarios):  # per-drone damping, as alone
        for wi, sc in enumerate(scenarios):
            if not sc.aero.trans_friction:
                for a in scene.model.jnt_dofadr[wi * n:(wi + 1) * n]:
                    scene.model.dof_damping[a:a + 3] = 0.0
    return scene


def unkept_arrays(worlds_motors: list[bool], read: frozenset[str] | None) -> frozenset[str]:
    """The log arrays a batch need not keep when its consumer reads only ``read`` (None:
    every array is kept): the rest, but for those the loop reads back itself
    (:data:`quadformation.logstore.READ_BACK`, and the rotors' when a world has motors)."""
    if read is None:
        return frozenset()
    needed = logstore.READ_BACK | (logstore.MOTOR_READ_BACK if any(worlds_motors)
                                   else frozenset())
    return frozenset(logstore.LAYOUT) - needed - frozenset(read)


def simulate_batch(scenarios: list[Scenario], *, progress: bool = False,
                   buffers: LogBuffers | None = None, consume=None,
                   read: frozenset[str] | None = None) -> list:
    """Fly scenarios of one :func:`structure_key` as worlds of one MuJoCo model.

    Every scenario must be :func:`batchable` (wrench actuation, contacts off, control-rate
    aerodynamics, compiled engine); each result equals the scenario's own
    :func:`quadformation.sim.simulate` bit for bit.

    Parameters
    ----------
    buffers : the logs' memory, reused from an earlier batch (:class:`LogBuffers`); then
        ``consume`` is required, since the results' arrays live in the buffers.
    consume : ``consume(i, result)`` called with each sample's result in turn; its return
        values are returned instead of the results (e.g. a sweep's rows).
    read : the names of the log arrays (:data:`quadformation.logstore.LAYOUT`) the results
        are read for, e.g. :data:`quadformation.metrics.LOG_READ` for a sweep's rows; the
        others are not kept (:func:`unkept_arrays`: each world writes one row of them over
        and over instead of streaming a log nobody reads) and come back with no rows; a
        result without ``ref`` carries the leader's reference table instead
        (:attr:`SimResult.leader_ref`). The flight and the kept arrays are the same bits
        either way. None (default): every array is kept.

    Returns
    -------
    list : one :class:`SimResult` per scenario, in order, or what ``consume`` returned.
    """
    if buffers is not None and consume is None:
        raise ValueError("simulate_batch: buffers are reused by the next batch, so the "
                         "results must be consumed here (consume=...)")
    if not scenarios:
        return []
    keys = {structure_key(sc) for sc in scenarios}
    if len(keys) != 1:
        raise ParameterError("a batch holds samples of one structure (drones, timestep, "
                             "control rate, integrator, law); got several")
    bad = [sc.name for sc in scenarios if not batchable(sc)]
    if bad:
        raise ParameterError(f"{bad[0]}: a batched world needs sim.actuation = 'wrench', "
                             "sim.contacts = 'off', sim.aero_update = 'control' and "
                             "sim.engine = 'fast'")
    worlds = [_world(sc) for sc in scenarios]
    W, n = len(worlds), 1 + scenarios[0].n_followers
    sc0 = scenarios[0]
    scene = batched_scene([w.sc for w in worlds], [w.flown for w in worlds])
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    qpos = data.qpos.reshape(W, n, 7)
    qvel = data.qvel.reshape(W, n, 6)
    qfrc = data.qfrc_applied.reshape(W, n, 6)
    if not (np.shares_memory(qpos, data.qpos) and np.shares_memory(qfrc, data.qfrc_applied)):
        raise ParameterError("batched scene layout is not one block per drone")
    ctrl = np.zeros((W, n, 4))
    aero = np.zeros((W, n, 6))
    start = qpos.copy()  # where a world whose flight ended is held (_park)
    law = worlds[0].law
    formation = worlds[0].formation.update
    if any(w.formation.update is not formation for w in worlds):
        raise ParameterError("batched worlds fly one formation kernel: formation.mode = "
                             f"{sc0.formation.mode!r} built different kernels for the samples")
    # The worlds' records stacked field by field (one compiled kernel whatever K; world w's
    # own record is rebuilt from views in the kernel, with nothing to count or copy)
    # the measured states only where some world measures with noise (else the true-state
    # array stands in, as in a single flight's log)
    unkept = unkept_arrays([w.consts.motors_on for w in worlds], read)
    log = allocate_log(max(len(w.t) for w in worlds), n, law.log_size,
                       measured=any(w.consts.sensors_on for w in worlds), worlds=W,
                       buffers=buffers, unkept=unkept)
    for wi, w in enumerate(worlds):
        w.log = world_of(log, wi)
    params = stack_records([w.law.params for w in worlds])
    formation_params = stack_records([w.formation.params for w in worlds])
    consts = stack_records([w.consts for w in worlds])
    tables = stack_records([w.tables for w in worlds])
    law_state = np.stack([w.law_state for w in worlds])
    k_last = np.array([len(w.t) - 1 for w in worlds])
    weights = np.array([w.flown.hover_thrust for w in worlds])
    active = np.ones(W, dtype=bool)
    parked = np.zeros(W, dtype=bool)
    rows = np.zeros(W, dtype=np.int64)
    status = np.zeros(W, dtype=np.int64)
    drone = np.full(W, -1, dtype=np.int64)
    seen = np.zeros((n, NX))
    m_ptr, d_ptr = mjc.addresses(model, data)
    nsub = sc0.substeps
    wall0 = time.perf_counter()
    k, end = 0, int(k_last.max()) + 1
    problem = ""
    while k < end and active.any():
        with mjc.untimed:
            k = fly_batch_chunk(k, min(k + 250, end), k_last, m_ptr, d_ptr, nsub, qpos, qvel,
                                law.update, params, law_state, formation, formation_params,
                                consts, tables, log, seen,
                                ctrl, aero, qfrc, weights, start, active, parked, rows, status,
                                drone)
        warned = mujoco_warnings(data)
        if warned:  # MuJoCo's state is shared: no world can be trusted from here
            problem = "MuJoCo warned: " + ", ".join(warned)
            break
    wall = time.perf_counter() - wall0
    results = []
    for wi, w in enumerate(worlds):
        keep, code, who = int(rows[wi]), int(status[wi]), int(drone[wi])
        if active[wi]:  # stopped by a MuJoCo warning
            keep, code, who = k, -1, -1
        keep, state, message = outcome(w.names, w.t, keep, code, who, problem)
        res = result_of(w.sc, w.t, w, keep=keep, status=state, message=message,
                        wall=wall / W, names=w.names, unkept=unkept)
        results.append(res if consume is None else consume(wi, res))
    return results
