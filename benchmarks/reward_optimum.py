"""What pace does the paper's reward prefer? The return-optimal pour among scripted ones.

PPO can only find what the reward pays for. This benchmark scores a family of scripted pours
(the zoo's base pour: tilt towards the container at a steady rate ``omega``, turn back once
``stop`` of the target has left the glass; joint servos, no rate limit) under the paper's reward
``R = exp(-t / w_t) w_a A - w_e E`` for each weight pair of the 5 x 5 grid, and prints which
pour each pair's return prefers and how fast it is.

If the reward traded speed against effort or accuracy, the preferred pour would slow down as
w_t grows. On this task it does not: fast pours are as accurate as slow ones and cost
almost the same effort, so every weight pair prefers about the fastest pour. w_t then
decides whether a pour is worth learning, not its pace (BENCHMARKS.md, "Does w_t set the time
preference?"). ``--effort-scale`` multiplies the effort term, which is what a smaller
``TaskConfig.effort_reference`` does (scale k = (0.1 / reference)^2).

    python benchmarks/reward_optimum.py [--effort-scale 1,25,100] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evorew.pour import zoo
from evorew.pour.config import TaskConfig
from evorew.reward import RewardWeights, credited_fraction, reward

OMEGAS = np.round(np.geomspace(0.3, 3.0, 12), 3)
STOPS = (0.7, 0.8, 0.9)
W_T = (1.0, 2.5, 4.0, 5.5, 7.0)
W_E = (0.0, 0.25, 0.5, 0.75, 1.0)


def score(records, w_t: float, w_e: float, effort_scale: float = 1.0) -> np.ndarray:
    """[n] episode returns of ``records`` under the weights: the reward the learner gets,
    from the terms the env recorded (accuracy A and effort E per step)."""
    w = RewardWeights(w_a=RewardWeights().w_a, w_t=w_t, w_e=w_e)
    return np.array([reward(r.accuracy, r.time, effort_scale * r.effort, w).sum() for r in records])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--effort-scale", default="1,25,100", help="comma-separated factors on E")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    config = TaskConfig()
    params = [dict(omega=float(w), tilt=1.85, dx=0.01, stop=s) for w in OMEGAS for s in STOPS]
    t0 = time.perf_counter()
    recs = zoo.run_scripts(["base_pour"] * len(params), params, args.seed, config)
    print(f"{len(recs)} scripted pours in {time.perf_counter() - t0:.0f} s\n")
    ttt = np.array([r.time_to_target for r in recs])
    effort = np.array([r.effort.sum() for r in recs])
    credit = np.array(
        [credited_fraction(r.scale_mass[-1] / r.target_mass, config.overfill_penalty) for r in recs]
    )
    print("omega rad/s | best stop | credited accuracy | time to target s | effort E")
    for w in OMEGAS:
        i = max((k for k, p in enumerate(params) if p["omega"] == w), key=lambda k: credit[k])
        print(
            f"{w:11.2f} | {params[i]['stop']:9.1f} | {credit[i]:17.2f} | {ttt[i]:16.2f} | "
            f"{effort[i]:.4f}"
        )
    for k in (float(v) for v in args.effort_scale.split(",")):
        print(
            f"\neffort x {k:g}: time to target s of the return-optimal pour (w_t rows, w_e cols; "
            "none: not pouring beats every pour, or the best pour misses 0.8 x the target)"
        )
        print("  w_t \\ w_e | " + " | ".join(f"{we:5.2f}" for we in W_E))
        best = {}
        for wt in W_T:
            row = []
            for we in W_E:
                ret = score(recs, wt, we, k)
                i = int(np.argmax(ret))
                # holding the full glass still is worth 0 (nothing poured, no torque needed)
                best[wt, we] = ttt[i] if ret[i] > 0 else np.nan
                row.append(f"{ttt[i]:5.2f}" if ret[i] > 0 else " none")
            print(f"  {wt:9.1f} | " + " | ".join(row))
        ratios = [best[W_T[-1], we] / best[W_T[0], we] for we in W_E]
        print("  ratio w_t 7 / 1 per w_e: " + " ".join(f"{r:.2f}" for r in ratios))
    print("\nmarginal value of arriving 1 s sooner, (w_a / w_t) exp(-T / w_t), at T = 2 / 3 / 5 s:")
    w_a = RewardWeights().w_a
    for wt in W_T:
        v = [w_a / wt * np.exp(-t / wt) for t in (2.0, 3.0, 5.0)]
        print(f"  w_t {wt:3.1f}: " + " / ".join(f"{x:.2f}" for x in v))


if __name__ == "__main__":
    main()
