"""``FormationEnv``: a scenario as a Gymnasium task; the learner commands the followers.

The leader flies its path under the scenario's law; each step is one control update of the
loop's host path (:meth:`quadformation.sim._Run.chunk`): the compiled sensing of every
drone, the commands of the followers' actions (:mod:`quadformation.envs.actions`), the
compiled actuation, motors, aerodynamics and ``substeps`` MuJoCo steps. Spaces, reward
and observation layout: :mod:`quadformation.envs.observe`, ``docs/envs.md``.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quadformation import loop as loop_kernel
from quadformation.envs.actions import ACTION_DIM
from quadformation.envs.episode import (EpisodeLaw, build_commander, check_mode,
                                        check_same_structure, checked_action, episode_steps,
                                        load_episode)
from quadformation.envs.observe import Observer, RewardWeights, finite_or_zero

#: Constructor arguments of the env (unknown ones are refused with these names).
ARGS = ("scenario", "overrides", "action_mode", "reward_weights", "render_mode")


class FormationEnv(gym.Env):
    """A leader-follower formation task on one MuJoCo world.

    Parameters
    ----------
    scenario : a bundled scenario's name (``"x"``, ``"gusty"``, ...) or a TOML path.
    overrides : ``--set``-style ``"KEY=VALUE"`` strings applied to every episode.
    action_mode : ``"reference"`` (default), ``"thrust_torque"``, ``"rotor_speeds"`` or
        ``"attitude"`` (:mod:`quadformation.envs.actions`).
    reward_weights : :class:`RewardWeights` or a mapping of some of its fields.
    render_mode : None or ``"rgb_array"``.

    Spaces: actions Box(-1, 1, (n, dim), float32), one row per follower (dim 3 in
    ``reference`` mode, else 4); observations Box(-inf, inf, (n, 12 (n + 1) + 5), float32).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario="x", overrides=(), action_mode: str = "reference",
                 reward_weights=None, render_mode: str | None = None, **unknown):
        if unknown:
            raise TypeError(f"FormationEnv: unknown argument(s) {', '.join(sorted(unknown))}; "
                            f"accepted: {', '.join(ARGS)}")
        check_mode(action_mode)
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
        sc = load_episode(scenario, self.overrides, None, None)
        self.n_followers = sc.n_followers
        self.scenario = sc
        self.observer = Observer(sc.n_followers)
        self.action_space = spaces.Box(-1.0, 1.0, (sc.n_followers, ACTION_DIM[action_mode]),
                                       dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf,
                                            (sc.n_followers, self.observer.size),
                                            dtype=np.float32)
        self._run = None
        self._episodes = 0
        self._renderer = None

    # --- episode --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``seed`` is the scenario's seed (every random draw: wind,
        sensors, links); without one, the first episode keeps the scenario's own seed and
        later ones draw theirs from the env's generator. ``options`` maps dotted scenario
        keys to values for this episode only (validated as ``--set``)."""
        super().reset(seed=seed)
        if seed is None and self._episodes > 0:
            seed = int(self.np_random.integers(2**63))
        sc = load_episode(self.scenario_name, self.overrides, options, seed)
        check_same_structure(sc, self.n_followers, "reset")
        from quadformation.sim import Loop, prepare_run

        self._law = EpisodeLaw(build_commander(sc, self.action_mode))
        loop = Loop.build(sc, law=self._law)
        run, t = prepare_run(sc, loop)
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
        return self._observe(0), {"t": 0.0, "seed": sc.seed}

    def step(self, action):
        if self._run is None:
            raise gym.error.ResetNeeded("FormationEnv.step() before reset()")
        if self._done:
            raise gym.error.ResetNeeded(
                f"FormationEnv.step() after the episode ended ({self._status}); call reset()")
        a, outside = checked_action(action, self.action_space.shape, self.action_space)
        self._clipped_total += outside
        run, k, last = self._run, self._k, self._n_steps
        self._law.action, self._law.k = a, k
        wall0 = time.perf_counter()
        k_new, status, drone = run.chunk(k, k + 1, last)
        problem = ""
        if status == loop_kernel.OK:
            from quadformation.sim import mujoco_warnings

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
                self._law.k = row
                run.chunk(row, row + 1, last)
                truncated = True
                self._finish(last + 1, loop_kernel.OK, -1, "")
        self._wall += time.perf_counter() - wall0
        terms = self.observer.terms(run.log.state[row][None], self._radius, self._d)
        reward = self.observer.rewards(terms, a[None], np.array([terminated]),
                                       self.reward_weights)[0]
        self.last_rewards = reward  # (n,) per follower (the parallel env's rewards)
        info = {"t": float(self._t[row]), "clipped": outside,
                "clipped_total": self._clipped_total,
                **{name: v[0] for name, v in terms.items()}}
        if self._done:
            info.update(self._final_info())
        return (self._observe(row), float(np.mean(reward)), terminated, truncated, info)

    def _finish(self, rows: int, code: int, drone: int, problem: str) -> None:
        from quadformation.sim import outcome

        self._rows, self._status, self._message = outcome(
            self._loop.scene.names, self._t, rows, code, drone, problem)
        self._done = True

    def _final_info(self) -> dict:
        from quadformation.metrics import compute_metrics
        import dataclasses

        m = compute_metrics(self.result())
        return {"status": self._status, "message": self._message,
                "metrics": dataclasses.asdict(m)}

    def _observe(self, row: int) -> np.ndarray:
        log, c, tab = self._run.log, self._run.consts, self._run.tables
        measured = log.measured if c.sensors_on else log.state
        rows = tab.links[row][None, 1:] if c.links_on else None
        received = self.observer.received(measured[None] if rows is not None
                                          else measured[row][None], rows)
        return finite_or_zero(self.observer.observe(measured[row][None, 1:], received,
                                                    log.ref[row][None], self._radius,
                                                    self._d)[0])

    def law_action(self) -> np.ndarray:
        """The action (n, 4) with which the scenario's own law would fly the followers now
        (``thrust_torque`` and ``rotor_speeds`` modes; :meth:`Commander.law_actions`): the
        baseline a learned policy is compared with, on the same metrics."""
        if self._run is None:
            raise gym.error.ResetNeeded("FormationEnv.law_action() before reset()")
        log, c, k = self._run.log, self._run.consts, self._k
        measured = log.measured if c.sensors_on else log.state
        return self._law.commander.law_actions(measured[k], log.ref[k],
                                               float(self._run.tables.thrust_ff[k])
                                               ).astype(np.float32)

    # --- results and rendering ------------------------------------------------------
    def result(self):
        """The episode so far as the :class:`~quadformation.results.SimResult` that
        ``quadformation run`` writes (metrics, figures, ``quadformation render`` read it)."""
        if self._run is None:
            raise gym.error.ResetNeeded("FormationEnv.result() before reset()")
        from quadformation.sim import result_of

        status = self._status if self._done else "interrupted"
        message = self._message if self._done else (
            f"episode in progress at t = {self._t[self._k]:.3f} s")
        return result_of(self.scenario, self._t, self._run, keep=self._rows, status=status,
                         message=message, wall=self._wall, names=self._loop.scene.names)

    def render(self):
        """The current frame, (H, W, 3) uint8, from a free camera on the formation."""
        if self.render_mode is None:
            gym.logger.warn("FormationEnv.render() without render_mode='rgb_array'")
            return None
        if self._run is None:
            raise gym.error.ResetNeeded("FormationEnv.render() before reset()")
        import mujoco

        model, data = self._loop.plant.model, self._loop.plant.data
        if self._renderer is None or self._renderer_model is not model:
            if self._renderer is not None:
                self._renderer.close()
            height = min(480, model.vis.global_.offheight)
            width = min(640, model.vis.global_.offwidth)
            self._renderer = mujoco.Renderer(model, height=height, width=width)
            self._renderer_model = model
        cam = mujoco.MjvCamera()
        cam.lookat[:] = self._loop.plant.qpos[:, :3].mean(axis=0)
        cam.distance = 3.0 * self.scenario.formation.radius + 3.0
        cam.azimuth, cam.elevation = -90.0, -30.0
        self._renderer.update_scene(data, camera=cam)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
