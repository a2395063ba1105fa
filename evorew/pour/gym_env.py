"""A Gymnasium environment of the pouring task (one simulation), registered as ``evorew/Pour-v0``.

It adapts the dm_env task :class:`~evorew.pour.task.PourTask` (a one-simulation
:class:`~evorew.pour.batch.BatchEnv`), so it runs the scene, liquid, measurement, observation
and action mapping of training. The reward is the paper's formula with the environment's
:class:`~evorew.reward.RewardWeights`; the separate terms are in ``info``. Episodes end by
truncation at the time limit, or terminate if the physics diverges.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from evorew import reward as reward_lib
from evorew.pour.config import TaskConfig
from evorew.pour.task import PourTask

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
        self._task = PourTask(config, weights, seed=0)
        self.config, self.weights = self._task.config, self._task.weights
        self.render_mode = render_mode
        env = self._task.env
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (env.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (env.act_dim,), np.float32)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ts = self._task.reset(int(self.np_random.integers(2**31)))
        return ts.observation["state"], {}

    def step(self, action):
        ts = self._task.step(action)
        if ts.first():  # the dm_env task started a new episode: gymnasium asks for reset()
            raise RuntimeError("the episode is over: call reset() before step()")
        out: dict[str, Any] = {k: float(v[0]) for k, v in self._task.info.items()}
        out.update(zip(("accuracy", "time", "effort"), (float(v) for v in self._task.terms)))
        diverged = ts.last() and ts.discount == 0.0
        return ts.observation["state"], ts.reward, diverged, ts.last() and not diverged, out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from evorew.pour.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.config)
        return self._renderer.frame_from_data(self._task.data)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register() -> None:
    """Register ``evorew/Pour-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="evorew.pour.gym_env:PourEnv")


register()
