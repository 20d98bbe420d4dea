"""``FormationEnv``: a scenario as a Gymnasium task; the learner commands the followers.

The leader flies its path under the scenario's law; each step flies the action over
``sim.control_rate / policy_rate`` control updates (one without ``policy_rate``) of the
loop's host path (:meth:`quadformation.sim._Run.chunk`): the compiled sensing of every
drone, the commands of the followers' actions (:mod:`quadformation.envs.actions`), the
compiled actuation, motors, aerodynamics and ``substeps`` MuJoCo steps. Spaces, reward
and observation layout: :mod:`quadformation.envs.observe`, ``docs/envs.md``.
"""

from __future__ import annotations

import dataclasses
import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quadformation import loop as loop_kernel
from quadformation.envs.actions import ACTION_DIM
from quadformation.envs.episode import (EpisodeLaw, build_commander, check_mode,
                                        check_observation, check_same_structure,
                                        checked_action, checked_render_size,
                                        draws_undone_if_raising, episode_steps,
                                        follower_observations, load_episode,
                                        observation_size, render_fps, updates_per_step)
from quadformation.envs.observe import TERMS, Observer, RewardWeights, Tasks, step_rewards

#: Constructor arguments of the env (unknown ones are refused with these names).
ARGS = ("scenario", "overrides", "action_mode", "reward_weights", "render_mode", "render_size",
        "policy_rate", "observation", "absolute")
#: (width, height) px of ``render()``'s frames by default: the videos' 1280 x 720 scaled by
#: 2/3, their layout (HUD, legend, inset map, line widths scale with the height; at 480 px
#: MuJoCo's font steps give the HUD text exactly 2/3 of its size in the videos).
RENDER_SIZE = (854, 480)


