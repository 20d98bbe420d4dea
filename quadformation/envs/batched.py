"""The host path over batched worlds: K worlds of one MuJoCo model (:mod:`quadformation.batch`)
stepped one control update at a time, the commands chosen in Python between two compiled
calls.

Per step, for the worlds ``active`` marks, with each world at its own update ``k[w]``:

1. :func:`law_worlds`: the scenario's law for the drones it flies (compiled, stacked
   law constants; :func:`quadformation.loop.control_step`'s step 5);
2. :func:`advance_worlds`: steps 6-8 of :func:`quadformation.loop.actuate_step` for every
   drone of every active world, the physics of all worlds at once (the wrench path, as
   :func:`quadformation.batch.fly_batch_chunk`: parked worlds held still), then steps 1-4
   (:func:`quadformation.loop.sense_step`) of update ``k[w] + 1``.

World w's records are :func:`quadformation.batch.world_of` views of the stacked ones, so
each kernel here is the loop's own per-world code; a world's log equals its single
flight's with :data:`quadformation.batch.BATCH_SETTINGS` bit for bit (``tests/test_envs.py``).
"""

from __future__ import annotations

from quadformation import loop as loop_kernel
from quadformation import mjc
from quadformation.batch import _park, world_of
from quadformation.forces import joint_forces
from quadformation.jit import kernel


@kernel(cache=False)
def sense_worlds(k, qpos, qvel, consts, tables, log, seen, active, status, drone):
    """Steps 1-4 of update k[w] for every active world; a failed check's status and drone
    go into status[w], drone[w] (OK: 0, -1)."""
    for w in range(qpos.shape[0]):
        if not active[w]:
            continue
        s, d = loop_kernel.sense_step(k[w], qpos[w], qvel[w], world_of(consts, w),
                                      world_of(tables, w), world_of(log, w), seen)
        status[w], drone[w] = s, d


@kernel(cache=False)
def law_worlds(k, update, params, state, xm, ref, thrust_ff, u, law_log, active, first, last):
    """The law's commands of drones first .. last - 1 of every active world at update
    k[w]: ``update(params_w, state[w, i], xm[w, i], ref[w, i], thrust_ff[w], u[w, i],
    law_log[w, i])``, xm and ref (W, N, 12) the rows it reads, u (W, N, 4) and law_log
    (W, N, L) what it writes."""
    for w in range(u.shape[0]):
        if not active[w]:
            continue
        p = world_of(params, w)
        for i in range(first, last):
            update(p, state[w, i], xm[w, i], ref[w, i], thrust_ff[w], u[w, i], law_log[w, i])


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
def advance_worlds(k, model, data, nsub, qpos, qvel, consts, tables, log, seen, ctrl, aero,
                   qfrc, active, parked, status, drone):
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
    sense_worlds(k, qpos, qvel, consts, tables, log, seen, active, status, drone)


@kernel(cache=False)
def park_world(w, k, qpos, qvel, log, weight, ctrl, qfrc, parked):
    """Hold world w still at its logged row k - 1 (:func:`quadformation.batch._park`)."""
    _park(w, k, qpos, qvel, world_of(log, w), weight, ctrl, qfrc, parked)
