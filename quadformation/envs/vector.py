"""``FormationVectorEnv``: K formation worlds in one MuJoCo model, stepped together.

``gymnasium.make_vec("quadformation/Formation-v0", num_envs=K, ...)`` returns it (the
registration's ``vector_entry_point``). Every world flies its scenario with
:data:`quadformation.batch.BATCH_SETTINGS` (wrench path, contacts off, explicit damping),
as a batched sweep does, so world w equals a :class:`FormationEnv` made with those
overrides, the same seed and the same actions, bit for bit. Autoreset is Gymnasium's
``AutoresetMode.NEXT_STEP``: the step after a world's episode ends resets that world (its
action is ignored) and returns its first observation with reward 0.

Seeds: ``reset(seed=s)`` gives world w the seed s + w; a list gives one per world; without
a seed, the first episode of world w has the scenario's seed + w. Later episodes of a world
draw their seed from that world's generator (seeded by its first seed), as the single env
does. Options: a dict applies to every world, a list of K dicts (or None) one per world;
autoreset episodes take those of ``episode_options(w, rng)`` (a constructor argument: a
function of the world and its generator, drawn after the episode's seed; domain
randomisation), or none. Worlds must keep the batch's structure (drones, physics and
control rates, law, ``sim.duration``); each may change any other key, ``[plant]`` and
``[quadrotor]`` included (each world's drones carry their own mass and inertia).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadformation import loop as loop_kernel
from quadformation import mjc
from quadformation.batch import (BATCH_SETTINGS, batched_scene, stack_records,
                                 structure_key, world_of)
from quadformation.disturbances import plant_params
from quadformation.errors import DivergenceError, QuadformationError
from quadformation.envs import batched
from quadformation.envs.actions import ACTION_DIM, REFERENCE_SCALE, Commander
from quadformation.envs.episode import (build_commander, check_mode, check_same_structure,
                                        checked_action, draws_undone_if_raising,
                                        episode_steps, load_episode, option_overrides)
from quadformation.envs.observe import Observer, RewardWeights, finite_or_zero, tilt_of
from quadformation.forces import plant_constants
from quadformation.layout import NX
from quadformation.mixer import Mixer

#: The ``--set`` strings every world adds to its scenario (the batched worlds' physics).
BATCH_OVERRIDES = tuple(f"{k}={v}" for k, v in BATCH_SETTINGS.items())
#: Model arrays that belong to one drone's body or DOFs (copied when a world's drones change).
_BODY_FIELDS = ("body_mass", "body_subtreemass", "body_inertia", "body_ipos", "body_iquat",
                "body_invweight0")
_DOF_FIELDS = ("dof_damping", "dof_armature", "dof_invweight0", "dof_frictionloss", "dof_M0")


#: The stacked records of the worlds and where each world's comes from; all but the tables
#: (drawn from the episode's seed) are its options' own (:class:`_Shared`).
_RECORDS = {"_params": lambda wi: wi.commander.law.params, "_consts": lambda wi: wi.consts,
            "_tables": lambda wi: wi.tables,
            "_formation_params": lambda wi: wi.shared.formation.params}
_SEEDED = ("_tables",)
#: Distinct options whose :class:`_Shared` pieces are kept.
_CACHE_SIZE = 16


def _compiled_formation(sc):
    """The scenario's formation strategy; a plain-Python one is refused (the batched
    worlds run compiled strategies)."""
    from quadformation.sim import build_formation

    formation = build_formation(sc)
    if not hasattr(formation, "params"):
        raise ValueError(f"formation.mode = {sc.formation.mode!r} is a plain-Python strategy: "
                         "the vector env's batched worlds fly compiled ones (use the "
                         "single-world FormationEnv)")
    return formation


@dataclasses.dataclass(eq=False)
class _Shared:
    """What every episode of one set of options shares (none of it depends on the seed):
    the scenario before its seed, its controller (gains), the drone MuJoCo flies and the
    loop's mixer, formation and plant constants."""

    sc: object
    controller: object
    flown: object
    mixer: object
    formation: object
    plant: object


