"""Does w_t set the time preference? Train w_t = 1 s and w_t = 7 s (w_e at its baseline), two
seeds each, from scratch in one lockstep population, and report each policy's time to target.

Per policy: median time to target and stream over 10 deterministic evaluation episodes (seed
12345), container x target and the rubric's verdicts; then the ratio of the w_t = 7 s policies'
mean time to target to the w_t = 1 s ones' (the controlled-pour issue aims for >= 1.3).

    python benchmarks/time_preference.py [--w-t 1,7] [--seeds 0,1] [--steps N] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from evorew.behaviour.rubric import checks
from evorew.config import apply_overrides, from_dict, to_dict
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from evorew.ppo.config import POUR_BASELINE, PPOConfig
from evorew.ppo.train import train_population
from evorew.reward import RewardWeights


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--w-t", default="1,7")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--steps", type=int, default=POUR_BASELINE.total_env_steps)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--task", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1, help="physics threads (0: every CPU)")
    args = ap.parse_args()
    task = from_dict(TaskConfig, apply_overrides(to_dict(TaskConfig()), args.task))
    cfg = dataclasses.replace(POUR_BASELINE, total_env_steps=args.steps)
    cfg = from_dict(PPOConfig, apply_overrides(to_dict(cfg), args.set))
    base = RewardWeights()
    w_ts = [float(v) for v in args.w_t.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    members = [(w, s) for w in w_ts for s in seeds]
    weights = np.array([RewardWeights(base.w_a, w, base.w_e).as_array() for w, _ in members])
    print(f"task {task}\nppo {cfg}\nmembers (w_t, seed) {members}", flush=True)
    t0 = time.perf_counter()
    res = train_population(
        lambda n, s: BatchEnv(n, s, task, threads=args.threads),
        weights,
        [s for _, s in members],
        cfg,
        progress=False,
    )
    print(
        f"trained {len(members)} policies x {cfg.num_updates * cfg.batch_size} env steps in "
        f"{time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    print("  w_t | seed | median time to target s | median stream s | container x | achieved")
    by_wt: dict[float, list[float]] = {}
    for (w, s), ck in zip(members, res.checkpoints):
        rows = [checks(r) for r in evaluate(ck.policy(), 10, 12345, task, f"policy:wt{w}")]
        ttt = np.nanmedian([r["time_to_target"] for r in rows])
        stream = np.nanmedian([r["stream_s"] for r in rows])
        cx = np.median([r["container_x"] for r in rows])
        ok = sum(r["achieved"] for r in rows)
        by_wt.setdefault(w, []).append(ttt)
        print(f"{w:5.1f} | {s:4d} | {ttt:23.2f} | {stream:15.2f} | {cx:11.2f} | {ok}/10")
    lo, hi = min(by_wt), max(by_wt)
    ratio = np.nanmean(by_wt[hi]) / np.nanmean(by_wt[lo])
    print(f"time to target, w_t = {hi} s over w_t = {lo} s: {ratio:.2f} x (aim >= 1.3)")


if __name__ == "__main__":
    main()
