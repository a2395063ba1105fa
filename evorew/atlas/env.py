"""The env adapter of the atlas: each episode draws its own reward weights, and the policy and
value see them, normalised, appended to the task's observation.

:class:`ConditionedEnv` wraps any :class:`evorew.ppo.acting.VecEnv` (the batched pouring task)
and is one itself, with ``obs_dim + 2`` observations ``[obs, u_t, u_e]``
(:meth:`evorew.atlas.weights.Box.normalise`). A simulation's weights are drawn when its
episode starts (at :meth:`reset` and whenever :meth:`step` reports it done; the inner env has
reset it by then) from the adapter's generator, in simulation order. :attr:`step_weights`
records, for every step taken, the weights the step's reward terms belong to (the episode's
weights, before any redraw), so the learner can price each simulation's terms with its own
weights.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from evorew.atlas.weights import Box

#: ``draw(n) -> [n, 3]`` weights for ``n`` new episodes.
Draw = Callable[[int], np.ndarray]


class ConditionedEnv:
    """A VecEnv whose simulations run episodes under their own drawn weights (module doc)."""

    def __init__(self, env, box: Box, draw: Draw):
        self.env, self.box, self.draw = env, box, draw
        self.num_envs = int(env.num_envs)
        self.obs_dim = int(env.obs_dim) + 2
        self.act_dim = int(env.act_dim)
        self.control_dt = env.control_dt
        self.weights = np.zeros((self.num_envs, 3))
        self.step_weights: list[np.ndarray] = []

    def _redraw(self, ids: np.ndarray) -> None:
        if len(ids):
            w = np.asarray(self.draw(len(ids)), np.float64)
            if w.shape != (len(ids), 3):
                raise ValueError(f"draw({len(ids)}) returned weights of shape {w.shape}")
            self.weights[ids] = w

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        u = self.box.normalise(self.weights[:, 1], self.weights[:, 2])
        return np.concatenate([np.asarray(obs, np.float32), u], axis=1)

    def reset(self, seed) -> np.ndarray:
        """Reset every simulation (``seed``: as the inner env's) and draw its weights."""
        obs = self.env.reset(seed)
        self._redraw(np.arange(self.num_envs))
        self.step_weights = []
        return self._obs(obs)

    def step(self, action: np.ndarray):
        obs, terms, done, info = self.env.step(action)
        self.step_weights.append(self.weights.copy())
        self._redraw(np.flatnonzero(np.asarray(done, bool)))
        return self._obs(obs), terms, done, info

    def take_step_weights(self) -> np.ndarray:
        """[T, N, 3] weights of the steps since the last call (or reset), then forgets them."""
        out = np.stack(self.step_weights) if self.step_weights else np.zeros((0, self.num_envs, 3))
        self.step_weights = []
        return out
