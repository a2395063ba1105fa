"""What keeps a learnt policy's glass moving at the end: its clock, or its feedback on its own pose?

A policy that fails the rubric's *at rest* (``evorew.behaviour.rubric``) still moves the glass in
the episode's last second. Its action is a function of its observation, so the motion comes from
the parts of the observation that change late. This benchmark finds which: each checkpoint runs
the default (randomised) task over ``--episodes`` deterministic episodes (the search's evaluation
seed), as it is and then once per observation block (``evorew.pour.observation.obs_layout``:
joint positions, velocities, torques, the glass pose, the scale, the time, the command) with that
block *held* from ``--from`` (a share of the episode) on: from there the policy sees the value
the block had at that step, and the rest of its observation as it is.

If holding the time stops the motion, the policy plays a trajectory of its clock. If holding a
pose block (joint positions, the glass pose, the command) stops it, the motion is the closed loop
of the policy with the controller: the commanded pose is a function of the pose it reads, and
that loop has not settled, which no clock or reward term in the late episode changes. Prints per
variant the episodes that achieve the rubric, the failed checks and the median travel and turn
of the glass over the last second.

    python benchmarks/late_motion.py CKPT [CKPT ...] [--from 0.6] [--episodes 10] [--threads 1]
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Callable

import numpy as np

from evorew.behaviour.rubric import VERDICTS, checks
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from evorew.pour.observation import obs_layout
from evorew.ppo.checkpoint import Checkpoint
from evorew.search.config import SearchConfig

EVAL_SEED = SearchConfig().eval_seed


def blocks(config: TaskConfig) -> dict[str, slice]:
    """``{block name: its columns}`` of ``config``'s observation, in layout order."""
    out, i = {}, 0
    for name, n in obs_layout(config):
        out[name] = slice(i, i + n)
        i += n
    return out


def held(
    policy: Callable[[np.ndarray], np.ndarray],
    config: TaskConfig,
    block: str | None,
    start: float,
) -> Callable[[np.ndarray], np.ndarray]:
    """``policy`` with observation ``block`` held, per simulation, at its value on the first step
    whose time input is ``start`` (a share of the episode) or later; ``block=None``: ``policy``
    itself. Keeps its own state, so build one per rollout."""
    if block is None:
        return policy
    cols = blocks(config)
    if block not in cols:
        raise ValueError(f"no observation block {block!r}: one of {list(cols)}")
    col, clock = cols[block], cols["time"].start
    state: dict = {}

    def wrapped(obs: np.ndarray) -> np.ndarray:
        o = np.array(obs, dtype=np.float32, copy=True)
        if "value" not in state:
            state["value"] = o[:, col].copy()
            state["set"] = np.zeros(len(o), dtype=bool)
        new = ~state["set"] & (o[:, clock] >= start)
        state["value"][new] = o[new, col]
        state["set"] |= new
        o[state["set"], col] = state["value"][state["set"]]
        return policy(o)

    return wrapped


def score(
    policy: Callable[[np.ndarray], np.ndarray],
    config: TaskConfig,
    episodes: int,
    threads: int = 1,
) -> dict:
    """Rubric count, failed checks and the median closing-second travel (m) and turn (rad)."""
    rows = [checks(r) for r in evaluate(policy, episodes, EVAL_SEED, config, "policy", threads)]
    return {
        "achieved": int(sum(r["achieved"] for r in rows)),
        "fails": collections.Counter(k for r in rows for k in VERDICTS if not r[k]),
        "travel": float(np.median([r["rest_travel"] for r in rows])),
        "turn": float(np.median([r["rest_turn"] for r in rows])),
    }


def line(name: str, s: dict, episodes: int) -> str:
    fails = ", ".join(f"{k} {n}" for k, n in s["fails"].most_common()) or "-"
    return (
        f"  {name:20s} | {s['achieved']:2d}/{episodes} | {s['travel']:6.3f} m "
        f"{np.degrees(s['turn']):5.1f} deg | {fails}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--from", dest="start", type=float, default=0.6, help="share of the episode")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    if not 0 < args.start < 1:
        ap.error(f"--from is a share of the episode in (0, 1), got {args.start}")
    config = TaskConfig()
    print(
        f"observation blocks held from {args.start:g} of the episode "
        f"({args.start * config.episode_seconds:g} s); travel and turn: median over the last 1 s"
    )
    for path in args.checkpoints:
        ck = Checkpoint.load(path)
        pol = ck.policy()
        print(f"\n{path}")
        print("  held block           | achieved | travel  turn    | failed checks (episodes)")
        for block in (None, *blocks(config)):
            s = score(held(pol, config, block, args.start), config, args.episodes, args.threads)
            print(line(block or "(none: the policy)", s, args.episodes), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
