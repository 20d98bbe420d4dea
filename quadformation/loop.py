"""One control update of the closed loop, for every drone: the one implementation.

Per drone, in order (each piece a kernel of its own module, :mod:`quadformation.jit`):

1. true paper state from MuJoCo's free joint (:func:`frames.paper_state_of`), logged;
2. state checks (:func:`state_status`): non-finite, tilted beyond the limit, runaway, below
   the ground check's altitude;
3. what the drone measures: the true state plus the sensor-noise table's row (``[sensors]``);
4. its reference: the leader's from the precomputed table; a follower's from the states it
   has *received* of its graph neighbours (``[graph]``'s table, rebuilt here for knn and
   range graphs: :func:`formations.graph.rebuild`; link-delay table, ``[links]``, per
   edge) through the formation strategy's kernel (:mod:`quadformation.formations.base`);
5. the control law, whichever it is (:mod:`quadformation.laws.base`): commands u, which
   must be finite (else the flight ends as diverged, naming the law and the drone);
6. the mixer with reported saturation (:func:`mixer.mix_of`): commanded rotor speeds;
7. the rotors (:func:`forces.motor_speed_of`, ``[motors]``): actual rotor speeds and the
   thrusts MuJoCo applies, scaled to the plant's own b (``[plant]``);
8. the aerodynamic wrench at the current wind sample (:func:`forces.aero_wrench_of`).

A feature that is off is skipped, so its absence and its zero level fly bit-identically.
:func:`fly_chunk` runs a stretch of updates, each followed by its physics steps
(:func:`physics_steps`, MuJoCo's C ``mj_step``), in one compiled call: Python is entered
only between chunks (progress, MuJoCo's warnings, Ctrl-C). Compiled, this is the fast path;
``jit.uncompiled(fly_chunk)`` with an un-compiled law is the readable reference, the same
code.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.forces import (PlantConstants, aero_wrench_of, aero_wrenches, joint_forces,
                                  motor_speed_of)
from quadformation.formations.graph import GraphArrays, GraphParams, rebuild
from quadformation.frames import paper_state_of
from quadformation.jit import kernel
from quadformation.mixer import MixerParams, mix_of
from quadformation.mjc import mj_step

#: Status codes of :func:`control_step` (and :func:`state_status`); BADCOMMAND: a law's
#: command was not finite; GROUNDED: a drone fell below sim.min_altitude (hit the ground).
OK, NONFINITE, TILTED, RUNAWAY, BADCOMMAND, GROUNDED = 0, 1, 2, 3, 4, 5


class LoopConstants(NamedTuple):
    """Everything constant over a run that the control update needs."""

    mixer: MixerParams  #: the controller's inverse mixer
    graph: GraphParams  #: the communication graph's rule
    dt_control: float  #: s, control period (update k is at t = k dt_control)
    plant: PlantConstants  #: the plant's own constants
    max_cos_tilt: float  #: cos of sim.max_tilt_deg
    max_distance: float  #: m, sim.max_distance
    min_altitude: float  #: m, sim.min_altitude
    sensors_on: bool  #: add the sensor-noise table to the state the drones measure
    links_on: bool  #: followers see others' states through the link table
    motors_on: bool  #: rotor-speed lag between command and rotor
    motor_decay: float  #: exp(-dt_control / tau)
    motor_max_step: float  #: rad/s per control period (inf: no rate limit)


class Tables(NamedTuple):
    """Inputs precomputed ahead of the loop, one row per control update k."""

    leader_ref: np.ndarray  #: (T, 12) the leader's reference
    thrust_ff: np.ndarray  #: (T,) N, m z_ddot of the leader's reference
    sensor_error: np.ndarray  #: (T, N, 12) measured - true state ((0, N, 12) when off)
    links: np.ndarray  #: (T, N, N) int: update index of drone j's state that i uses
    wind: np.ndarray  #: (T, N, 3) m/s world-frame wind at each drone ((1, N, 3) zeros when off)
    graph: GraphArrays  #: the neighbour table (rewritten every update for knn and range)
    formation_state: np.ndarray  #: (N, state_size) the formation strategy's memory per drone


class LogArrays(NamedTuple):
    """The run's time-major log (T rows); written row k by update k. Its names are the
    :class:`~quadformation.results.SimResult` fields' (one vocabulary, :data:`logstore.LAYOUT`)."""

    state: np.ndarray  #: (T, N, 12) true paper state
    measured: np.ndarray  #: (T, N, 12) measured state (the same array as state without sensor
    #: noise)
    qpos: np.ndarray  #: (T, N, 7)
    qvel: np.ndarray  #: (T, N, 6)
    ref: np.ndarray  #: (T, N, 12)
    u: np.ndarray  #: (T, N, 4) law commands before saturation
    thrust: np.ndarray  #: (T, N, 4) N, thrust the plant's rotors make
    rotor_speed_cmd: np.ndarray  #: (T, N, 4) rad/s, mixer's rotor-speed command
    rotor_speed: np.ndarray  #: (T, N, 4) rad/s, actual rotor speed
    saturated: np.ndarray  #: (T, N, 4) bool
    law_log: np.ndarray  #: (T, N, log_size) the law's own log (PDC: mu)


