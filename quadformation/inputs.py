"""What a flight reads at every control update, computed ahead of it: the control times,
the leader's reference table (cached across a sweep's samples, or streamed to disk for a long
flight), the disturbance tables drawn from the scenario seed's generators, the graph's
neighbour table, the formation strategy's fresh states, and the loop's constants
(:class:`quadformation.loop.LoopConstants`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadformation import disturbances
from quadformation import loop as loop_kernel
from quadformation.frames import NX
from quadformation.references import leader_reference_table
from quadformation.results import STREAMED_INPUTS
from quadformation.scenario import Scenario


#: The last few leader tables, by what they are computed from: a sweep's samples mostly share
#: the leader's path, and the table costs more than a batched world's gains (bounded; each
#: caller gets its own copy).
_LEADER_TABLES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _leader_table(sc: Scenario, t: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`leader_reference_table` of the scenario, computed once per distinct input."""
    key = (repr(sc.leader), len(t), dt, sc.quadrotor.gravity)
    hit = _LEADER_TABLES.get(key)
    if hit is None:  # per unit mass: m (1 z_ddot) is m z_ddot to the bit
        hit = leader_reference_table(
            sc.leader_path(), t, yaw=np.deg2rad(sc.leader.yaw_deg),
            gravity=sc.quadrotor.gravity, mass=1.0, feedforward=sc.leader.feedforward, dt=dt)
        if len(_LEADER_TABLES) >= 8:
            _LEADER_TABLES.pop(next(iter(_LEADER_TABLES)))
        _LEADER_TABLES[key] = hit
    return hit[0].copy(), sc.quadrotor.mass * hit[1]


#: Sub-folder of a streamed log that holds the time and the leader's table (not log arrays);
#: declared in :mod:`quadformation.results`, which reads the times back from it.
INPUTS = STREAMED_INPUTS
#: Control updates per piece of a streamed flight's time and leader table (about 30 MB of
#: temporaries; every entry depends on its own time only, so pieces give the same bits).
INPUT_CHUNK = 1 << 16


def _streamed_leader_table(sc: Scenario, T: int, dt: float, directory: Path
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The control times t (T,), the leader's reference (T, 12) and thrust feedforward (T,)
    of :func:`_leader_table`, computed piece by piece into memory-mapped files of
    ``directory``: a long flight holds them on disk, not in memory."""
    directory.mkdir(parents=True, exist_ok=True)

    def mapped(name: str, shape: tuple) -> np.ndarray:
        return np.lib.format.open_memmap(directory / f"{name}.npy", mode="w+", dtype=float,
                                         shape=shape).view(np.ndarray)

    t, refs, thrust_ff = (mapped("t", (T,)), mapped("leader_ref", (T, NX)),
                          mapped("thrust_ff", (T,)))
    path = sc.leader_path()
    for k0 in range(0, T, INPUT_CHUNK):
        k1 = min(k0 + INPUT_CHUNK, T)
        t[k0:k1] = np.arange(k0, k1) * dt
        refs[k0:k1], ff = leader_reference_table(
            path, t[k0:k1], yaw=np.deg2rad(sc.leader.yaw_deg), gravity=sc.quadrotor.gravity,
            mass=1.0, feedforward=sc.leader.feedforward, dt=dt)
        thrust_ff[k0:k1] = sc.quadrotor.mass * ff
    return t, refs, thrust_ff


def flight_inputs(sc: Scenario, *, mixer, formation, plant, directory: Path | None = None
                  ) -> tuple[np.ndarray, loop_kernel.Tables, loop_kernel.LoopConstants]:
    """What a flight reads at every update, computed ahead of it: the control times t (T,),
    the tables (the leader's reference and thrust feedforward; the disturbance tables drawn
    from the scenario seed's generators, one per feature; the graph's neighbour table and
    the formation strategy's fresh states) and the loop's constants, from the mixer's and
    plant's constants and the formation strategy (a
    :class:`~quadformation.formations.base.CompiledFormation`). A feature that is off gets
    no table and its switch off. With ``directory`` (a streamed flight longer than :data:`INPUT_CHUNK`
    updates) the time and the leader's table are files there, the same values."""
    from quadformation.formations.graph import graph_arrays, graph_params
    from quadformation.scenario import control_updates

    dt = 1.0 / sc.sim.control_rate
    T = control_updates(sc)  # the rows the log is sized for
    # thrust_ff goes to every drone: the followers track the leader's velocity, so they
    # share its vertical acceleration
    if directory is not None and T > INPUT_CHUNK:
        t, leader_refs, thrust_ff = _streamed_leader_table(sc, T, dt, directory)
    else:
        t = np.arange(T) * dt
        leader_refs, thrust_ff = _leader_table(sc, t, dt)
    n, T = 1 + sc.n_followers, len(t)
    from quadformation import obstacles as obs
    from quadformation import safety

    safety_consts = safety.safety_params(sc)
    rng = disturbances.feature_generators(sc.seed)
    sensors_on, links_on = sc.sensors.active, sc.links.active
    sensor_error = (disturbances.sensor_noise_table(sc.sensors, T, n, rng["sensors"])
                    if sensors_on else np.zeros((0, n, NX)))
    links = (disturbances.link_table(sc.links, T, n, rng["links"], dt=dt)
             if links_on else np.zeros((0, n, n), dtype=np.int32))
    wind = (disturbances.wind_table(sc.wind, t, n, rng["wind"]) if sc.wind.active
            else np.zeros((1, n, 3)))
    tables = loop_kernel.Tables(leader_ref=leader_refs, thrust_ff=thrust_ff,
                                sensor_error=sensor_error, links=links, wind=wind,
                                graph=graph_arrays(sc.graph, n),
                                formation_state=formation.new_state(n),
                                safety_work=safety.safety_work(n, safety_consts.mode))
    m = sc.motors

    checked = obs.collision_checked(sc)
    consts = loop_kernel.LoopConstants(
        mixer=mixer, graph=graph_params(sc.graph), dt_control=dt,
        plant=plant, max_cos_tilt=math.cos(math.radians(sc.sim.max_tilt_deg)),
        max_distance=float(sc.sim.max_distance), min_altitude=float(sc.sim.min_altitude),
        sensors_on=sensors_on, links_on=links_on,
        motors_on=m.active, motor_decay=math.exp(-dt / m.tau) if m.tau > 0 else 0.0,
        motor_max_step=m.rate_limit * dt if m.rate_limit > 0 else math.inf,
        obstacles=obs.scenario_obstacles(sc).table(),
        collide_stop=checked and sc.sim.on_collision == "stop",
        collide_radius=obs.collision_radius(sc), safety=safety_consts,
        failed_from=failure_table(sc, n))
    return t, tables, consts


def failure_table(sc: Scenario, n_drones: int) -> np.ndarray:
    """(N,) the control update from which each drone has failed (``formation.dropout``:
    the first update at or after ``dropout_time``; never for the others), or (0,) without a
    drop-out (:attr:`quadformation.loop.LoopConstants.failed_from`)."""
    f = sc.formation
    if not f.dropout:
        return np.zeros(0, dtype=np.int64)
    out = np.full(int(n_drones), np.iinfo(np.int64).max, dtype=np.int64)
    out[f.dropout] = int(math.ceil(f.dropout_time * sc.sim.control_rate - 1e-9))
    return out
