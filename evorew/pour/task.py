"""The pouring task as a dm_env environment: one simulation of the batched environment.

:class:`PourTask` runs a one-simulation :class:`~evorew.pour.batch.BatchEnv` (loop backend, no
auto-reset), so reset, step, measurement, observation and the liquid are the code that training
and evaluation run. Its reward is the paper's formula applied to the step's terms with the
task's :class:`~evorew.reward.RewardWeights`; the discount is 1, and the episode ends at
``config.episode_steps`` control steps (a time limit: :func:`dm_env.truncation`) or when the
physics diverges (:func:`dm_env.termination`, reward 0).
"""

from __future__ import annotations

import dm_env
import mujoco
import numpy as np
from dm_env import specs

from evorew import reward as reward_lib
from evorew.pour import measure as measure_lib
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig


class PourTask(dm_env.Environment):
    """Pour ``target_fraction`` of the glass into the container on the scale.

    Observations are ``{"state": [obs_dim] float32}`` (``evorew.pour.observation``), actions
    [A] in [-1, 1] (``evorew.pour.actions``). ``seed`` seeds the episodes' initial poses: each
    :meth:`reset` draws the next episode's seed from it (None: fresh entropy).

    Attributes:
      config, weights: the task and the reward weights.
      env: the one-simulation :class:`~evorew.pour.batch.BatchEnv` it runs.
      last: the :class:`~evorew.pour.measure.Measurement` after the last reset or step.
      terms: [3] the last step's reward terms (accuracy, time, effort; zero if it diverged).
      info: the batched environment's ``info`` of the last step (arrays of length 1).
    """

    def __init__(
        self,
        config: TaskConfig | None = None,
        weights: reward_lib.RewardWeights | None = None,
        seed: int | None = None,
    ):
        self.config = config or TaskConfig()
        self.weights = weights or reward_lib.RewardWeights()
        self._seeds = np.random.default_rng(seed)
        self.env = BatchEnv(1, self._next_seed(), self.config, backend="loop", autoreset=False)
        self.terms = np.zeros(3)
        self.info: dict[str, np.ndarray] = {}
        self._needs_reset = True

    def _next_seed(self) -> int:
        return int(self._seeds.integers(2**31))

    @property
    def last(self) -> measure_lib.Measurement:
        return self.env.last

    @property
    def data(self) -> mujoco.MjData:
        """The simulation's MjData (``model`` is :attr:`env`'s ``model``), e.g. for rendering."""
        return self.env.sim.data(0)

    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        """Start an episode; ``seed`` seeds its initial pose (None: the next of the task's)."""
        obs = self.env.reset(self._next_seed() if seed is None else seed)
        self.terms, self.info = np.zeros(3), {}
        self._needs_reset = False
        return dm_env.restart({"state": obs[0]})

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        action = np.asarray(action, dtype=np.float64).reshape(1, self.env.act_dim)
        obs, terms, done, self.info = self.env.step(action)
        self.terms = terms[0]
        r = float(reward_lib.reward(*self.terms, self.weights))
        observation = {"state": obs[0]}
        if not done[0]:
            return dm_env.transition(r, observation)
        self._needs_reset = True
        if self.info["diverged"][0]:
            return dm_env.termination(r, observation)
        return dm_env.truncation(r, observation)

    def observation_spec(self) -> dict[str, specs.Array]:
        return {"state": specs.Array((self.env.obs_dim,), np.float32, name="state")}

    def action_spec(self) -> specs.BoundedArray:
        a = self.env.act_dim
        return specs.BoundedArray((a,), np.float64, -np.ones(a), np.ones(a), name="action")

    def control_timestep(self) -> float:
        """Seconds per control step."""
        return self.config.control_dt


def load(
    config: TaskConfig | None = None,
    weights: reward_lib.RewardWeights | None = None,
    seed: int | None = None,
) -> PourTask:
    """A dm_env environment of the pouring task (:class:`PourTask`)."""
    return PourTask(config, weights, seed)


__all__ = ["PourTask", "load"]