@kernel
def state_status(x, max_cos_tilt, max_distance, min_altitude):
    """OK, NONFINITE, TILTED, RUNAWAY or GROUNDED for one drone's paper state x (12,)."""
    for j in range(12):
        if not math.isfinite(x[j]):
            return NONFINITE
    if math.cos(x[0]) * math.cos(x[2]) < max_cos_tilt:
        return TILTED
    if abs(x[6]) > max_distance or abs(x[8]) > max_distance or abs(x[10]) > max_distance:
        return RUNAWAY
    if x[10] < min_altitude:
        return GROUNDED
    return OK


@kernel(cache=False)
def sense_step(k, qpos, qvel, formation, formation_params, c, tab, log, seen):
    """Steps 1-4 of control update ``k`` for every drone: state (logged), checks, what each
    drone measures, its reference (``formation``, ``formation_params``: the strategy's
    kernel and constants, :class:`~quadformation.formations.base.CompiledFormation`); rows k
    of x, xm, qpos, qvel and ref written.

    Returns
    -------
    (status, drone): OK, or the first drone's failed check.
    """
    n = qpos.shape[0]
    x = log.state[k]
    status, drone = OK, -1
    for i in range(n):
        for j in range(7):
            log.qpos[k, i, j] = qpos[i, j]
        for j in range(6):
            log.qvel[k, i, j] = qvel[i, j]
        paper_state_of(qpos[i], qvel[i], x[i])
        # checked right after it is written (the compiler then reuses the rates' cos phi and
        # cos theta for the tilt check), every drone's state logged before a failure returns
        if status == OK:
            status, drone = state_status(x[i], c.max_cos_tilt, c.max_distance,
                                         c.min_altitude), i
    if status != OK:
        return status, drone
    # what the drones measure: the true states plus noise, or the true states themselves
    # (a log without noise may have no measured-state array of its own: batched worlds)
    measured = log.measured if c.sensors_on else log.state
    xm = measured[k]
    if c.sensors_on:
        for i in range(n):
            for j in range(12):
                xm[i, j] = x[i, j] + tab.sensor_error[k, i, j]
    ref = log.ref[k]
    for j in range(12):
        ref[0, j] = tab.leader_ref[k, j]
    g = tab.graph
    if c.graph.dynamic:  # who hears whom, from where the drones truly are
        rebuild(x, c.graph, g)
    t = k * c.dt_control
    for i in range(1, n):
        nbr = g.nbr[i, :g.count[i]]
        if c.links_on:  # its own state, and its neighbours' as their links delivered them
            for j in range(12):
                seen[i, j] = measured[tab.links[k, i, i], i, j]
            for q in range(nbr.shape[0]):
                s = nbr[q]
                row = tab.links[k, i, s]
                for j in range(12):
                    seen[s, j] = measured[row, s, j]
            formation(formation_params, i, t, seen, nbr, tab.formation_state[i], ref[i])
        else:
            formation(formation_params, i, t, xm, nbr, tab.formation_state[i], ref[i])
    return OK, -1


@kernel
def command_status(u):
    """OK, or BADCOMMAND when a law's command u (4,) is not finite."""
    for m in range(4):
        if not math.isfinite(u[m]):
            return BADCOMMAND
    return OK


