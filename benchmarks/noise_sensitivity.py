"""Does a policy pour the same without the exploration noise it was trained with?

PPO trains a Gaussian policy and the evaluation acts on its mean. On this task the two can
differ more than elsewhere: the tilt noise passes through the pose filter into the glass's
motion, the motion drives the slosh, and the weir outflow grows faster than linearly with the
surface above the lip, so noise may pour more on average than its mean does (Jensen's
inequality), and a policy that relied on it underfills once the noise is annealed away
(BENCHMARKS.md, sessions 9-10: the w_t = 100 policies' training pour fell from 0.9 to 0.55-0.75
of the target during the anneal).

Per checkpoint and per log-std (the anneal's range, ``PPOConfig.init_log_std`` -2.0 to
``final_log_std`` -4.5), evaluates the policy with its mean replaced by a sample at that std,
drawn exactly as in training (``Checkpoint.policy(deterministic=False)``: clipped, the
checkpoint's ``noise_correlation``), over the same randomised episodes, and prints the
rubric's count, the fill, where the liquid ends (the mean shares left in the glass, in the
container, on its rim and spilled: a policy whose stream meets the rim can land it either side
by a small zero-mean noise, BENCHMARKS.md "Session 15"), where the glass pours from (its lip
relative to the episode's container centre, ``evorew.behaviour.motion.pour_lip``: mean and sd
over the episodes, cm; the walls are at +-6.5 cm, and a policy that cannot see the container's
+-2 cm shift pours from one place, BENCHMARKS.md "Session 16"), the time to target and the
mean effort E per episode (a policy that waits in a cheap place can pay twice its mean's
effort under the training noise, BENCHMARKS.md "Session 17"); "mean" is the deterministic
evaluation.

    python benchmarks/noise_sensitivity.py CHECKPOINT... [--episodes 20] [--log-stds=-4.5,-3.0,-2.0]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from evorew.behaviour.motion import pour_lip
from evorew.behaviour.rubric import checks
from evorew.pour.config import TaskConfig
from evorew.pour.episode import OUTCOMES
from evorew.pour.evaluate import evaluate
from evorew.ppo.checkpoint import Checkpoint

EVAL_SEED = 12345


def with_log_std(ck: Checkpoint, log_std: float) -> Checkpoint:
    """The same policy with its action std set to ``exp(log_std)`` on every dimension."""
    actor = dict(ck.params["actor"])
    actor["log_std"] = np.full_like(np.asarray(actor["log_std"]), log_std)
    return dataclasses.replace(ck, params={**ck.params, "actor": actor})


def summary(records) -> dict:
    rows = [checks(r) for r in records]
    fill = np.array([r["container_x"] for r in rows])
    ttt = np.array([r["time_to_target"] for r in rows], float)
    ttt = ttt[np.isfinite(ttt)]
    ends = np.array([r.outcomes[-1] / r.outcomes[-1].sum() for r in records]).mean(axis=0)
    lips = np.array([list(pour_lip(r).values()) for r in records], float)
    lips = lips[np.isfinite(lips).all(axis=1)]
    lip = (lips.mean(0), lips.std(0)) if len(lips) else (np.full(2, np.nan), np.full(2, np.nan))
    return {
        "lip_cm": {"x": 100 * float(lip[0][0]), "y": 100 * float(lip[0][1])},
        "lip_sd_cm": {"x": 100 * float(lip[1][0]), "y": 100 * float(lip[1][1])},
        "ends": dict(zip(OUTCOMES, ends.tolist(), strict=True)),
        "achieved": int(sum(r["achieved"] for r in rows)),
        "fill_median": float(np.median(fill)),
        "fill_mean": float(fill.mean()),
        "fill_sd": float(fill.std()),
        "ttt": float(np.median(ttt)) if len(ttt) else float("nan"),
        "reached": len(ttt),
        "effort": float(np.mean([r.effort.sum() for r in records])),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--log-stds", default="-4.5,-3.5,-3.0,-2.5,-2.0")
    args = ap.parse_args(argv)
    stds = [float(s) for s in args.log_stds.split(",") if s]
    task = TaskConfig()
    print(f"{args.episodes} randomised episodes per row (seed {EVAL_SEED}), default task")
    print(
        "checkpoint | noise log-std | achieved | fill median / mean / sd x | "
        f"{' / '.join(OUTCOMES)} at the end | lip x, y cm (sd) | time to target s | effort E"
    )
    for path in args.checkpoints:
        if not path.is_file():
            raise SystemExit(f"no checkpoint at {path}")
        ck = Checkpoint.load(path)
        for ls in [None, *stds]:
            pol = ck.policy() if ls is None else with_log_std(ck, ls).policy(False, seed=0)
            s = summary(evaluate(pol, args.episodes, EVAL_SEED, task, f"policy:{path.stem}"))
            print(
                f"{path.stem} | {'mean' if ls is None else f'{ls:+.1f}':>5} | "
                f"{s['achieved']:3d}/{args.episodes} | {s['fill_median']:.3f} / "
                f"{s['fill_mean']:.3f} / {s['fill_sd']:.3f} | "
                f"{' / '.join(f'{v:.2f}' for v in s['ends'].values())} | "
                f"{s['lip_cm']['x']:+.1f} ({s['lip_sd_cm']['x']:.1f}), "
                f"{s['lip_cm']['y']:+.1f} ({s['lip_sd_cm']['y']:.1f}) | {s['ttt']:.2f} "
                f"({s['reached']} reach it) | {s['effort']:.2f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
