"""A policy's path through training: the rubric along a run's snapshots, and of their averages.

``time_preference.py --save-dir DIR --snapshot-every N`` writes every member's policy after
every N-th update to ``DIR/path/`` (``wt{w_t}-we{w_e}-s{seed}-u{update}.npz``). This benchmark
evaluates them: per member, every ``--every``-th snapshot over ``--episodes`` deterministic
randomised episodes (the search's evaluation seed, as ``time_preference.py``), printing the
episodes that achieve the rubric, the median fill and the log-std the snapshot was trained at.
It shows where along training the policy's mean meets the rubric and whether it holds there
(a policy that meets it at one update and not at the next is walking, not converging).

Then, per ``--average-from U``, the Polyak-Ruppert average of the member's actor over all its
snapshots from update U on (``evorew.ppo.checkpoint.average_actor``): if the late updates walk
around an optimum without a direction, their mean is nearer it than the last step.

    python benchmarks/policy_path.py DIR [--every 4] [--average-from U,U] [--episodes 10]
"""

from __future__ import annotations

import argparse
import collections
import re
from pathlib import Path

import numpy as np

from evorew.behaviour.rubric import checks
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from evorew.ppo.checkpoint import Checkpoint, average_actor
from evorew.ppo.config import PPOConfig
from evorew.search.config import SearchConfig

EVAL_SEED = SearchConfig().eval_seed
NAME = re.compile(r"(wt[\d.]+-we[\d.]+-s\d+)-u(\d+)\.npz")


def snapshots(folder: Path) -> dict[str, list[tuple[int, Path]]]:
    """``{member: [(update, file), ...]}`` of a ``DIR/path`` folder, oldest first."""
    found: dict[str, list[tuple[int, Path]]] = collections.defaultdict(list)
    for f in folder.glob("*.npz"):
        if (m := NAME.fullmatch(f.name)) is not None:
            found[m[1]].append((int(m[2]), f))
    if not found:
        raise SystemExit(
            f"no wt*-we*-s*-u*.npz snapshots in {folder}: run time_preference.py with "
            "--save-dir DIR --snapshot-every N and give DIR"
        )
    return {k: sorted(v) for k, v in sorted(found.items())}


def score(ck: Checkpoint, episodes: int, task: TaskConfig, threads: int) -> dict:
    """Rubric count, median fill and failed checks of ``ck``'s mean action."""
    recs = evaluate(ck.policy(), episodes, EVAL_SEED, task, "policy", threads)
    rows = [checks(r) for r in recs]
    fails = collections.Counter(
        k for r in rows for k in ("accurate", "clean", "stopped", "at_rest") if not r[k]
    )
    return {
        "achieved": int(sum(r["achieved"] for r in rows)),
        "fill": float(np.median([r["container_x"] for r in rows])),
        "fails": ", ".join(f"{k} {n}" for k, n in fails.most_common()) or "-",
    }


def average_starts(arg: str | None, config: PPOConfig) -> list[int]:
    """The updates to average from: ``arg``'s, or the run's anneal start and end."""
    if arg is not None:
        return [int(v) for v in arg.split(",") if v]
    return [int(f * config.num_updates) for f in (config.anneal_start, config.anneal_end)]


def line(label: str, log_std: str, s: dict, episodes: int) -> str:
    counts = f"{s['achieved']:5d}/{episodes}"
    return f"  {label:20s} | {log_std} | {counts} | {s['fill']:6.2f} | {s['fails']}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="a time_preference.py --save-dir with a path/ folder")
    ap.add_argument("--every", type=int, default=4, help="evaluate every K-th snapshot")
    ap.add_argument(
        "--average-from",
        default=None,
        help="updates to average from, comma-separated ('': none; default: where the run's "
        "noise anneal starts and ends)",
    )
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1, help="physics threads (0: every CPU)")
    args = ap.parse_args()
    if args.every < 1:
        raise SystemExit(f"--every must be >= 1, got {args.every}")
    task = TaskConfig()
    for member, files in snapshots(Path(args.dir) / "path").items():
        cks = [Checkpoint.load(f) for _, f in files]
        print(f"\n{member}: {len(cks)} snapshots, updates {files[0][0]}-{files[-1][0]}")
        print("  policy               | log-std | achieved | fill x | failed checks (episodes)")
        picked = list(range(len(cks) - 1, -1, -args.every))[::-1]
        for j in picked:
            ck = cks[j]
            s = score(ck, args.episodes, task, args.threads)
            log_std = f"{float(np.max(ck.params['actor']['log_std'])):7.2f}"
            print(line(f"update {files[j][0]:4d}", log_std, s, args.episodes), flush=True)
        for u0 in average_starts(args.average_from, cks[-1].config):
            tail = [ck for (u, _), ck in zip(files, cks) if u >= u0]
            if not tail:
                continue
            s = score(average_actor(tail), args.episodes, task, args.threads)
            print(line(f"mean from {u0:4d} ({len(tail)})", "      -", s, args.episodes), flush=True)


if __name__ == "__main__":
    main()