@kernel
def actuate_step(k, i, qpos, qvel, c, tab, log, ctrl, aero):
    """Steps 6-8 of control update ``k`` for drone i, from its command ``log.u[k, i]``:
    mixer, rotors, the thrusts into ``ctrl[i]`` and the aerodynamic wrench into
    ``aero[i]``."""
    w_row = 0 if tab.wind.shape[0] == 1 else k
    thrust, speed, cmd = log.thrust[k, i], log.rotor_speed[k, i], log.rotor_speed_cmd[k, i]
    mix_of(log.u[k, i], c.mixer, thrust, cmd, log.saturated[k, i])
    if c.motors_on:
        if k == 0:
            for m in range(4):
                speed[m] = cmd[m]  # rotors spun up to the first command at t = 0
        else:
            motor_speed_of(log.rotor_speed_cmd[k - 1, i], log.rotor_speed[k - 1, i], speed,
                           c.motor_decay, c.motor_max_step)
        for m in range(4):
            s = min(max(speed[m], 0.0), c.plant.max_rotor_speed)
            speed[m] = s
            thrust[m] = c.plant.thrust_coeff * s * s
    else:
        for m in range(4):
            speed[m] = cmd[m]
            thrust[m] *= c.plant.thrust_scale
    for m in range(4):
        ctrl[i, m] = thrust[m]
    aero_wrench_of(qpos[i], qvel[i], speed, tab.wind[w_row, i], c.plant, aero[i])


@kernel(cache=False)
def control_step(k, qpos, qvel, update, law_params, law_state, formation, formation_params, c,
                 tab, log, seen, ctrl, aero):
    """Control update ``k`` of every drone; row k of every log written, outputs in place.

    Parameters
    ----------
    k : int, control update index (row of every table and log).
    qpos (N, 7), qvel (N, 6) : MuJoCo free-joint state (views into MjData).
    update, law_params, law_state : the control law (:class:`law.CompiledLaw`), its
        constants and its (N, state_size) per-drone states.
    formation, formation_params : the formation strategy's kernel and constants (its
        per-drone states are ``tab.formation_state``). The strategy's constants travel
        beside its kernel, as the law's do, never inside ``c``: a cached kernel that takes
        ``c`` (actuate_step) would otherwise record a plug-in's own types in numba's cache.
    c : LoopConstants.  tab : Tables.  log : LogArrays.
    seen : (N, 12) scratch: the states a follower has received (links on).
    ctrl : (N, 4) receives the rotor thrusts, N (a view of ``data.ctrl``, or the plant's
        buffer for the wrench path).
    aero : (N, 6) receives each drone's world-frame aerodynamic wrench, held over the
        control period (the plant's ``aero_buffer``).

    Returns
    -------
    (status, drone): OK, or the first drone's failed check (then only the state rows of
    row k are written), or BADCOMMAND for the first drone whose command is not finite.
    """
    status, drone = sense_step(k, qpos, qvel, formation, formation_params, c, tab, log, seen)
    if status != OK:
        return status, drone
    return command_step(k, qpos, qvel, update, law_params, law_state, c, tab, log, ctrl, aero)


@kernel(cache=False)
def command_step(k, qpos, qvel, update, law_params, law_state, c, tab, log, ctrl, aero):
    """Steps 5-8 of control update ``k`` for every drone, from row k's measured states and
    references: the law's commands (checked), mixer, rotors, forces.

    Returns
    -------
    (status, drone): OK, or BADCOMMAND for the first drone whose command is not finite.
    """
    xm = log.measured[k] if c.sensors_on else log.state[k]
    ref = log.ref[k]
    thrust_ff = tab.thrust_ff[k]
    for i in range(qpos.shape[0]):
        update(law_params, law_state[i], xm[i], ref[i], thrust_ff, log.u[k, i], log.law_log[k, i])
        if command_status(log.u[k, i]) != OK:
            return BADCOMMAND, i
        actuate_step(k, i, qpos, qvel, c, tab, log, ctrl, aero)
    return OK, -1


