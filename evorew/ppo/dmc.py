"""A :class:`~evorew.ppo.acting.VecEnv` over N dm_control suite environments (validation tasks).

Observations are the task's observation dict flattened in spec order, plus the time fraction
``t / episode_steps`` as the last entry. Episodes have exactly ``episode_steps`` control steps
(the suite's own time limit is switched off; a task that ends itself earlier also ends the
episode). Actions in [-1, 1] are mapped linearly onto the action spec's bounds.

Reward terms are ``(task reward, 0, 0)``: accuracy is the suite reward and time and effort are 0,
so the evorew reward ``exp(-0 / w_t) * w_a * A - w_e * 0 = w_a * reward`` for any ``w_t``;
use ``w_a = 1`` and ``w_e = 0`` to train on the plain suite reward.
"""

from __future__ import annotations

import numpy as np

#: Episode length for cartpole and most suite tasks (1000 steps of 10 ms).
DEFAULT_EPISODE_STEPS = 1000


class DMCVecEnv:
    """N independent instances of ``suite.load(domain, task)`` with auto-reset.

    ``info`` holds ``poured_fraction``/``spilled_fraction`` (NaN: not a pouring task),
    ``diverged`` (False) and ``task_reward`` [N].
    """

    def __init__(
        self,
        domain: str,
        task: str,
        num_envs: int,
        seed: int | np.ndarray = 0,
        episode_steps: int = DEFAULT_EPISODE_STEPS,
    ):
        from dm_control import suite

        if num_envs < 1 or episode_steps < 1:
            raise ValueError("DMCVecEnv needs num_envs >= 1 and episode_steps >= 1")
        if (domain, task) not in suite.ALL_TASKS:
            raise ValueError(f"unknown dm_control suite task {domain}/{task}; see suite.ALL_TASKS")
        self._envs = [
            suite.load(
                domain,
                task,
                task_kwargs={"random": np.random.RandomState(s), "time_limit": float("inf")},
            )
            for s in _seeds(seed, num_envs)
        ]
        spec = self._envs[0].action_spec()
        self._lo = np.asarray(spec.minimum, np.float64)
        self._hi = np.asarray(spec.maximum, np.float64)
        self._keys = list(self._envs[0].observation_spec())
        self.num_envs = num_envs
        self.act_dim = int(np.prod(spec.shape))
        self.obs_dim = (
            sum(int(np.prod(v.shape)) for v in self._envs[0].observation_spec().values()) + 1
        )
        self.control_dt = float(self._envs[0].control_timestep())
        self.episode_steps = episode_steps
        self._t = np.zeros(num_envs, np.int64)
        self._obs = np.zeros((num_envs, self.obs_dim), np.float32)

    def _flat(self, i: int, observation: dict) -> np.ndarray:
        parts = [np.asarray(observation[k], np.float64).ravel() for k in self._keys]
        return np.concatenate([*parts, [self._t[i] / self.episode_steps]]).astype(np.float32)

    def reset(self, seed: int | np.ndarray) -> np.ndarray:
        """Reseed every env (env i with ``seed + i``, or ``seed[i]`` given [N] seeds) and start
        new episodes: [N, obs_dim]."""
        for i, (env, s) in enumerate(zip(self._envs, _seeds(seed, self.num_envs), strict=True)):
            env.task.random.seed(s)
            self._t[i] = 0
            self._obs[i] = self._flat(i, env.reset().observation)
        return self._obs.copy()

    def step(self, action: np.ndarray):
        """``action [N, act_dim]`` in [-1, 1] -> (obs, terms [N, 3], done [N], info)."""
        action = np.clip(np.asarray(action, np.float64).reshape(self.num_envs, self.act_dim), -1, 1)
        scaled = self._lo + (action + 1.0) * 0.5 * (self._hi - self._lo)
        terms = np.zeros((self.num_envs, 3), np.float32)
        done = np.zeros(self.num_envs, bool)
        for i, env in enumerate(self._envs):
            ts = env.step(scaled[i])
            self._t[i] += 1
            terms[i, 0] = ts.reward or 0.0
            done[i] = ts.last() or self._t[i] >= self.episode_steps
            if done[i]:
                self._t[i] = 0
                ts = env.reset()
            self._obs[i] = self._flat(i, ts.observation)
        nan = np.full(self.num_envs, np.nan)
        info = {
            "poured_fraction": nan,
            "spilled_fraction": nan.copy(),
            "diverged": np.zeros(self.num_envs, bool),
            "task_reward": terms[:, 0].copy(),
        }
        return self._obs.copy(), terms, done, info


def _seeds(seed: int | np.ndarray, n: int) -> list[int]:
    from evorew.ppo.acting import per_sim_seeds

    return [int(s) % 2**32 for s in per_sim_seeds(seed, n)]  # RandomState takes 32-bit seeds


def make_dmc(
    domain: str = "cartpole", task: str = "balance", episode_steps: int = DEFAULT_EPISODE_STEPS
):
    """A ``make_env(num_envs, seeds)`` factory for :func:`evorew.ppo.train.train_population`."""
    return lambda num_envs, seed: DMCVecEnv(domain, task, num_envs, seed, episode_steps)


def main(argv: list[str] | None = None) -> None:
    """Validation run: ``python -m evorew.ppo.dmc --task balance --steps 300000``."""
    import argparse
    import json

    from evorew.ppo.config import PPOConfig
    from evorew.ppo.train import train_population

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--domain", default="cartpole")
    ap.add_argument("--task", default="balance")
    ap.add_argument("--steps", type=int, default=300_000, help="env steps per member")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--envs", type=int, default=16, help="envs per member")
    ap.add_argument("--rollout", type=int, default=128)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--minibatches", type=int, default=32)
    ap.add_argument("--csv", default=None, help="write the metrics table here")
    args = ap.parse_args(argv)
    cfg = PPOConfig(
        envs_per_member=args.envs,
        rollout_steps=args.rollout,
        epochs=args.epochs,
        minibatches=args.minibatches,
        total_env_steps=args.steps,
    )
    weights = np.tile([1.0, 1.0, 0.0], (len(args.seeds), 1))
    res = train_population(make_dmc(args.domain, args.task), weights, args.seeds, cfg)
    m = res.metrics.dropna(subset=["return"])
    if args.csv:
        res.metrics.to_csv(args.csv, index=False)
    curve = m.groupby("env_steps")["return"].mean()
    for steps, ret in curve.iloc[:: max(1, len(curve) // 15)].items():
        print(f"env_steps {steps:>8d}  return {ret:8.1f}")
    last = m[m["update"] >= m["update"].max() - 4].groupby("member")["return"].mean()
    print(
        json.dumps(
            {
                "task": f"{args.domain}/{args.task}",
                "env_steps": cfg.num_updates * cfg.batch_size,
                "final_return_per_member": last.round(1).tolist(),
                "wall_s": round(res.wall_s, 1),
                "steps_per_s": round(float(res.metrics["steps_per_s"].median())),
            }
        )
    )


if __name__ == "__main__":
    main()
