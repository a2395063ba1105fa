"""A trivial numpy VecEnv for PPO tests: a 2-D point mass that must reach a target."""

from __future__ import annotations

import numpy as np

from evorew.ppo.acting import per_sim_seeds


class PointMassEnv:
    """Position p and target g in [-0.5, 0.5]^2; action v in [-1, 1]^2 moves p by 0.2 v.

    Terms: accuracy = decrease of the distance to the target this step (its episode sum is the
    initial minus the final distance), time = seconds since the start, effort = mean(v^2).
    Observation: (p, g, t / episode_steps). Fixed-length episodes of ``episode_steps``. Each
    simulation draws its episodes from its own generator (seeded by its entry of
    ``per_sim_seeds(seed, N)``), as :class:`evorew.ppo.acting.VecEnv` asks.
    """

    obs_dim, act_dim, control_dt = 5, 2, 0.1

    def __init__(self, num_envs: int, seed: int | np.ndarray = 0, episode_steps: int = 20):
        self.num_envs, self.episode_steps = num_envs, episode_steps
        self.reset(seed)

    def _new(self, idx: np.ndarray) -> None:
        """New episodes of simulations ``idx``, each drawn from its own generator."""
        for i in idx:
            self.pos[i], self.goal[i] = self._rngs[i].uniform(-0.5, 0.5, (2, 2))
        self.t[idx] = 0

    def _obs(self) -> np.ndarray:
        frac = (self.t / self.episode_steps)[:, None]
        return np.concatenate([self.pos, self.goal, frac], axis=1).astype(np.float32)

    def reset(self, seed: int | np.ndarray) -> np.ndarray:
        """Reseed each simulation (``per_sim_seeds``: an int or [N] seeds) and start anew."""
        self._rngs = [np.random.default_rng(s) for s in per_sim_seeds(seed, self.num_envs)]
        self.pos = np.zeros((self.num_envs, 2))
        self.goal = np.zeros((self.num_envs, 2))
        self.t = np.zeros(self.num_envs, np.int64)
        self._new(np.arange(self.num_envs))
        return self._obs()

    def step(self, action: np.ndarray):
        v = np.clip(np.asarray(action, np.float64), -1, 1)
        d0 = np.linalg.norm(self.pos - self.goal, axis=1)
        self.pos = self.pos + 0.2 * v
        d1 = np.linalg.norm(self.pos - self.goal, axis=1)
        self.t += 1
        terms = np.stack([d0 - d1, self.t * self.control_dt, np.mean(v**2, axis=1)], axis=1)
        done = self.t >= self.episode_steps
        info = {
            "poured_fraction": np.clip(1 - d1, 0, 1),
            "spilled_fraction": np.zeros(len(v)),
            "diverged": np.zeros(len(v), bool),
            "final_distance": d1,
        }
        self._new(np.flatnonzero(done))
        return self._obs(), terms.astype(np.float32), done, info