@kernel(cache=False)
def physics_steps(model, data, nsub, per_step, physics_aero, wrench, qpos, qvel, speed, wind,
                  plant, aero, ctrl, qfrc):
    """``nsub`` MuJoCo steps with the thrusts in ``ctrl`` (N, 4) held.

    Without per-step forces MuJoCo steps alone (the site motors read ``ctrl``; the held
    aerodynamic wrench sits in ``xfrc_applied``). With them, before every step:
    ``physics_aero`` recomputes the aerodynamic wrench into ``aero`` (N, 6) at the current
    state, rotor ``speed`` (N, 4) and ``wind`` (N, 3); ``wrench`` writes the rotors' wrench
    at the current attitude plus ``aero`` into ``qfrc`` (N, 6), the drones' rows of
    ``qfrc_applied`` (:func:`quadformation.forces.joint_force_of`). model, data: C
    addresses (:func:`quadformation.mjc.addresses`).
    """
    for _ in range(nsub):
        if per_step:
            if physics_aero:
                aero_wrenches(qpos, qvel, speed, wind, plant, aero)
            if wrench:
                joint_forces(qpos, ctrl, aero, plant, qfrc)
        mj_step(model, data)


@kernel(cache=False)
def host_advance(k, k_last, model, data, nsub, per_step, physics_aero, wrench, qpos, qvel,
                 formation, formation_params, c, tab, log, seen, ctrl, aero, qfrc):
    """The rest of update ``k`` after a plain-Python law wrote every command into
    ``log.u[k]`` (:mod:`quadformation.laws.host`): steps 6-8 for every drone, then, unless
    k is ``k_last``, the physics steps and steps 1-4 of update k + 1.

    Returns
    -------
    (status, drone) of update k + 1's checks (OK at ``k_last``).
    """
    for i in range(qpos.shape[0]):
        actuate_step(k, i, qpos, qvel, c, tab, log, ctrl, aero)
    if k == k_last:
        return OK, -1
    w_row = 0 if tab.wind.shape[0] == 1 else k
    physics_steps(model, data, nsub, per_step, physics_aero, wrench, qpos, qvel,
                  log.rotor_speed[k], tab.wind[w_row], c.plant, aero, ctrl, qfrc)
    return sense_step(k + 1, qpos, qvel, formation, formation_params, c, tab, log, seen)


@kernel(cache=False)
def law_advance(k, k_last, model, data, nsub, per_step, physics_aero, wrench, qpos, qvel, update,
                law_params, law_state, formation, formation_params, c, tab, log, seen, ctrl,
                aero, qfrc):
    """The rest of update ``k`` after a plain-Python formation strategy wrote the followers'
    references into ``log.ref[k]`` (:mod:`quadformation.formations.host`): steps 5-8 for
    every drone with the compiled law, then, unless k is ``k_last``, the physics steps and
    steps 1-4 of update k + 1 (whose followers' references the strategy writes next).

    Returns
    -------
    (status, drone) of update k's commands, or of update k + 1's checks.
    """
    status, drone = command_step(k, qpos, qvel, update, law_params, law_state, c, tab, log,
                                 ctrl, aero)
    if status != OK or k == k_last:
        return status, drone
    w_row = 0 if tab.wind.shape[0] == 1 else k
    physics_steps(model, data, nsub, per_step, physics_aero, wrench, qpos, qvel,
                  log.rotor_speed[k], tab.wind[w_row], c.plant, aero, ctrl, qfrc)
    return sense_step(k + 1, qpos, qvel, formation, formation_params, c, tab, log, seen)


@kernel(cache=False)
def fly_chunk(k0, k1, k_last, model, data, nsub, per_step, physics_aero, wrench, qpos, qvel,
              update, law_params, law_state, formation, formation_params, c, tab, log, seen, ctrl,
              aero, qfrc):
    """Control updates k0 .. k1 - 1, each but row ``k_last`` followed by its physics steps.

    Returns
    -------
    (k, status, drone): the first row not flown (k1, or k_last + 1 at the end) and OK, or
    the row whose state check failed, its status and the drone.
    """
    for k in range(k0, k1):
        status, drone = control_step(k, qpos, qvel, update, law_params, law_state, formation,
                                     formation_params, c, tab, log, seen, ctrl, aero)
        if status != OK:
            return k, status, drone
        if k == k_last:
            return k + 1, OK, -1
        w_row = 0 if tab.wind.shape[0] == 1 else k
        physics_steps(model, data, nsub, per_step, physics_aero, wrench, qpos, qvel,
                      log.rotor_speed[k], tab.wind[w_row], c.plant, aero, ctrl, qfrc)
    return k1, OK, -1
