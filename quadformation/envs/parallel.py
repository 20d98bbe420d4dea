"""``FormationParallelEnv``: the formation task as a PettingZoo ``ParallelEnv``, one agent
per follower (``follower_1``, ...), each with its own observation row, action and reward
(:mod:`quadformation.envs.observe`); the world and its episode are a
:class:`~quadformation.envs.single.FormationEnv`'s."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from quadformation.envs.observe import TERMS
from quadformation.envs.single import ARGS, RENDER_SIZE, FormationEnv


class FormationParallelEnv(ParallelEnv):
    """One agent per follower; arguments as :class:`FormationEnv`.

    All agents end together: a divergence check terminates every agent (each gets the
    crash penalty), ``sim.duration`` truncates every agent. ``step`` needs an action for
    every live agent.
    """

    #: an instance's adds ``render_fps``, its single env's
    metadata = {"name": "quadformation_formation_v0", "render_modes": ["rgb_array"],
                "is_parallelizable": True}

    def __init__(self, scenario="x", overrides=(), action_mode: str = "reference",
                 reward_weights=None, render_mode: str | None = None,
                 render_size=RENDER_SIZE, policy_rate=None, observation: str = "relative",
                 absolute: bool = False, **unknown):
        if unknown:
            raise TypeError(f"FormationParallelEnv: unknown argument(s) "
                            f"{', '.join(sorted(unknown))}; accepted: {', '.join(ARGS)}")
        self.env = FormationEnv(scenario, overrides, action_mode, reward_weights, render_mode,
                                render_size, policy_rate=policy_rate, observation=observation,
                                absolute=absolute)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.env.metadata["render_fps"]}
        n = self.env.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(1, n + 1)]
        self.agents = []
        single_obs, single_act = self.env.observation_space, self.env.action_space
        self._obs_spaces = {a: spaces.Box(-np.inf, np.inf, single_obs.shape[1:], np.float32)
                            for a in self.possible_agents}
        self._act_spaces = {a: spaces.Box(-1.0, 1.0, single_act.shape[1:], np.float32)
                            for a in self.possible_agents}

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return self._act_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """As :meth:`FormationEnv.reset`; every agent is live again."""
        self.agents = []  # a reset that raises leaves no episode to step
        obs, info = self.env.reset(seed=seed, options=options)
        self.metadata = {**self.metadata, "render_fps": self.env.metadata["render_fps"]}
        self.agents = list(self.possible_agents)
        return ({a: obs[i] for i, a in enumerate(self.agents)},
                {a: dict(info) for a in self.agents})

    def step(self, actions: dict):
        """Actions of every live agent (a dict by agent name) -> per-agent dicts."""
        if not self.agents:
            import gymnasium as gym

            raise gym.error.ResetNeeded(
                "FormationParallelEnv.step() with no live agent: call reset() first (the "
                "episode ended, no reset() succeeded yet, or the last one raised)")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(f"actions for agents {sorted(actions)}: expected one for each "
                             f"of {self.agents} (missing {missing}, unknown {extra})")
        a = np.stack([np.asarray(actions[name], dtype=float)
                      if np.shape(actions[name]) == self._act_spaces[name].shape
                      else self._bad(name, actions[name]) for name in self.agents])
        obs, _, term, trunc, info = self.env.step(a)
        rewards = self.env.last_rewards
        agents = self.agents
        per = {k: info[k] for k in TERMS}
        shared = {k: v for k, v in info.items() if k not in per}
        infos = {name: {**shared, **{k: float(v[i]) for k, v in per.items()}}
                 for i, name in enumerate(agents)}
        out = ({name: obs[i] for i, name in enumerate(agents)},
               {name: float(rewards[i]) for i, name in enumerate(agents)},
               {name: bool(term) for name in agents}, {name: bool(trunc) for name in agents},
               infos)
        if term or trunc:
            self.agents = []
        return out

    def _bad(self, name, action):
        raise ValueError(f"action of shape {np.shape(action)} for agent {name!r}'s space "
                         f"{self._act_spaces[name]}: expected shape "
                         f"{self._act_spaces[name].shape}")

    def result(self):
        """The episode as a SimResult (:meth:`FormationEnv.result`)."""
        return self.env.result()

    def render(self):
        """The world's frame, one for all agents (:meth:`FormationEnv.render`)."""
        return self.env.render()

    def close(self):
        self.env.close()
