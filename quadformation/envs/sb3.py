"""The batched vector env as a stable-baselines3 ``VecEnv`` (optional extra ``rl``).

stable-baselines3 expects same-step autoreset: a world whose episode ends returns its next
episode's first observation at once, the final one in ``infos[w]["terminal_observation"]``,
and ``infos[w]["TimeLimit.truncated"]`` says it was cut by time (so the value of its last
state is bootstrapped). :class:`FormationSB3VecEnv` is that adapter over a
:class:`~quadformation.envs.vector.FormationVectorEnv` made with
``autoreset_mode=SAME_STEP``: K worlds in one MuJoCo model, every world's step one compiled
call for all, instead of a ``DummyVecEnv`` of K single envs::

    from stable_baselines3 import PPO
    from quadformation.envs.sb3 import FormationSB3VecEnv

    venv = FormationSB3VecEnv(16, scenario="gusty", policy_rate=25)
    PPO("MlpPolicy", venv).learn(100_000)

Seeds: ``venv.seed(s)`` before a reset gives world w the seed s + w (stable-baselines3's
convention, and the vector env's); later episodes draw theirs from each world's generator.

``agents=True`` makes each follower of each world one stable-baselines3 env (K n of them):
its own observation row, action row and reward, the agents of
:class:`~quadformation.envs.parallel.FormationParallelEnv`, so that one policy is shared by
every follower (parameter sharing) and learns from all of them.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from quadformation.envs.vector import FormationVectorEnv


class FormationSB3VecEnv(VecEnv):
    """K batched formation worlds for stable-baselines3; arguments as
    :class:`~quadformation.envs.vector.FormationVectorEnv` (but ``autoreset_mode``), and
    ``agents``: each follower an env of its own (module docstring).

    Attributes
    ----------
    venv : the vector env (``venv.world_result(w)``: a world's current episode).
    """

    def __init__(self, num_envs: int = 1, *, agents: bool = False, **kwargs):
        if "autoreset_mode" in kwargs:
            raise TypeError("FormationSB3VecEnv autoresets on the same step, as "
                            "stable-baselines3 expects; autoreset_mode is not an argument")
        self.venv = FormationVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                       **kwargs)
        self.agents = agents
        self.worlds, self.n = num_envs, self.venv.n_followers
        obs, act = self.venv.single_observation_space, self.venv.single_action_space
        if agents:  # a row of a world's spaces per agent
            obs = spaces.Box(obs.low[0], obs.high[0], obs.shape[1:], obs.dtype)
            act = spaces.Box(act.low[0], act.high[0], act.shape[1:], act.dtype)
        super().__init__(num_envs * self.n if agents else num_envs, obs, act)
        self._actions = None

    def _rows(self, a: np.ndarray) -> np.ndarray:
        """(K, n, ...) world arrays as the envs' (K n, ...) rows where ``agents``."""
        return a.reshape((self.num_envs,) + a.shape[2:]) if self.agents else a

    def reset(self):
        seed = None if self._seeds[0] is None else int(self._seeds[0])
        options = self._options if any(self._options) else None
        if self.agents and options is not None:
            options = options[::self.n]  # one per world
        obs, info = self.venv.reset(seed=seed, options=options)
        seeds = np.repeat(info["seed"], self.n) if self.agents else info["seed"]
        self.reset_infos = [{"seed": int(s)} for s in seeds]
        self._reset_seeds()
        self._reset_options()
        return self._rows(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        actions = np.asarray(self._actions)
        if self.agents:
            actions = actions.reshape((self.worlds, self.n) + actions.shape[1:])
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        if self.agents:  # each agent its own reward and its world's flags
            rewards = info["follower_rewards"].reshape(-1)
            terminated, truncated = (np.repeat(terminated, self.n),
                                     np.repeat(truncated, self.n))
        dones = terminated | truncated
        final = self._rows(info["final_obs"]) if dones.any() else None
        infos = []
        for e in range(self.num_envs):
            w, i = divmod(e, self.n) if self.agents else (e, None)
            infos.append({name: (info[name][w] if i is None else info[name][w, i])
                          for name in ("slot_error", "radius_error", "neighbour_error",
                                       "tilt")} | {"t": info["t"][w]})
        for e in np.flatnonzero(dones):
            w = e // self.n if self.agents else e
            infos[e]["terminal_observation"] = final[e]
            infos[e]["TimeLimit.truncated"] = bool(truncated[e] and not terminated[e])
            infos[e]["status"] = int(info["final_info"]["status"][w])
        return self._rows(obs), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        raise AttributeError(f"FormationSB3VecEnv: the worlds share one env; set "
                             f"{attr_name!r} on venv.venv for all of them")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
