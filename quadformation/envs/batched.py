"""The host path over batched worlds: K worlds of one MuJoCo model (:mod:`quadformation.batch`)
stepped one control update at a time, the commands chosen in Python between two compiled
calls.

Per step, for the worlds ``active`` marks, with each world at its own update ``k[w]``:

1. :func:`command_worlds`: the scenario's law for the drones it flies (compiled, stacked
   law constants; :func:`quadformation.loop.control_step`'s step 5), in ``reference`` mode
   on the reference the actions move, written into the log;
2. :func:`advance_worlds`: steps 6-8 of :func:`quadformation.loop.actuate_step` for every
   drone of every active world, the physics of all worlds at once (the wrench path, as
   :func:`quadformation.batch.fly_batch_chunk`: parked worlds held still), then steps 1-4
   (:func:`quadformation.loop.sense_step`) of update ``k[w] + 1``;
3. :func:`observe_worlds`: the followers' observations and formation errors at each
   world's row (:func:`quadformation.envs.observe.observation_of`,
   :func:`~quadformation.envs.observe.formation_errors_of`).

World w's records are :func:`quadformation.batch.world_of` views of the stacked ones, so
each kernel here is the loop's own per-world code; a world's log equals its single
flight's with :data:`quadformation.batch.BATCH_SETTINGS` bit for bit (``tests/test_envs.py``).
"""

from __future__ import annotations

import functools

from quadformation import loop as loop_kernel
from quadformation import mjc
from quadformation.batch import _park, world_of
from quadformation.envs.actions import shift_references
from quadformation.envs.observe import formation_errors_of, observation_of
from quadformation.forces import joint_forces
from quadformation.jit import kernel


@kernel(cache=False)
def sense_worlds(k, qpos, qvel, formation, formation_params, consts, tables, log, seen, active,
                 status, drone):
    """Steps 1-4 of update k[w] for every active world (``formation``: the strategy's
    kernel, ``formation_params`` its worlds' constants stacked); a failed check's status
    and drone go into status[w], drone[w] (OK: 0, -1)."""
    for w in range(qpos.shape[0]):
        if not active[w]:
            continue
        s, d = loop_kernel.sense_step(k[w], qpos[w], qvel[w], formation,
                                      world_of(formation_params, w), world_of(consts, w),
                                      world_of(tables, w), world_of(log, w), seen)
        status[w], drone[w] = s, d


@kernel(cache=False)
def command_worlds(k, update, params, state, log, thrust_ff, sensors, shift, scale, active,
                   last, bad):
    """The law's commands of drones 0 .. last - 1 of every active world at its update k[w]
    into rows k[w] of log.u and log.law_log (zeroed first: the other drones' commands are
    the caller's), from the drones' measured states (log.measured where sensors[w], else
    log.state) and the references log.ref, thrust_ff (W, T) the tables' feed-forward:
    ``update(params_w, state[w, i], xm, ref, thrust_ff[w, k[w]], u, law_log)``.

    ``shift`` (W, n, 3) or None: the followers' position references of world w are first
    moved in the log by ``scale * shift[w]`` (the ``reference`` mode:
    :func:`quadformation.envs.actions.shift_references`). bad[w]: a command of world w's
    drones is not finite.
    """
    for w in range(log.u.shape[0]):
        bad[w] = False
        if not active[w]:
            continue
        row = k[w]
        xm = log.measured[w, row] if sensors[w] else log.state[w, row]
        ref = log.ref[w, row]
        if shift is not None:
            shift_references(ref, shift[w], scale)
        u, law_log = log.u[w, row], log.law_log[w, row]
        u[:] = 0.0
        law_log[:] = 0.0
        p = world_of(params, w)
        for i in range(last):
            update(p, state[w, i], xm[i], ref[i], thrust_ff[w, row], u[i], law_log[i])
        for i in range(u.shape[0]):
            if loop_kernel.command_status(u[i]) != loop_kernel.OK:
                bad[w] = True


@functools.cache
def commands_of(update):
    """:func:`command_worlds` of the law kernel ``update``, bound (its arguments but
    ``update``), compiled once per law and process: numba types a kernel passed as an
    argument anew on every call (about 8 us), a bound one once."""

    @kernel(cache=False)
    def bound(k, params, state, log, thrust_ff, sensors, shift, scale, active, last, bad):
        command_worlds(k, update, params, state, log, thrust_ff, sensors, shift, scale,
                       active, last, bad)

    return bound


@kernel(cache=False)
def actuate_worlds(k, qpos, qvel, consts, tables, log, ctrl, aero, active):
    """Steps 6-8 of update k[w] for every drone of every active world, from log.u."""
    for w in range(qpos.shape[0]):
        if not active[w]:
            continue
        c, tab, wlog = world_of(consts, w), world_of(tables, w), world_of(log, w)
        for i in range(qpos.shape[1]):
            loop_kernel.actuate_step(k[w], i, qpos[w], qvel[w], c, tab, wlog, ctrl[w],
                                     aero[w])


@kernel(cache=False)
def advance_worlds(k, model, data, nsub, qpos, qvel, formation, formation_params, consts,
                   tables, log, seen, ctrl, aero, qfrc, active, parked, status, drone):
    """Actuation of update k[w] for every active world, ``nsub`` physics steps of all
    worlds (parked ones held), then the sensing of update k[w] + 1 (status, drone as
    :func:`sense_worlds`). A world that is active is not parked."""
    actuate_worlds(k, qpos, qvel, consts, tables, log, ctrl, aero, active)
    W = qpos.shape[0]
    for _ in range(nsub):
        for w in range(W):
            if not parked[w]:
                joint_forces(qpos[w], ctrl[w], aero[w], world_of(consts.plant, w), qfrc[w])
        mjc.mj_step(model, data)
    for w in range(W):
        if active[w]:
            k[w] += 1
    sense_worlds(k, qpos, qvel, formation, formation_params, consts, tables, log, seen, active,
                 status, drone)


@kernel
def observe_worlds(rows, log, links, sensors, links_on, others, radius, d, rec, obs, r_err,
                   n_err, x):
    """Every world's followers' observations obs (W, n, obs_size) float32 and formation
    errors r_err, n_err (W, n) at its row rows[w], and the true states x (W, N, 12) there.

    Follower i of world w has of drone s its measured state (log.measured where sensors[w],
    else log.state) at row links[w, rows[w], i, s] where links_on[w] (the link table's
    delayed and lost updates), else at rows[w]; rec (N, 12) is scratch for those rows.
    """
    for w in range(rows.shape[0]):
        row = rows[w]
        measured = log.measured[w] if sensors[w] else log.state[w]
        for i in range(1, rec.shape[0]):
            if links_on[w]:
                for s in range(rec.shape[0]):
                    src = links[w, row, i, s]
                    for j in range(rec.shape[1]):
                        rec[s, j] = measured[src, s, j]
                seen = rec
            else:
                seen = measured[row]
            observation_of(measured[row, i], seen, log.ref[w, row, i], radius[w], d[w],
                           others[i - 1], obs[w, i - 1])
        for i in range(x.shape[1]):
            for j in range(x.shape[2]):
                x[w, i, j] = log.state[w, row, i, j]
        formation_errors_of(x[w], radius[w], d[w], r_err[w], n_err[w])


@kernel(cache=False)
def park_world(w, k, qpos, qvel, log, weight, ctrl, qfrc, parked):
    """Hold world w still at its logged row k - 1 (:func:`quadformation.batch._park`)."""
    _park(w, log.qpos[w, k - 1 if k > 0 else 0], qpos, qvel, weight, ctrl, qfrc, parked)
