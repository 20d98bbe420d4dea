"""Gymnasium and PettingZoo environments on the testbed (optional extra ``envs``).

Importing this package registers ``quadformation/Formation-v0``::

    import gymnasium as gym
    import quadformation.envs  # noqa: F401

    env = gym.make("quadformation/Formation-v0", scenario="gusty", action_mode="reference")
    envs = gym.make_vec("quadformation/Formation-v0", num_envs=64, scenario="x")

The core package does not need gymnasium; only this package imports it. Classes:
:class:`FormationEnv` (single world), :class:`FormationVectorEnv` (K batched worlds,
``make_vec``), :class:`FormationParallelEnv` (PettingZoo, one agent per follower);
:class:`quadformation.envs.sb3.FormationSB3VecEnv` (the batched worlds as a
stable-baselines3 ``VecEnv``; extra ``rl``, imported on its own).
"""

from __future__ import annotations

try:
    import gymnasium as _gym
except ImportError as exc:  # pragma: no cover - the extra is missing
    raise ImportError("quadformation.envs needs gymnasium: pip install 'quadformation[envs]'"
                      ) from exc

ENV_ID = "quadformation/Formation-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="quadformation.envs.single:FormationEnv",
                  vector_entry_point="quadformation.envs.vector:FormationVectorEnv")


def __getattr__(name: str):
    if name == "FormationEnv":
        from quadformation.envs.single import FormationEnv

        return FormationEnv
    if name == "FormationVectorEnv":
        from quadformation.envs.vector import FormationVectorEnv

        return FormationVectorEnv
    if name == "FormationParallelEnv":
        from quadformation.envs.parallel import FormationParallelEnv

        return FormationParallelEnv
    if name == "RewardWeights":
        from quadformation.envs.observe import RewardWeights

        return RewardWeights
    raise AttributeError(f"module 'quadformation.envs' has no attribute {name!r}")


__all__ = ["ENV_ID", "FormationEnv", "FormationParallelEnv", "FormationVectorEnv",
           "RewardWeights"]
