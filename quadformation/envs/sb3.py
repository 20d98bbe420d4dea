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
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from quadformation.envs.vector import FormationVectorEnv


class FormationSB3VecEnv(VecEnv):
    """K batched formation worlds for stable-baselines3; arguments as
    :class:`~quadformation.envs.vector.FormationVectorEnv` (but ``autoreset_mode``).

    Attributes
    ----------
    venv : the vector env (``venv.world_result(w)``: a world's current episode).
    """

    def __init__(self, num_envs: int = 1, **kwargs):
        if "autoreset_mode" in kwargs:
            raise TypeError("FormationSB3VecEnv autoresets on the same step, as "
                            "stable-baselines3 expects; autoreset_mode is not an argument")
        self.venv = FormationVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                       **kwargs)
        super().__init__(num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)
        self._actions = None

    def reset(self):
        seed = None if self._seeds[0] is None else int(self._seeds[0])
        options = self._options if any(self._options) else None
        obs, info = self.venv.reset(seed=seed, options=options)
        self.reset_infos = [{"seed": int(s)} for s in info["seed"]]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos = [{name: info[name][w] for name in ("t", "slot_error", "radius_error",
                                                  "neighbour_error", "tilt")}
                 for w in range(self.num_envs)]
        for w in np.flatnonzero(dones):
            infos[w]["terminal_observation"] = info["final_obs"][w]
            infos[w]["TimeLimit.truncated"] = bool(truncated[w] and not terminated[w])
            infos[w]["status"] = int(info["final_info"]["status"][w])
        return obs, rewards.astype(np.float32), dones, infos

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
