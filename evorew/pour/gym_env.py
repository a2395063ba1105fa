"""A Gymnasium environment of the pouring task (one simulation), registered as ``evorew/Pour-v0``.

It wraps :class:`~evorew.pour.batch.BatchEnv` with one simulation, so it shares the scene,
measurement, observation and action mapping with training. The reward is the paper's formula
with the environment's :class:`~evorew.reward.RewardWeights`; the separate terms are in ``info``.
Episodes end by truncation at the time limit.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from evorew import reward as reward_lib
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig

ENV_ID = "evorew/Pour-v0"


class PourEnv(gym.Env):
    """Gymnasium pouring environment: observation [obs_dim] float32, action [A] in [-1, 1]
    (A from the config's action mode, ``evorew.pour.actions.action_dim``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: TaskConfig | None = None,
        weights: reward_lib.RewardWeights | None = None,
        render_mode: str | None = None,
    ):
        self.config = config or TaskConfig()
        self.weights = weights or reward_lib.RewardWeights()
        self.render_mode = render_mode
        self._env = BatchEnv(1, seed=0, config=self.config, autoreset=False)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self._env.act_dim,), np.float32)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self._env.reset(int(self.np_random.integers(2**31)))
        return obs[0], {}

    def step(self, action):
        obs, terms, done, info = self._env.step(np.asarray(action, dtype=np.float64)[None])
        acc, t, eff = (float(v) for v in terms[0])
        r = float(reward_lib.reward(acc, t, eff, self.weights))
        out: dict[str, Any] = {k: float(v[0]) for k, v in info.items()}
        out.update(accuracy=acc, time=t, effort=eff)
        diverged = bool(info["diverged"][0])
        return obs[0], r, diverged, bool(done[0]) and not diverged, out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from evorew.pour.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.config)
        return self._renderer.frame_from_data(self._env.sim.data(0))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register() -> None:
    """Register ``evorew/Pour-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="evorew.pour.gym_env:PourEnv")


register()