@dataclasses.dataclass
class _WorldInputs:
    """What one world's episode reads: the same pieces a single flight builds."""

    sc: object
    commander: object
    consts: loop_kernel.LoopConstants
    tables: loop_kernel.Tables
    flown: object
    t: np.ndarray
    shared: _Shared


class FormationVectorEnv(VectorEnv):
    """K batched formation worlds; arguments as :class:`FormationEnv` plus ``num_envs``.

    ``world_result(w)`` returns world w's current episode as a SimResult.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario="x", overrides=(),
                 action_mode: str = "reference", reward_weights=None, render_mode=None,
                 episode_options=None, **unknown):
        if unknown:
            raise TypeError(f"FormationVectorEnv: unknown argument(s) "
                            f"{', '.join(sorted(unknown))}; accepted: num_envs, scenario, "
                            "overrides, action_mode, reward_weights, render_mode, "
                            "episode_options")
        if episode_options is not None and not callable(episode_options):
            raise TypeError("episode_options must be a function (world, rng) -> options "
                            "dict or None")
        self.episode_options = episode_options
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: expected a whole number >= 1")
        if render_mode is not None:
            raise ValueError("the vector env does not render (its worlds share one model "
                             "without visual geoms); render a FormationEnv")
        check_mode(action_mode)
        if isinstance(overrides, str):
            overrides = [overrides]
        self.num_envs = num_envs
        self.scenario_name = scenario
        self.overrides = list(overrides) + list(BATCH_OVERRIDES)
        self.action_mode = action_mode
        self.reward_weights = RewardWeights.of(reward_weights)
        self.render_mode = None
        sc = load_episode(scenario, self.overrides, None, None)
        build_commander(sc, action_mode)  # a law it cannot fly is refused here, not at reset
        self._base_seed = sc.seed
        self._structure = (structure_key(sc), sc.sim.duration)
        self.n_followers = n = sc.n_followers
        self.observer = Observer(n)
        self.single_action_space = spaces.Box(-1.0, 1.0, (n, ACTION_DIM[action_mode]),
                                              dtype=np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n, self.observer.size),
                                                   dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [None] * num_envs
        self._cache: dict = {}
        self._unbuilt: str | None = "no reset() yet"  # why step() needs a reset(); None: built

    # --- worlds -----------------------------------------------------------------------
    def _inputs(self, w: int, options, seed) -> _WorldInputs:
        from quadformation.sim import flight_inputs

        try:  # full precision, whatever numpy prints
            key = tuple(option_overrides(options).items())
        except ValueError as exc:  # not a mapping of TOML values
            raise ValueError(f"world {w}: {exc}") from None
        hit = self._cache.get(key)
        if hit is None:  # scenario and gains once per distinct options; seeds per episode
            where = f"world {w}"
            try:
                sc = load_episode(self.scenario_name, self.overrides, options, 0)
                check_same_structure(sc, self.n_followers, where)
                if (structure_key(sc), sc.sim.duration) != self._structure:
                    raise ValueError(f"{where}: its options change the batch's structure "
                                     "(drones, sim.timestep, control_rate, integrator, law or "
                                     "duration), which every world of one model shares")
                p = sc.quadrotor
                flown = plant_params(p, sc.plant)
                hit = _Shared(
                    sc=sc, controller=build_commander(sc, self.action_mode).controller,
                    flown=flown, mixer=Mixer(p).constants,
                    formation=_compiled_formation(sc),
                    plant=plant_constants(flown, aero=sc.aero,
                                          controller_thrust_coeff=p.thrust_coeff))
            except ValueError as exc:  # bad options (ScenarioError, ...): which world's
                if not isinstance(exc, QuadformationError) and type(exc) is not ValueError:
                    raise  # another library's error, as it was raised
                text = str(exc)  # (the structure checks name the world themselves)
                raise type(exc)(text if text.startswith(where) else f"{where}: {text}") from None
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = hit
        sc = hit.sc.replace(seed=int(seed))  # as loading it with --set seed=...
        commander = Commander(self.action_mode, sc, hit.controller)
        t, tables, consts = flight_inputs(sc, mixer=hit.mixer, formation=hit.formation,
                                          plant=hit.plant)
        return _WorldInputs(sc=sc, commander=commander, consts=consts, tables=tables,
                            flown=hit.flown, t=t, shared=hit)

    def _episode_seed(self, w: int, seed) -> int:
        if seed is not None:
            self._rngs[w], _ = seeding.np_random(int(seed))
            return int(seed)
        if self._rngs[w] is None:  # the first episode: the scenario's seed + w
            s = self._base_seed + w
            self._rngs[w], _ = seeding.np_random(s)
            return s
        return int(self._rngs[w].integers(2**63))

    def _build(self, worlds: list[_WorldInputs]) -> None:
        """A new model of every world, all at update 0 (an explicit reset)."""
        K, N = self.num_envs, 1 + self.n_followers
        scene = batched_scene([wi.sc for wi in worlds], [wi.flown for wi in worlds])
        self._model = scene.model
        self._data = mujoco.MjData(self._model)
        mujoco.mj_forward(self._model, self._data)
        self._body = scene.body_ids.reshape(K, N)
        self._dof = scene.qvel_adr.reshape(K, N)
        d = self._data
        self._qpos = d.qpos.reshape(K, N, 7)
        self._qvel = d.qvel.reshape(K, N, 6)
        self._qfrc = d.qfrc_applied.reshape(K, N, 6)
        self._qpos0 = self._qpos.copy()
        self._ctrl = np.zeros((K, N, 4))
        self._aero = np.zeros((K, N, 6))
        from quadformation.sim import FATAL_WARNINGS, allocate_log

        law = worlds[0].commander.law
        self._law = law
        self._law_commands = batched.commands_of(law.update)
        self._formation = worlds[0].shared.formation.update
        self._T = len(worlds[0].t)
        self._log = allocate_log(self._T, N, law.log_size, measured=True, worlds=K)
        self._worlds = worlds
        self._params = stack_records([wi.commander.law.params for wi in worlds])
        self._formation_params = stack_records([wi.shared.formation.params for wi in worlds])
        self._consts = stack_records([wi.consts for wi in worlds])
        self._tables = stack_records([wi.tables for wi in worlds])
        self._state = np.stack([wi.commander.law_state for wi in worlds])
        self._weights = np.array([wi.flown.hover_thrust for wi in worlds])
        self._parked = np.zeros(K, dtype=bool)
        self._k = np.zeros(K, dtype=np.int64)
        self._status = np.zeros(K, dtype=np.int64)
        self._drone = np.full(K, -1, dtype=np.int64)
        self._seen = np.zeros((N, NX))
        self._rec = np.zeros((N, NX))
        self._m, self._d = mjc.addresses(self._model, self._data)
        self._warnings = self._data.warning.number  # a view of MuJoCo's own counters
        self._fatal = np.array([int(getattr(mujoco.mjtWarning, name))
                                for name in FATAL_WARNINGS])
        self._nsub = worlds[0].sc.substeps
        self._last = episode_steps(worlds[0].sc)
        self._radius = np.array([wi.sc.formation.radius for wi in worlds])
        self._dist = np.array([wi.sc.d for wi in worlds])
        self._sensors = np.array([wi.consts.sensors_on for wi in worlds])
        self._unbuilt = None

    def _replace_world(self, w: int, wi: _WorldInputs) -> None:
        """World w starts a new episode in place (autoreset): its drones' model rows, its
        state at the scenario's start, its records, law states and log row 0."""
        old = self._worlds[w]
        same = old.shared is wi.shared  # the same options: drones, start, gains, constants
        if not same and (
                old.flown != wi.flown or old.sc.aero.trans_friction != wi.sc.aero.trans_friction
                or not np.array_equal(old.sc.initial_positions, wi.sc.initial_positions)
                or old.sc.leader.yaw_deg != wi.sc.leader.yaw_deg):
            one = batched_scene([wi.sc], [wi.flown])
            for name in _BODY_FIELDS:
                getattr(self._model, name)[self._body[w]] = getattr(one.model, name)[one.body_ids]
            for name in _DOF_FIELDS:
                dst, src = getattr(self._model, name), getattr(one.model, name)
                for a, b in zip(self._dof[w], one.qvel_adr):
                    dst[a:a + 6] = src[b:b + 6]
            qpos0 = np.empty_like(self._qpos0[w])
            for i, adr in enumerate(one.qpos_adr):
                qpos0[i] = one.model.qpos0[adr:adr + 7]
            self._qpos0[w] = qpos0
            self._weights[w] = wi.flown.hover_thrust
        self._worlds[w] = wi
        self._hold_at_start(w)
        self._qfrc[w, :, 2] = self._weights[w]  # held through this step's physics
        self._parked[w] = True
        for name, of in _RECORDS.items():
            if same and name not in _SEEDED:
                continue  # row w holds them already
            if not _write_record(getattr(self, name), w, of(wi)):  # a table grew: restack
                setattr(self, name, stack_records([of(x) for x in self._worlds]))
        self._state[w] = wi.commander.law_state
        self._k[w] = 0
        if not same:
            self._radius[w], self._dist[w] = wi.sc.formation.radius, wi.sc.d
            self._sensors[w] = wi.consts.sensors_on

    def _hold_at_start(self, w: int) -> None:
        """World w exactly at its scenario's start: the state its row 0 was sensed at."""
        self._qpos[w] = self._qpos0[w]
        self._qvel[w] = 0.0
        self._qfrc[w] = 0.0
        self._ctrl[w] = 0.0
        self._aero[w] = 0.0

    # --- the Gymnasium API --------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        """Every world starts a new episode (seeds and options: the module docstring)."""
        K = self.num_envs
        # until this reset succeeds: one that raises (bad options) leaves no worlds to step
        self._unbuilt = "the last reset() raised"
        seeds = self._per_world(seed, "seed", offset=True)
        opts = self._per_world(options, "options")
        with draws_undone_if_raising(self, self._rngs):  # a failed reset draws nothing
            if seed is not None:
                self._np_random, self._np_random_seed = seeding.np_random(
                    seeds[0] if isinstance(seeds[0], int) else None)
            worlds = [self._inputs(w, opts[w], self._episode_seed(w, seeds[w]))
                      for w in range(K)]
            self._build(worlds)
        self._done = np.zeros(K, dtype=bool)
        self._fresh = np.zeros(K, dtype=bool)
        self._clipped_total = np.zeros(K, dtype=np.int64)
        every = np.ones(K, dtype=bool)
        batched.sense_worlds(self._k, self._qpos, self._qvel, self._formation,
                             self._formation_params, self._consts, self._tables, self._log,
                             self._seen, every, self._status, self._drone)
        obs, _ = self._observe(self._k.copy())
        return obs, {"seed": np.array([wi.sc.seed for wi in self._worlds])}

    def _per_world(self, value, what: str, *, offset: bool = False) -> list:
        K = self.num_envs
        if value is None or (what == "options" and isinstance(value, dict)):
            return [value] * K
        if what == "seed" and isinstance(value, (int, np.integer)):
            return [int(value) + w for w in range(K)]
        if isinstance(value, (list, tuple, np.ndarray)) and len(value) == K:
            return [None if v is None else (int(v) if what == "seed" else v) for v in value]
        raise ValueError(f"reset({what}=...): expected None, "
                         f"{'an int' if what == 'seed' else 'a dict'} or a list of "
                         f"{K} (one per world), got {type(value).__name__}")

    def step(self, actions):
        if self._unbuilt is not None:
            from gymnasium.error import ResetNeeded

            raise ResetNeeded(f"FormationVectorEnv.step() needs a reset(): {self._unbuilt}")
        K = self.num_envs
        shape = self.action_space.shape
        a, n_outside = checked_action(actions, shape, self.action_space)
        if n_outside:
            raw = np.asarray(actions, dtype=float)
            outside = np.count_nonzero((raw < -1) | (raw > 1), axis=tuple(range(1, len(shape))))
        else:
            outside = np.zeros(K, dtype=np.intp)
        restart = self._done
        any_restart = bool(restart.any())
        if any_restart:
            # next-step autoreset: every restarting world's inputs first, so that one that
            # raises (its episode_options) leaves every world's last episode as it was
            # (a Ctrl-C in a world's new scene while replacing them leaves some replaced:
            # either way the env then needs a reset)
            starts = {}
            with draws_undone_if_raising(self, self._rngs):
                try:
                    for w in np.flatnonzero(restart):
                        seed = self._episode_seed(w, None)
                        options = (self.episode_options(int(w), self._rngs[w])
                                   if self.episode_options is not None else None)
                        starts[w] = self._inputs(w, options, seed)
                    for w, inputs in starts.items():
                        self._replace_world(w, inputs)
                        self._clipped_total[w] = 0
                except BaseException:
                    self._unbuilt = f"world {w}'s autoreset raised"
                    raise
            batched.sense_worlds(self._k, self._qpos, self._qvel, self._formation,
                                 self._formation_params, self._consts, self._tables,
                                 self._log, self._seen, restart, self._status, self._drone)
        if self._fresh.any():
            for w in np.flatnonzero(self._fresh & ~restart):  # reset last step: fly from row 0
                self._hold_at_start(w)
                self._parked[w] = False
        self._fresh = restart
        active = ~restart
        if n_outside:
            self._clipped_total[active] += outside[active]
        k_before = self._k.copy()
        terminated = self._commands(active, a)  # a command that is not finite
        if terminated.any():
            active &= ~terminated
            self._status[terminated] = loop_kernel.BADCOMMAND
        with mjc.untimed:
            batched.advance_worlds(self._k, self._m, self._d, self._nsub, self._qpos,
                                   self._qvel, self._formation, self._formation_params,
                                   self._consts, self._tables,
                                   self._log,
                                   self._seen, self._ctrl, self._aero, self._qfrc, active,
                                   self._parked, self._status, self._drone)
        if self._warnings[self._fatal].any():  # the worlds' shared state cannot be trusted
            from quadformation.sim import mujoco_warnings

            warned = mujoco_warnings(self._data)
            self._unbuilt = "MuJoCo warned in the worlds' shared model"
            raise DivergenceError("MuJoCo warned (" + ", ".join(warned) + ") in the batched "
                                  "worlds' shared model: every world must be reset()")
        terminated |= active & (self._status != loop_kernel.OK)
        truncated = active & ~terminated & (self._k == self._last)
        rows = np.where(terminated, k_before, self._k)
        # observed before the final row's commands: from the formation's references, as
        # every other row, not the ones the final action shifts (the log keeps those)
        obs, terms = self._observe(rows)
        if truncated.any():  # the final row's commands, as a run logs them (no physics)
            self._commands(truncated, a)
            batched.actuate_worlds(self._k, self._qpos, self._qvel, self._consts,
                                   self._tables, self._log, self._ctrl, self._aero, truncated)
        ended = terminated | truncated
        if ended.any():
            park_at = np.where(truncated, self._k + 1, k_before + 1)
            for w in np.flatnonzero(ended):
                batched.park_world(w, int(park_at[w]), self._qpos,
                                   self._qvel, self._log, float(self._weights[w]), self._ctrl,
                                   self._qfrc, self._parked)
        rewards = self.observer.rewards(terms, a, terminated, self.reward_weights).mean(axis=1)
        if any_restart:
            rewards[restart] = 0.0
        self._done = ended
        infos = {"t": self._t_of(rows), "clipped": outside, "clipped_total":
                 self._clipped_total.copy(), "status": self._status.copy(), **terms}
        return obs, rewards, terminated, truncated, infos

    def _t_of(self, rows):
        return self._worlds[0].t[rows]

    def _commands(self, active: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Write log.u and the law's log (and, in ``reference`` mode, the tracked
        reference) at row k[w] of every active world; returns the worlds whose command is
        not finite."""
        log, k = self._log, self._k
        bad = np.empty(self.num_envs, dtype=bool)
        if self.action_mode == "reference":
            self._law_commands(k, self._params, self._state, log, self._tables.thrust_ff,
                               self._sensors, a, REFERENCE_SCALE, active,
                               1 + self.n_followers, bad)
            return bad
        self._law_commands(k, self._params, self._state, log, self._tables.thrust_ff,
                           self._sensors, None, 0.0, active, 1, bad)
        for w in np.flatnonzero(active):
            row = k[w]
            x = (log.measured if self._sensors[w] else log.state)[w, row]
            self._worlds[w].commander.follower_commands(x, a[w], log.u[w, row, 1:])
            bad[w] = not np.isfinite(log.u[w, row]).all()
        return bad

    def _observe(self, rows: np.ndarray) -> tuple[np.ndarray, dict]:
        """The observations (K, n, obs_size) at each world's row and the reward terms
        (:meth:`Observer.terms`) of its true states there."""
        K, n, N = self.num_envs, self.n_followers, 1 + self.n_followers
        obs = np.empty((K, n, self.observer.size), dtype=np.float32)
        r_err, n_err, x = np.empty((K, n)), np.empty((K, n)), np.empty((K, N, NX))
        batched.observe_worlds(rows, self._log, self._tables.links, self._sensors,
                               self._consts.links_on, self.observer.others, self._radius,
                               self._dist, self._rec, obs, r_err, n_err, x)
        return finite_or_zero(obs), {"radius_error": r_err, "neighbour_error": n_err,
                                     "tilt": tilt_of(x)}

    def world_result(self, w: int):
        """World w's current episode as a :class:`~quadformation.results.SimResult` (its
        last one, flown so far, after a step or reset that raised)."""
        from quadformation.sim import HostLawInfo, result_of

        if getattr(self, "_worlds", None) is None:
            from gymnasium.error import ResetNeeded

            raise ResetNeeded("FormationVectorEnv.world_result() before reset()")
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or \
                not 0 <= w < self.num_envs:
            raise ValueError(f"world_result({w!r}): a world is a whole number from 0 to "
                             f"{self.num_envs - 1}")
        wi = self._worlds[w]
        run = dataclasses.make_dataclass("_W", ["log", "law", "tables", "consts"])(
            log=world_of(self._log, w), law=HostLawInfo(self._law.name, self._law.log_name,
                                                        self._law.log_size),
            tables=wi.tables, consts=wi.consts)
        done = bool(self._done[w])
        keep = int(self._k[w]) + 1
        status = "completed" if done and self._status[w] == loop_kernel.OK else (
            "diverged" if done else "interrupted")
        if done and status == "diverged":
            keep = int(self._k[w])
        return result_of(wi.sc, wi.t, run, keep=max(keep, 1), status=status, message="",
                         wall=0.0, names=tuple(["leader"] + [f"follower{i}" for i in
                                                             range(1, self.n_followers + 1)]))

    def close_extras(self, **kwargs):
        self._unbuilt = "the env was closed"


def _write_record(stacked, w: int, record) -> bool:
    """Write ``record`` into row w of its :func:`stack_records` form, zero-padded; False
    (nothing written past the check) when one of its arrays is larger than the stack's."""
    if not _fits(stacked, record):
        return False
    for name in record._fields:
        v, s = getattr(record, name), getattr(stacked, name)
        if isinstance(v, tuple) and hasattr(v, "_fields"):
            _write_record(s, w, v)
        elif isinstance(v, np.ndarray):
            s[w] = 0
            s[(w,) + tuple(slice(0, m) for m in v.shape)] = v
        else:
            s[w] = v
    return True


def _fits(stacked, record) -> bool:
    for name in record._fields:
        v, s = getattr(record, name), getattr(stacked, name)
        if isinstance(v, tuple) and hasattr(v, "_fields"):
            if not _fits(s, v):
                return False
        elif isinstance(v, np.ndarray):
            if v.ndim != s.ndim - 1 or any(m > n for m, n in zip(v.shape, s.shape[1:])):
                return False
    return True
