"""Side-by-side run of evorew's JAX PPO and Stable-Baselines3 PPO on the pouring task.

Both learners get the same task (:class:`~evorew.pour.config.TaskConfig`), the same reward
weights, the same hyper-parameters as far as the libraries allow and the same env-step budget
(rounded down to whole rollouts of 8 envs x 64 steps). Printed per library: env steps, wall and
CPU time (``time.process_time``: all threads of this process, less disturbed by other load),
env steps/s, the mean undiscounted return of the last N finished training episodes (the paper's
reward, summed the same way for both) and a deterministic evaluation of the final policy on the
same seeded episodes with :func:`evorew.pour.evaluate.evaluate`.

    python benchmarks/sb3_compare.py --steps 100000 --seed 0

Stable-Baselines3 (and torch) are a benchmark-only extra: ``pip install -e ".[bench]"``.

What is matched: 64-64 tanh actor and critic (orthogonal init, gains sqrt 2 / 0.01 / 1),
state-independent log-std starting at ``--init-log-std``, 8 envs x 64 steps per rollout, 4 epochs
of 4 minibatches (128), gamma / lambda / clip / value clip / vf coef / entropy coef / grad-norm
clip / Adam lr from :class:`~evorew.ppo.config.PPOConfig`, lr annealed linearly to 0, per-minibatch
advantage normalisation, running observation normalisation (clip 10) and return-based reward
scaling (clip 10, std floor ``PPOConfig.reward_std_floor``) via ``VecNormalize``.
What differs (library behaviour): SB3 bootstraps the value at the time limit (PourEnv truncates),
evorew treats it as terminal (the time fraction is observed); SB3 anneals the lr per rollout,
evorew per minibatch; SB3 updates the normalisers every step, evorew once per rollout.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import datetime
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from evorew import reward as reward_lib
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from evorew.ppo.config import POUR_BASELINE, PPOConfig
from evorew.ppo.train import train_population

INSTALL_HINT = (
    'stable-baselines3 is not installed; it is a benchmark-only extra: pip install -e ".[bench]" '
    "(torch CPU + stable-baselines3)"
)
ENVS, ROLLOUT, EPOCHS, MINIBATCHES = 8, 64, 4, 4


@dataclasses.dataclass
class Result:
    """One library's run. ``episodes``: [K, 2] (total env steps at the finish, return)."""

    library: str
    env_steps: int
    wall_s: float
    cpu_s: float
    episodes: np.ndarray
    poured: np.ndarray  # [n_eval] poured mass / target mass
    spilled: np.ndarray  # [n_eval] share of particles spilled or on the rim
    eval_return: np.ndarray  # [n_eval] undiscounted return of the deterministic policy
    note: str = ""


class ReturnRecorder:
    """A VecEnv wrapper that sums each env's paper reward and records finished episodes.

    The reward is :func:`evorew.reward.reward` of the env's terms, exactly what PourEnv returns
    to SB3 (and what SB3's Monitor sums), so both libraries' returns are computed the same way.
    """

    def __init__(self, env: BatchEnv, weights: reward_lib.RewardWeights):
        self.env, self.weights = env, weights
        self.num_envs, self.obs_dim, self.act_dim = env.num_envs, env.obs_dim, env.act_dim
        self.control_dt = env.control_dt
        self.total = 0
        self.running = np.zeros(env.num_envs)
        self.finished: list[tuple[int, float]] = []

    def reset(self, seed: int) -> np.ndarray:
        self.running[:] = 0.0
        return self.env.reset(seed)

    def step(self, action: np.ndarray):
        obs, terms, done, info = self.env.step(action)
        t = np.asarray(terms, np.float64)
        self.running += reward_lib.reward(t[:, 0], t[:, 1], t[:, 2], self.weights)
        self.total += self.num_envs
        for i in np.flatnonzero(done):
            self.finished.append((self.total, float(self.running[i])))
        self.running[np.asarray(done, bool)] = 0.0
        return obs, terms, done, info


def evorew_config(steps: int, init_log_std: float, baseline: bool = False) -> PPOConfig:
    """evorew's PPO for this comparison: defaults except E, T, epochs, minibatches, log-std;
    with ``baseline`` the settings that learn the pour (``POUR_BASELINE``: 32 x 128, lr 1e-4),
    less its asymmetric critic, which SB3's PPO does not have."""
    if baseline:
        return dataclasses.replace(
            POUR_BASELINE,
            total_env_steps=steps,
            init_log_std=init_log_std,
            privileged_critic=False,
        )
    return PPOConfig(
        envs_per_member=ENVS,
        rollout_steps=ROLLOUT,
        epochs=EPOCHS,
        minibatches=MINIBATCHES,
        init_log_std=init_log_std,
        total_env_steps=steps,
    )


