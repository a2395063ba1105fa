"""Throughput of the batched pouring environment, side by side for particle counts, backends and
sleeping (MuJoCo's per-tree sleep of the particles not in flight, ``BatchEnv(sleep=...)``).

Every simulation runs a full default episode of a noisy pour (glass-pose actions: tilt to
~1.7 rad for 3 s, then back, plus action noise), so the stream's released particles are in
contact for most of it. Prints, per particle count and backend: control steps/s, simulated
seconds per CPU second, and the share of the step that is not MuJoCo (the env's Python: the
liquid model, IK, measurement, observation), from the same episode's raw ``mj_step`` time.
Rates use process CPU time, which other processes disturb less than wall time.

``--policy CHECKPOINT`` drives the episodes with a trained policy's mean actions instead (e.g.
the shipped baseline, a pour to the target that leaves the rest of the liquid in the glass, as
training's episodes do); the policy's own time is not counted. ``--repeat`` runs the table
again, to see the machine's noise.

    python benchmarks/env_throughput.py [--envs 32] [--particles 24 48] [--policy CKPT]
        [--repeat 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import numpy as np

from evorew.pour import actions
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig


def pour_actions(cfg: TaskConfig, n: int, seed: int = 0) -> np.ndarray:
    """[T, N, A] a noisy pour: tilt to ~1.7 rad for 3 s, then back upright."""
    rng = np.random.default_rng(seed)
    lo, hi = actions.pose_limits(cfg)
    t = (np.arange(cfg.episode_steps) + 1) * cfg.control_dt
    tilt = np.where(t < 3.0, 1.7, 0.0)
    a = rng.normal(0.0, 0.2, (cfg.episode_steps, n, actions.action_dim(cfg)))
    pose = np.zeros((len(tilt), 6))
    pose[:, 3] = tilt
    a[..., 3] += actions.action_from_pose(pose, cfg)[:, 3][:, None]
    return np.clip(a, -1, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument(
        "--particles", type=int, nargs="+", default=[TaskConfig().n_particles], help="counts"
    )
    ap.add_argument("--policy", default=None, help="a checkpoint whose mean actions drive it")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    policy = None
    if args.policy is not None:
        from evorew.ppo.checkpoint import Checkpoint

        policy = Checkpoint.load(args.policy).policy()
    what = f"the policy {args.policy}" if policy else "a noisy pour"
    print(f"{args.envs} envs, one {TaskConfig().episode_seconds:.0f} s episode each, {what}")
    print("particles | backend | sleep | ctrl steps/s | sim s / CPU s | not MuJoCo")
    variants = (("batch", True), ("batch", False), ("loop", True), ("loop", False))
    for _, n_particles, (backend, sleep) in itertools.product(
        range(args.repeat), args.particles, variants
    ):
        cfg = dataclasses.replace(TaskConfig(), n_particles=n_particles)
        acts = pour_actions(cfg, args.envs)
        env = BatchEnv(args.envs, seed=0, config=cfg, backend=backend, autoreset=False, sleep=sleep)
        step = env.sim.step
        mj = [0.0]

        def timed_step(nstep, step=step, mj=mj):
            c0 = time.process_time()
            out = step(nstep)
            mj[0] += time.process_time() - c0
            return out

        env.sim.step = timed_step
        obs, cpu = env.reset(0), 0.0
        for a in acts:
            if policy is not None:
                a = policy(obs)
            c0 = time.process_time()
            obs = env.step(a)[0]
            cpu += time.process_time() - c0
        n = args.envs * cfg.episode_steps
        print(
            f"{n_particles:9d} | {backend:7s} | {'on' if sleep else 'off':5s} | "
            f"{n / cpu:12.0f} | "
            f"{n * cfg.control_dt / cpu:13.1f} | {1 - mj[0] / cpu:10.0%}",
            flush=True,
        )


if __name__ == "__main__":
    main()
