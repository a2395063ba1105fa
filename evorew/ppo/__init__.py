"""JAX PPO that trains a population of policies in lockstep against one numpy VecEnv.

Modules: ``config`` (PPOConfig), ``networks`` (actor/critic MLPs, Gaussian policy), ``normalize``
(running statistics, reward scaling), ``losses`` (GAE, clipped surrogate), ``learner`` (the
jitted act and update, mapped over the population), ``acting`` (the VecEnv protocol, rollout
collection, episode bookkeeping), ``train`` (the training loop),
``checkpoint`` (saved policies), ``dmc`` (a dm_control suite VecEnv for validation; import it
from ``evorew.ppo.dmc``).
"""

from evorew.ppo.config import PPOConfig

_LAZY = {
    "Checkpoint": "evorew.ppo.checkpoint",
    "CheckpointError": "evorew.ppo.checkpoint",
    "TrainResult": "evorew.ppo.train",
    "VecEnv": "evorew.ppo.acting",
    "train_population": "evorew.ppo.train",
}


def __getattr__(name: str):
    # jax loads only when the learner is used, so configs and the CLI start fast.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'evorew.ppo' has no attribute {name!r}")


__all__ = [
    "Checkpoint",
    "CheckpointError",
    "PPOConfig",
    "TrainResult",
    "VecEnv",
    "train_population",
]