def eval_policy(policy, n: int, seed: int, task: TaskConfig, weights, source: str):
    """Poured/target, spilled share (spilled + rim, as benchmarks/baseline_pour.py) and return."""
    recs = evaluate(policy, n, seed, task, source)
    poured = np.array([r.scale_mass[-1] / r.target_mass for r in recs])
    spilled = np.array([r.final_fractions["spilled"] + r.final_fractions["rim"] for r in recs])
    ret = np.array([reward_lib.reward(r.accuracy, r.time, r.effort, weights).sum() for r in recs])
    return poured, spilled, ret


def run_evorew(task, weights, cfg: PPOConfig, seed: int, n_eval: int, eval_seed: int) -> Result:
    recorder: list[ReturnRecorder] = []

    def make_env(n: int, s: int) -> ReturnRecorder:
        recorder.append(ReturnRecorder(BatchEnv(n, s, task), weights))
        return recorder[0]

    w0, c0 = time.perf_counter(), time.process_time()
    res = train_population(make_env, weights.as_array()[None], [seed], cfg, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    pol = res.checkpoints[0].policy(deterministic=True)
    poured, spilled, ret = eval_policy(pol, n_eval, eval_seed, task, weights, "policy:evorew")
    eps = np.array(recorder[0].finished, np.float64).reshape(-1, 2)
    m = res.metrics
    own = float((m["return"].fillna(0) * m["episodes"]).sum() / max(int(m["episodes"].sum()), 1))
    note = (
        f"first update incl. jit compile {m['wall_s'].iloc[0]:.1f} s; learner's own mean return "
        f"over all episodes {own:.4f} (this script's: {eps[:, 1].mean() if len(eps) else 0:.4f})"
    )
    return Result("evorew (JAX)", recorder[0].total, wall, cpu, eps, poured, spilled, ret, note)


def run_sb3(task, weights, cfg: PPOConfig, seed: int, n_eval: int, eval_seed: int) -> Result:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from evorew.pour.gym_env import PourEnv

    torch.set_num_threads(1)

    class FlooredVecNormalize(VecNormalize):
        """VecNormalize whose reward divisor is at least ``std_floor`` (evorew's floor)."""

        def __init__(self, venv, std_floor: float, **kwargs):
            super().__init__(venv, **kwargs)
            self.std_floor = std_floor

        def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
            if self.norm_reward:
                std = max(float(np.sqrt(self.ret_rms.var + self.epsilon)), self.std_floor)
                reward = np.clip(reward / std, -self.clip_reward, self.clip_reward)
            return np.asarray(reward, np.float32)

    class Returns(BaseCallback):
        """Collects Monitor's episode returns (raw rewards, below VecNormalize) in finish order."""

        def __init__(self):
            super().__init__()
            self.finished: list[tuple[int, float]] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.finished.append((self.num_timesteps, float(info["episode"]["r"])))
            return True

    w0, c0 = time.perf_counter(), time.process_time()
    venv = make_vec_env(
        PourEnv,
        n_envs=cfg.envs_per_member,
        seed=seed,
        env_kwargs={"config": task, "weights": weights},
        vec_env_cls=DummyVecEnv,
    )
    venv = FlooredVecNormalize(
        venv,
        cfg.reward_std_floor,
        norm_obs=cfg.normalize_obs,
        norm_reward=cfg.scale_rewards,
        clip_obs=cfg.obs_clip,
        clip_reward=cfg.reward_clip,
        gamma=cfg.gamma,
    )
    lr = cfg.lr
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=(lambda progress_remaining: lr * progress_remaining)
        if cfg.lr_schedule == "linear"
        else lr,
        n_steps=cfg.rollout_steps,
        batch_size=cfg.minibatch_size,
        n_epochs=cfg.epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_eps,
        clip_range_vf=cfg.clip_eps if cfg.clip_value_loss else None,
        normalize_advantage=cfg.normalize_advantages,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs={
            "net_arch": {"pi": list(cfg.actor_hidden), "vf": list(cfg.critic_hidden)},
            "activation_fn": torch.nn.Tanh,
            "log_std_init": cfg.init_log_std,
        },
        seed=seed,
        device="cpu",
        verbose=0,
    )
    cb = Returns()
    model.learn(total_timesteps=cfg.num_updates * cfg.batch_size, callback=cb)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0

    def policy(obs: np.ndarray) -> np.ndarray:
        act, _ = model.predict(venv.normalize_obs(np.asarray(obs, np.float32)), deterministic=True)
        return np.asarray(act, np.float32)

    poured, spilled, ret = eval_policy(policy, n_eval, eval_seed, task, weights, "policy:sb3")
    eps = np.array(cb.finished, np.float64).reshape(-1, 2)
    return Result("SB3 (torch)", model.num_timesteps, wall, cpu, eps, poured, spilled, ret)