class FormationEnv(gym.Env):
    """A leader-follower formation task on one MuJoCo world.

    Parameters
    ----------
    scenario : a bundled scenario's name (``"x"``, ``"gusty"``, ...) or a TOML path.
    overrides : ``--set``-style ``"KEY=VALUE"`` strings applied to every episode.
    action_mode : ``"reference"`` (default), ``"thrust_torque"``, ``"rotor_speeds"`` or
        ``"attitude"`` (:mod:`quadformation.envs.actions`).
    reward_weights : :class:`RewardWeights` or a mapping of some of its fields.
    render_mode : None or ``"rgb_array"``: :meth:`render` returns the frame the run's video
        shows at the end of the episode so far.
    render_size : (width, height) px of those frames, even whole numbers (default
        :data:`RENDER_SIZE`).
    policy_rate : Hz, the steps per simulated second: an action is held over the
        ``sim.control_rate / policy_rate`` control updates of a step (a whole number), and
        the step's reward is their mean (:mod:`quadformation.envs.observe`); None (the
        default): one control update per step.
    observation : ``"relative"`` (default) or ``"full"`` (:mod:`quadformation.envs.observe`).
    absolute : the relative observation with the follower's absolute position and velocity.

    Spaces: actions Box(-1, 1, (n, dim), float32), one row per follower (dim 3 in
    ``reference`` mode, else 4); observations Box(-inf, inf, (n, size), float32), size
    ``14 + 3 (n - 1) + dim`` (relative; + 6 absolute) or ``12 (n + 1) + 5`` (full).
    """

    #: an instance's adds ``render_fps``: its episode's steps per second (episode.render_fps)
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, scenario="x", overrides=(), action_mode: str = "reference",
                 reward_weights=None, render_mode: str | None = None,
                 render_size=RENDER_SIZE, policy_rate=None, observation: str = "relative",
                 absolute: bool = False, **unknown):
        if unknown:
            raise TypeError(f"FormationEnv: unknown argument(s) {', '.join(sorted(unknown))}; "
                            f"accepted: {', '.join(ARGS)}")
        check_mode(action_mode)
        check_observation(observation, absolute)
        self.observation, self.absolute, self.policy_rate = observation, absolute, policy_rate
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}; accepted: None, "
                             f"{', '.join(self.metadata['render_modes'])}")
        if isinstance(overrides, str):
            overrides = [overrides]
        self.scenario_name = scenario
        self.overrides = list(overrides)
        self.action_mode = action_mode
        self.reward_weights = RewardWeights.of(reward_weights)
        self.render_mode = render_mode
        self.render_size = checked_render_size(render_size)
        sc = load_episode(scenario, self.overrides, None, None)
        build_commander(sc, action_mode)  # a law it cannot fly is refused here, not at reset
        self._updates = updates_per_step(sc, policy_rate)
        self.n_followers = n = sc.n_followers
        self.scenario = sc
        self.metadata = {**type(self).metadata, "render_fps": render_fps(sc, policy_rate)}
        self.observer = Observer(n)
        dim = ACTION_DIM[action_mode]
        self.action_space = spaces.Box(-1.0, 1.0, (n, dim), dtype=np.float32)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, (n, observation_size(observation, n, dim, absolute)),
            dtype=np.float32)
        self._run = None
        self._reset_failed = False
        self._episodes = 0
        self._renderer = None  # a rendering.FrameRenderer, made by the first render()
        self._render_scene = None  # (scene_inputs, Scene) of the last frame rendered

    # --- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``seed`` is the scenario's seed (every random draw: wind,
        sensors, links); without one, the first episode keeps the scenario's own seed and
        later ones draw theirs from the env's generator. ``options`` maps dotted scenario
        keys to values for this episode only (validated as ``--set``)."""
        # until this reset succeeds: one that raises (bad options, a negative seed) leaves
        # no episode to step
        self._run, self._reset_failed = None, True
        from quadformation.sim import Loop, prepare_run

        with draws_undone_if_raising(self):  # and draws nothing from the env's generator
            super().reset(seed=seed)
            if seed is None and self._episodes > 0:
                seed = int(self.np_random.integers(2**63))
            sc = load_episode(self.scenario_name, self.overrides, options, seed)
            check_same_structure(sc, self.n_followers, "reset")
            updates = updates_per_step(sc, self.policy_rate)
            law = EpisodeLaw(build_commander(sc, self.action_mode))
            loop = Loop.build(sc, law=law)
            run, t = prepare_run(sc, loop)
        self._law = law
        self._updates = updates
        self._task = Tasks.of([sc])
        self._last_action = np.zeros(self.action_space.shape)
        self._terms = {name: np.zeros((1, self.n_followers)) for name in TERMS}
        self._acc = np.zeros((1, self.n_followers))
        # options may set the control rate
        self.metadata = {**self.metadata, "render_fps": render_fps(sc, self.policy_rate)}
        self._law.ref_log = run.log.ref
        self.scenario, self._loop, self._run, self._t = sc, loop, run, t
        self._n_steps = episode_steps(sc)
        self._k, self._rows, self._status, self._message = 0, 1, "flying", ""
        self._done = False
        self._clipped_total = 0
        self._episodes += 1
        self._wall = 0.0
        self._radius = np.array([sc.formation.radius])
        self._d = np.array([sc.d])
        status, drone = run.sense_row(0)
        if status != loop_kernel.OK:  # the scenario starts beyond a divergence check
            self._finish(1, status, drone, "")
        self._reset_failed = False
        return self._observe(0), {"t": 0.0, "seed": sc.seed}

    def _check_started(self, what: str) -> None:
        """ResetNeeded before the first reset() that succeeded, or after one that raised."""
        if self._run is None:
            after = (" (the last reset() raised, and the episode before it is gone: call "
                     "reset() again)" if self._reset_failed else "")
            raise gym.error.ResetNeeded(f"{type(self).__name__}.{what}() before reset(){after}")

    def step(self, action):
        """Fly the action over the step's control updates (``policy_rate``); the reward is
        their mean (:mod:`quadformation.envs.observe`), the observation the last one's."""
        self._check_started("step")
        if self._done:
            raise gym.error.ResetNeeded(
                f"FormationEnv.step() after the episode ended ({self._status}); call reset()")
        a, outside = checked_action(action, self.action_space.shape, self.action_space)
        self._clipped_total += outside
        self._law.action = a
        acc, one = self._acc, np.ones(1, dtype=bool)
        acc[:] = 0.0
        obs, updates, terminated, truncated = None, 0, False, False
        wall0 = time.perf_counter()
        while True:
            row, terminated, truncated, obs = self._update()
            updates += 1
            terms = self.observer.task_terms(self._run.log.state[row][None], self._task,
                                             self._radius, self._d, out=self._terms)
            self.observer.accumulate(terms, a[None], one, self.reward_weights, acc)
            if terminated or truncated or updates == self._updates:
                break
        self._wall += time.perf_counter() - wall0
        self._last_action = a
        reward = step_rewards(acc, np.array([updates]), np.array([terminated]),
                              self.reward_weights)[0]
        self.last_rewards = reward  # (n,) per follower (the parallel env's rewards)
        info = {"t": float(self._t[row]), "clipped": outside,
                "clipped_total": self._clipped_total,
                **{name: v[0].copy() for name, v in terms.items()}}
        if self._done:
            info.update(self._final_info())
        if obs is None:
            obs = self._observe(row)
        return (obs, float(np.mean(reward)), terminated, truncated, info)

    def _update(self):
        """One control update of the current action: (row of the true states it ends at,
        terminated, truncated, the observation at truncation or None)."""
        run, k, last = self._run, self._k, self._n_steps
        obs = None
        self._law.k = k
        k_new, status, drone = run.chunk(k, k + 1, last)
        problem = ""
        if status == loop_kernel.OK:
            from quadformation.outcomes import mujoco_warnings

            warned = mujoco_warnings(self._loop.plant.data)
            if warned:
                status, problem = -1, "MuJoCo warned: " + ", ".join(warned)
        terminated = status != loop_kernel.OK
        truncated = False
        if terminated:
            row = k
            self._finish(k_new, status, drone, problem or run.problem)
        else:
            row = self._k = k + 1
            self._rows = row + 1
            if row == last:  # the final row's commands, as a run logs them (no physics)
                # observed first: from the formation's references, as every other row, not
                # the ones the final action shifts (which the log keeps, as flown)
                self._last_action = self._law.action
                obs = self._observe(row)
                self._law.k = row
                run.chunk(row, row + 1, last)
                truncated = True
                self._finish(last + 1, loop_kernel.OK, -1, "")
        return row, terminated, truncated, obs

    def _finish(self, rows: int, code: int, drone: int, problem: str) -> None:
        from quadformation.outcomes import outcome

        self._rows, self._status, self._message = outcome(
            self._loop.scene.names, self._t, rows, code, drone, problem)
        self._done = True

    def _final_info(self) -> dict:
        from quadformation.metrics import WALL_CLOCK, compute_metrics

        m = dataclasses.asdict(compute_metrics(self.result()))
        # without the wall-clock fields: two episodes of one seed give equal infos
        return {"status": self._status, "message": self._message,
                "metrics": {k: v for k, v in m.items() if k not in WALL_CLOCK}}

    def _observe(self, row: int) -> np.ndarray:
        log, c = self._run.log, self._run.consts
        return follower_observations(self.observer,
                                     log.measured if c.sensors_on else log.state,
                                     self._run.tables.links if c.links_on else None, row,
                                     log.ref[row], self._radius, self._d, self.observation,
                                     self._task, self._last_action, self.absolute)

    def law_action(self) -> np.ndarray:
        """The action (n, 4) with which the scenario's own law would fly the followers now
        (``thrust_torque`` and ``rotor_speeds`` modes; :meth:`Commander.law_actions`): the
        baseline a learned policy is compared with, on the same metrics."""
        self._check_started("law_action")
        log, c, k = self._run.log, self._run.consts, self._k
        measured = log.measured if c.sensors_on else log.state
        return self._law.commander.law_actions(measured[k], log.ref[k],
                                               float(self._run.tables.thrust_ff[k])
                                               ).astype(np.float32)

    # --- results and rendering ------------------------------------------------------
    def result(self):
        """The episode so far as the :class:`~quadformation.results.SimResult` that
        ``quadformation run`` writes (metrics, figures, ``quadformation render`` read it)."""
        self._check_started("result")
        from quadformation.sim import result_of

        status = self._status if self._done else "interrupted"
        message = self._message if self._done else (
            f"episode in progress at t = {self._t[self._k]:.3f} s")
        return result_of(self.scenario, self._t, self._run, keep=self._rows, status=status,
                         message=message, wall=self._wall, names=self._loop.scene.names)

    def render(self):
        """The frame the run's video shows at the end of the episode so far, (height, width,
        3) uint8 with (width, height) = ``render_size``: the video renderer's own frame
        (:class:`quadformation.rendering.FrameRenderer`) of :meth:`result` with the
        scenario's ``[video]`` options at that size -- its camera, HUD (time, status, wind),
        legend, inset map and trails up to now. While the episode runs its status reads
        ``flying``; the video's frames are at ``video.fps``, so the frame changes at that
        rate, not at every step."""
        if self.render_mode is None:
            gym.logger.warn("FormationEnv.render() without render_mode='rgb_array'")
            return None
        self._check_started("render")
        from quadformation.rendering import (FrameRenderer, render_scene, saved_run_of,
                                             scene_inputs)
        from quadformation.rendering.annotation import FLYING

        res = self.result()
        if not self._done:  # under way: as a killed run's streamed log, flying to its end
            res = dataclasses.replace(res, status=FLYING, message="")
        key = scene_inputs(self.scenario, self.render_size)
        if self._render_scene is None or self._render_scene[0] != key:
            self._render_scene = (key, render_scene(self.scenario, self.render_size))
        run = saved_run_of(res, scene=self._render_scene[1])
        if self._renderer is None:
            self._renderer = FrameRenderer()
        return self._renderer.frame(run.scene, run.times, run.qpos,
                                    options=self.render_options(), annotation=run.annotation)

    def render_options(self):
        """The :class:`~quadformation.config.video.VideoOptions` of :meth:`render`: the
        episode's ``[video]`` section at ``render_size``."""
        width, height = self.render_size
        return dataclasses.replace(self.scenario.video, width=width, height=height)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
