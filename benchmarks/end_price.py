"""What does the paper's reward pay for the rubric's end of a pour? A learnt policy as it is,
against the same policy made to end as the rubric asks.

The rubric (``evorew.behaviour.rubric``) calls a pour achieved when it is accurate and clean,
the flow has stopped and the glass is at rest over the episode's last second. The reward
``R = exp(-t / w_t) w_a A - w_e E`` prices the first two directly; the last two only through
what they change in A and E. This benchmark measures that price on learnt checkpoints: each is
run on the default (randomised) task over ``--episodes`` deterministic episodes
(``EVAL_SEED``), then again with its policy's command *held* from ``--hold`` seconds on (the
glass comes to rest there, behind the pose filter) and with the command *tipped upright* and
held from ``--upright`` s (at rest and the flow stopped). Per variant it prints the mean return
under the checkpoint's own weights, its spread over the episodes, the return earned after
``--hold`` s, the median fill and the rubric's counts. The difference of the returns is what the
reward pays (or charges) for ending as the rubric asks; set against the spread of the episodes'
returns, it says whether PPO can be expected to find it.

    python benchmarks/end_price.py CKPT [CKPT ...] [--episodes 10] [--hold 8,9] [--upright 8]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from evorew.behaviour.rubric import checks
from evorew.pour import actions
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import rollout
from evorew.ppo.checkpoint import Checkpoint
from evorew.reward import RewardWeights, reward
from evorew.search.config import SearchConfig

#: The search's evaluation episodes (also ``time_preference.py``'s), so rows compare.
EVAL_SEED = SearchConfig().eval_seed
COUNTS = ("achieved", "accurate", "clean", "stopped", "at_rest")


def ended(
    policy: Callable[[np.ndarray], np.ndarray],
    config: TaskConfig,
    start: float | None = None,
    upright: bool = False,
):
    """A rollout controller: ``policy`` up to ``start`` s, then the action it gave at that step
    held to the end (``upright``: with its tilt set to 0, the glass upright). ``start=None``:
    the policy throughout. Counts its own steps, so build one per rollout."""
    if config.action_mode != "glass_pose":
        raise ValueError(f"end_price needs action_mode='glass_pose', got {config.action_mode!r}")
    k_start = None if start is None else int(round(start * config.control_hz))
    state: dict = {"k": 0, "held": None}

    def controller(_env, obs):
        a = np.asarray(policy(obs))
        if k_start is not None and state["k"] >= k_start:
            if state["held"] is None:
                held = a.copy()
                if upright:
                    pose = actions.pose_from_action(held, config)
                    pose[:, actions.POSE_COMPONENTS.index("tilt")] = 0.0
                    held = actions.action_from_pose(pose, config)
                state["held"] = held
            a = state["held"]
        state["k"] += 1
        return a

    return controller


def price(
    policy: Callable[[np.ndarray], np.ndarray],
    weights: RewardWeights,
    config: TaskConfig,
    episodes: int,
    start: float | None = None,
    upright: bool = False,
    after: float = 8.0,
) -> dict:
    """The figures of one variant: mean and sd of the return under ``weights``, mean return
    earned after ``after`` s, median fill and the rubric's counts."""
    env = BatchEnv(episodes, seed=EVAL_SEED, config=config, autoreset=False)
    records = rollout(env, ended(policy, config, start, upright), EVAL_SEED, ["end"] * episodes)
    rewards = [reward(r.accuracy, r.time, r.effort, weights) for r in records]
    ret = np.array([x.sum() for x in rewards])
    late = np.array([x[r.time > after].sum() for x, r in zip(rewards, records)])
    rows = [checks(r) for r in records]
    return {
        "return": float(ret.mean()),
        "sd": float(ret.std()),
        "late": float(late.mean()),
        "fill": float(np.median([r["container_x"] for r in rows])),
        **{k: int(sum(bool(r[k]) for r in rows)) for k in COUNTS},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--hold", default="8,9", help="hold the command from these times (s)")
    ap.add_argument("--upright", default="8", help="tip upright and hold from these times (s)")
    args = ap.parse_args()
    holds = [float(x) for x in args.hold.split(",") if x]
    uprights = [float(x) for x in args.upright.split(",") if x]
    config = TaskConfig()
    after = min(holds + uprights, default=8.0)
    for path in args.checkpoints:
        ck = Checkpoint.load(path)
        weights = RewardWeights.from_array(ck.weights)
        pol = ck.policy()
        print(f"\n{path}: w_t {weights.w_t:g} s, w_e {weights.w_e:g}")
        print(
            f"  variant             | return (sd over episodes) | after {after:g} s | "
            "vs policy | fill x | " + " ".join(COUNTS)
        )
        variants = [("policy", None, False)]
        variants += [(f"held from {t:g} s", t, False) for t in holds]
        variants += [(f"upright from {t:g} s", t, True) for t in uprights]
        base = None
        for name, start, up in variants:
            r = price(pol, weights, config, args.episodes, start, up, after)
            base = r["return"] if base is None else base
            print(
                f"  {name:19s} | {r['return']:7.3f} ({r['sd']:.3f})           | "
                f"{r['late']:+9.3f} | {r['return'] - base:+9.3f} | {r['fill']:6.2f} | "
                + " ".join(f"{r[k]:>{len(k)}d}" for k in COUNTS),
                flush=True,
            )


if __name__ == "__main__":
    main()