def table(results: list[Result], last: int) -> str:
    """The comparison table (one row per library) as fixed-width text."""
    head = (
        f"{'library':<13} {'env steps':>9} {'wall s':>7} {'CPU s':>7} {'steps/s':>8} "
        f"{'steps/CPU s':>11} {f'return (last {last})':>19} {'eval poured':>11} "
        f"{'eval spilled':>12} {'eval return':>11}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        fin = r.episodes[-last:, 1]
        ret = f"{fin.mean():.3f} +- {fin.std():.3f}" if len(fin) else "n/a"
        lines.append(
            f"{r.library:<13} {r.env_steps:>9d} {r.wall_s:>7.1f} {r.cpu_s:>7.1f} "
            f"{r.env_steps / r.wall_s:>8.0f} {r.env_steps / r.cpu_s:>11.0f} {ret:>19} "
            f"{r.poured.mean():>11.2f} {r.spilled.mean():>12.2f} {r.eval_return.mean():>11.3f}"
        )
    return "\n".join(lines)


def details(results: list[Result], bins: int = 5) -> str:
    """Per-episode evaluation and the training return per fifth of the budget."""
    out = []
    for r in results:
        edges = np.linspace(0, r.env_steps, bins + 1)
        curve = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = r.episodes[(r.episodes[:, 0] > lo) & (r.episodes[:, 0] <= hi), 1]
            curve.append(f"{sel.mean():.2f}" if len(sel) else "-")
        out.append(
            f"{r.library}: {len(r.episodes)} training episodes; return by fifth of the budget "
            f"[{', '.join(curve)}]\n"
            + (f"  {r.note}\n" if r.note else "")
            + f"  eval poured/target {np.round(r.poured, 2).tolist()}\n"
            f"  eval spilled       {np.round(r.spilled, 2).tolist()}\n"
            f"  eval return        {np.round(r.eval_return, 3).tolist()}"
        )
    return "\n".join(out)


def versions() -> str:
    import jax

    parts = [f"python {platform.python_version()}", f"jax {jax.__version__}"]
    try:
        import stable_baselines3
        import torch

        parts += [
            f"torch {torch.__version__}",
            f"stable-baselines3 {stable_baselines3.__version__}",
        ]
    except ImportError:
        pass
    return ", ".join(parts)


def task_overrides(items: list[str]) -> dict[str, Any]:
    """``["field=value", ...]`` -> ``{field: literal value}`` for :class:`TaskConfig`."""
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            sys.exit(f"--task {item!r}: expected FIELD=VALUE with FIELD one of {sorted(fields)}")
        try:
            out[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[name] = value  # a bare string such as action_mode=torque
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per library")
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="both sides use the PPO settings that learn the pour (POUR_BASELINE)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--libs", nargs="+", default=["evorew", "sb3"], choices=["evorew", "sb3"])
    ap.add_argument("--torque-scale", type=float, default=TaskConfig().torque_scale)
    ap.add_argument("--action-mode", default="torque", choices=["torque", "joint_delta"])
    ap.add_argument("--episode-seconds", type=float, default=TaskConfig().episode_seconds)
    ap.add_argument(
        "--task",
        nargs="*",
        default=[],
        metavar="FIELD=VALUE",
        help="more TaskConfig fields, e.g. --task init_joint_noise=0.05 (Python literals)",
    )
    ap.add_argument("--init-log-std", type=float, default=-1.0, help="as baseline_pour.py")
    ap.add_argument("--last", type=int, default=40, help="finished episodes in the final return")
    ap.add_argument("--eval-episodes", type=int, default=5)
    ap.add_argument("--eval-seed", type=int, default=12345)
    args = ap.parse_args(argv)
    if "sb3" in args.libs:
        try:
            import stable_baselines3  # noqa: F401
            import torch  # noqa: F401
        except ImportError:
            sys.exit(INSTALL_HINT)
    per_rollout = evorew_config(args.steps, args.init_log_std, args.baseline).batch_size
    if args.steps < per_rollout:
        sys.exit(f"--steps must be at least one rollout ({per_rollout} env steps)")
    if args.last < 1 or args.eval_episodes < 1:
        sys.exit("--last and --eval-episodes must be >= 1")
    steps = args.steps // per_rollout * per_rollout
    task = TaskConfig(
        action_mode=args.action_mode,
        torque_scale=args.torque_scale,
        episode_seconds=args.episode_seconds,
        **task_overrides(args.task),
    )
    weights = reward_lib.RewardWeights()
    cfg = evorew_config(steps, args.init_log_std, args.baseline)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(f"{now} | {versions()}\ntask {task}\nweights {weights}\nppo {cfg}", flush=True)
    runners: dict[str, Callable[..., Result]] = {"evorew": run_evorew, "sb3": run_sb3}
    results = []
    for name in args.libs:
        print(f"training {name} for {steps} env steps ...", flush=True)
        results.append(
            runners[name](task, weights, cfg, args.seed, args.eval_episodes, args.eval_seed)
        )
    print()
    print(table(results, args.last))
    print(details(results))


if __name__ == "__main__":
    main()
