"""Does PPO follow the reward's optimum? Train w_t = 1, 10, 100 s (the grid's two ends and its
baseline, at the baseline w_e) and w_e = 0, 1 (baseline w_t), two seeds each, in one lockstep
population, and report what each policy does.

Per policy, over 10 deterministic randomised evaluation episodes (seed 12345): the episodes
that achieve the rubric, median time to target, median stream (first particle out to the
target in the container), median container fill, mean effort per episode and the mean glass
height and reach over the closing second (where a policy parks the glass after the pour). Then
the checks of the task "Make the weights matter":

* every policy meets the rubric in >= 8 of 10 episodes;
* median stream at the largest w_t >= 1.5 x that at the smallest, and time to target ordered
  with w_t (1 < 10 < 100) on every seed (the issue asked for w_t = 1, 4 and 7, the first grid's;
  see ``evorew.search.config.SearchConfig.t_scale`` for why the grid now spans 1-100 s);
* w_e = 0 against w_e = 1: effort differs >= 2x, or the motion differs (the parked glass).

``--save-dir DIR`` writes each policy's checkpoint and the training curves (``metrics.csv``, one
row per member and update, ``evorew.ppo.train.TrainResult``) there. ``--init-from`` fine-tunes
every member from a checkpoint (e.g. the shipped baseline) instead of training from scratch, at
``--steps`` env steps each; ``--init-dir DIR`` fine-tunes each member from its own policy in a
``--save-dir DIR`` (trains a finished run on, e.g. under another noise schedule). ``--check
DIR`` trains nothing: it evaluates the checkpoints a ``--save-dir DIR`` run wrote
(``wt{w_t}-we{w_e}-s{seed}.npz``) on the task of the ``--task`` options (``--episodes`` of them,
10 by default). Each policy's row also gives its mean return under its own weights, the mean
share spilled and the rubric's checks that failed (in how many episodes). Last, for every weight
pair where some seeds meet the rubric and some do not, whether the reward ranks the failing
policy below the passing one (a learning failure) or not (it ranks it above, or cannot tell them
apart), paired over the same episodes (:func:`print_preference`).

    python benchmarks/time_preference.py [--w-t 1,10,100] [--w-e 0,1] [--seeds 0,1] [--steps N]
        [--base-w-t 10]
        [--init-from assets/baseline_pour.npz | --init-dir DIR] [--set KEY=VALUE] [--task KEY=VALUE]
        [--save-dir DIR [--snapshot-every N]]
    python benchmarks/time_preference.py --check DIR [--episodes 10] [--task KEY=VALUE]
        [--base-w-t 10]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import re
import time
from pathlib import Path

import numpy as np

from evorew.behaviour.rubric import checks, glass_tilt
from evorew.config import apply_overrides, from_dict, to_dict
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.evaluate import evaluate
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.config import POUR_BASELINE, PPOConfig
from evorew.ppo.train import train_population
from evorew.reward import RewardWeights, reward

EVAL_SEED = 12345


def summarise(records, weights: RewardWeights) -> dict:
    """The figures reported per policy, from its evaluation records; ``weights`` the reward the
    policy was trained on, under which its mean return over the episodes is scored."""
    rows = [checks(r) for r in records]
    last = [r.time >= r.time[-1] - 1.0 for r in records]
    ee = np.array([r.ee_pos[m].mean(0) for r, m in zip(records, last)])
    fails = collections.Counter(
        k for r in rows for k in ("accurate", "clean", "stopped", "at_rest") if not r[k]
    )
    tilt = np.degrees([glass_tilt(r) for r in records])  # [episodes, T]
    at = [int(round(t / records[0].dt)) - 1 for t in (5.0, 9.0)]
    out = {
        "tilt_5": float(np.median(tilt[:, at[0]])),
        "tilt_9": float(np.median(tilt[:, at[1]])),
        "tilt_end": float(np.median(tilt[:, -1])),
        "spill": float(np.mean([r["spill"] for r in rows])),
        "fails": ", ".join(f"{k} {n}" for k, n in fails.most_common()) or "-",
        "achieved": int(sum(r["achieved"] for r in rows)),
        "episodes": len(rows),
        "ttt": _median([r["time_to_target"] for r in rows]),
        "stream": _median([r["stream_s"] for r in rows]),
        "fill": float(np.median([r["container_x"] for r in rows])),
        "effort": float(np.mean([r.effort.sum() for r in records])),
        "returns": [float(reward(r.accuracy, r.time, r.effort, weights).sum()) for r in records],
        "park_x": float(ee[:, 0].mean()),
        "park_z": float(ee[:, 2].mean()),
        "park_xs": ee[:, 0].tolist(),
    }
    ret = float(np.mean(out["returns"]))
    # the return less its effort term (-w_e E): the accuracy term's share
    return {**out, "return": ret, "accuracy_term": ret + weights.w_e * out["effort"]}


def policy_path(folder: Path, wt: float, we: float, seed: int) -> Path:
    """Where a ``--save-dir`` run keeps the policy of member (w_t, w_e, seed)."""
    return folder / f"wt{wt}-we{we}-s{seed}.npz"


def _median(values) -> float:
    """Median of the finite values, NaN (without a warning) when no episode has one."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else float("nan")


HEADER = (
    "  w_t |  w_e | seed | achieved | time to target s | stream s | fill x | effort | "
    "return | parked x, z m | spill | tilt 5/9/10 s deg | failed checks (episodes)"
)


def row(wt: float, we: float, s: int, r: dict) -> str:
    return (
        f"{wt:5.1f} | {we:4.2f} | {s:4d} | {r['achieved']:5d}/{r['episodes']:<2d} | "
        f"{r['ttt']:16.2f} | "
        f"{r['stream']:8.2f} | {r['fill']:6.2f} | {r['effort']:6.2f} | {r['return']:6.2f} | "
        f"{r['park_x']:+.3f}, {r['park_z']:+.3f} | {r['spill']:5.2f} | "
        f"{r['tilt_5']:5.0f}/{r['tilt_9']:3.0f}/{r['tilt_end']:3.0f} | {r['fails']}"
    )


def checks_only(
    folder: Path, task: TaskConfig, episodes: int = 10, base: RewardWeights | None = None
) -> None:
    """Evaluate every ``wt{w_t}-we{w_e}-s{seed}.npz`` in ``folder`` and print its row (and the
    bars of :func:`print_bars` around the baseline weights ``base``)."""
    files = sorted(folder.glob("wt*-we*-s*.npz"))
    if not files:
        raise SystemExit(f"no wt*-we*-s*.npz checkpoints in {folder}: give a --save-dir's folder")
    print(f"task {task}\n{HEADER}")
    out = {}
    for f in files:
        m = re.fullmatch(r"wt([\d.]+)-we([\d.]+)-s(\d+)\.npz", f.name)
        if m is None:
            continue
        wt, we, s = float(m[1]), float(m[2]), int(m[3])
        recs = evaluate(Checkpoint.load(f).policy(), episodes, EVAL_SEED, task, f"policy:{f.stem}")
        out[(wt, we, s)] = summarise(recs, RewardWeights(w_t=wt, w_e=we))
        print(row(wt, we, s, out[(wt, we, s)]), flush=True)
    print_preference(out)
    print_bars(out, base)


def print_preference(out: dict) -> None:
    """Per weight pair with seeds that meet the rubric (>= 8/10) and seeds that do not: does
    the reward rank them so? Each failing policy against the passing one that earns the most,
    paired over the same evaluation episodes (mean difference of the returns +- its standard
    error, split into the accuracy and the effort terms). A failing policy the reward ranks
    below the passing one is a learning failure. One it ranks above (or cannot tell apart)
    shows that the reward does not pay for what the rubric checks there *between these two
    policies*; whether the reward's optimum meets the rubric is for
    ``benchmarks/reward_optimum.py`` to say, whose optimal pour's return bounds the reachable
    return from below (BENCHMARKS.md "Session 17")."""
    for wt, we in dict.fromkeys((wt, we) for wt, we, _ in out):
        runs = {s: r for (a, b, s), r in out.items() if (a, b) == (wt, we)}
        good = {s: r for s, r in runs.items() if r["achieved"] >= 0.8 * r["episodes"]}
        bad = {s: r for s, r in runs.items() if s not in good}
        if not (good and bad):
            continue
        sg = max(good, key=lambda s: good[s]["return"])
        for sb, r in bad.items():
            d = np.subtract(r["returns"], good[sg]["returns"])
            se = d.std(ddof=1) / np.sqrt(len(d))
            if abs(d.mean()) <= 2 * se:
                verdict = "the reward cannot tell them apart"
            else:
                verdict = (
                    "the reward ranks it above"
                    if d.mean() > 0
                    else "the reward ranks it below: a learning failure"
                )
            acc = r["accuracy_term"] - good[sg]["accuracy_term"]
            print(
                f"w_t {wt:g}, w_e {we:g}: failing seed {sb} returns {r['return']:.2f}, the best "
                f"passing (seed {sg}) {good[sg]['return']:.2f}; paired difference "
                f"{d.mean():+.2f} +- {se:.2f} (accuracy term {acc:+.2f}, effort term "
                f"{d.mean() - acc:+.2f}): {verdict}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--w-t", default="1,10,100")
    ap.add_argument("--w-e", default="0,1")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument(
        "--base-w-t",
        type=float,
        default=RewardWeights().w_t,
        help="the baseline w_t, where --w-e's members train (default: the library's "
        f"{RewardWeights().w_t:g} s; the paper_repro grid's centre is 31.6 s)",
    )
    ap.add_argument("--steps", type=int, default=POUR_BASELINE.total_env_steps)
    ap.add_argument("--init-from", default=None, help="fine-tune every member from this policy")
    ap.add_argument(
        "--init-dir",
        default=None,
        metavar="DIR",
        help="fine-tune each member from its own policy in a --save-dir DIR (train on)",
    )
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--task", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1, help="physics threads (0: every CPU)")
    ap.add_argument("--save-dir", default=None, help="write each member's checkpoint here")
    ap.add_argument(
        "--snapshot-every",
        type=int,
        default=0,
        metavar="N",
        help="with --save-dir: write every member's policy every N updates to DIR/path",
    )
    ap.add_argument("--check", default=None, metavar="DIR", help="evaluate a --save-dir's policies")
    ap.add_argument(
        "--episodes", type=int, default=10, help="--check's evaluation episodes (item 3: 10)"
    )
    args = ap.parse_args()
    task = from_dict(TaskConfig, apply_overrides(to_dict(TaskConfig()), args.task))
    cfg = dataclasses.replace(POUR_BASELINE, total_env_steps=args.steps)
    cfg = from_dict(PPOConfig, apply_overrides(to_dict(cfg), args.set))
    if not args.base_w_t > 0:
        raise SystemExit(f"--base-w-t must be > 0 s, got {args.base_w_t}")
    base = RewardWeights(w_t=args.base_w_t)
    seeds = [int(v) for v in args.seeds.split(",")]
    pairs = [(float(w), base.w_e) for w in args.w_t.split(",") if w]
    pairs += [(base.w_t, float(w)) for w in args.w_e.split(",") if w]
    pairs = list(dict.fromkeys(pairs))
    members = [(wt, we, s) for wt, we in pairs for s in seeds]
    weights = np.array([RewardWeights(base.w_a, wt, we).as_array() for wt, we, _ in members])
    if args.check:
        checks_only(Path(args.check), task, args.episodes, base)
        return
    init = None
    if args.init_from and args.init_dir:
        raise SystemExit("give --init-from (one policy for all) or --init-dir (one each), not both")
    if args.init_from:
        ck = Checkpoint.load(Path(args.init_from))
        init = [ck] * len(members)
    if args.init_dir:
        paths = [policy_path(Path(args.init_dir), *m) for m in members]
        missing = [str(f) for f in paths if not f.is_file()]
        if missing:
            raise SystemExit(
                f"--init-dir has no policy for {', '.join(missing)}: give the --save-dir of a run "
                "that trained the same --w-t, --w-e and --seeds"
            )
        init = [Checkpoint.load(f) for f in paths]
    if args.snapshot_every and not args.save_dir:
        raise SystemExit("--snapshot-every needs --save-dir: the snapshots go to DIR/path")
    snapshot = None
    if args.snapshot_every:
        path = Path(args.save_dir) / "path"
        path.mkdir(parents=True, exist_ok=True)

        def snapshot(u, cks):
            for (wt, we, s), ck in zip(members, cks):
                ck.save(path / f"wt{wt}-we{we}-s{s}-u{u:04d}.npz")

    print(f"task {task}\nppo {cfg}\nmembers (w_t, w_e, seed) {members}", flush=True)
    t0 = time.perf_counter()
    res = train_population(
        lambda n, s: BatchEnv(n, s, task, threads=args.threads),
        weights,
        [s for _, _, s in members],
        cfg,
        init=init,
        progress=False,
        snapshot_every=args.snapshot_every,
        snapshot=snapshot,
    )
    print(
        f"trained {len(members)} policies x {cfg.num_updates * cfg.batch_size} env steps in "
        f"{time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    print(HEADER)
    out = {}
    if args.save_dir:
        Path(args.save_dir).mkdir(parents=True, exist_ok=True)
        for (wt, we, s), ck in zip(members, res.checkpoints):
            ck.save(policy_path(Path(args.save_dir), wt, we, s))
        res.metrics.to_csv(Path(args.save_dir) / "metrics.csv", index=False)
    for (wt, we, s), ck in zip(members, res.checkpoints):
        recs = evaluate(ck.policy(), 10, EVAL_SEED, task, f"policy:wt{wt}-we{we}-s{s}")
        r = out[(wt, we, s)] = summarise(recs, RewardWeights(base.w_a, wt, we))
        print(row(wt, we, s, r))
    print_preference(out)
    print_bars(out, base)


def print_bars(out: dict, base: RewardWeights | None = None) -> None:
    """Item 3's checks over the policies of ``out`` ((w_t, w_e, seed) -> :func:`summarise`):
    the stream ratio and the time-to-target order over the w_t at the baseline w_e, the
    rubric, and per seed w_e's smallest against its largest at the baseline w_t: effort, and
    the parked glass's reach paired over the same evaluation episodes (mean difference +- its
    standard error), which says whether the motion differs measurably. ``base``: the baseline
    weights (default :class:`~evorew.reward.RewardWeights`)."""
    base = base or RewardWeights()
    seeds = sorted({s for _, _, s in out})
    w_ts = sorted({wt for wt, we, _ in out if we == base.w_e})
    if len(w_ts) >= 2:
        lo, hi = w_ts[0], w_ts[-1]
        stream = {
            w: np.nanmedian(
                [out[(w, base.w_e, s)]["stream"] for s in seeds if (w, base.w_e, s) in out]
            )
            for w in w_ts
        }
        print(
            f"\nmedian stream, w_t = {hi} over w_t = {lo}: {stream[hi] / stream[lo]:.2f} x (>= 1.5)"
        )
        for s in seeds:
            if not all((w, base.w_e, s) in out for w in w_ts):
                continue
            ttt = [out[(w, base.w_e, s)]["ttt"] for w in w_ts]
            print(
                f"seed {s}: time to target by w_t {w_ts}: {np.round(ttt, 2)} "
                f"ordered: {bool(np.all(np.diff(ttt) > 0))}"
            )
    print(f"rubric >= 8/10: {all(r['achieved'] >= 0.8 * r['episodes'] for r in out.values())}")
    w_es = sorted({we for wt, we, _ in out if wt == base.w_t})
    if len(w_es) < 2:
        return
    e0, e1 = w_es[0], w_es[-1]
    for s in seeds:
        if (base.w_t, e0, s) not in out or (base.w_t, e1, s) not in out:
            continue
        a, b = out[(base.w_t, e0, s)], out[(base.w_t, e1, s)]
        dx = np.subtract(b["park_xs"], a["park_xs"]) * 100
        se = dx.std(ddof=1) / np.sqrt(len(dx)) if len(dx) > 1 else float("nan")
        print(
            f"seed {s}: effort w_e={e0}: {a['effort']:.2f}, w_e={e1}: {b['effort']:.2f} "
            f"({a['effort'] / max(b['effort'], 1e-9):.2f} x); parked glass moved "
            f"{np.hypot(a['park_x'] - b['park_x'], a['park_z'] - b['park_z']) * 100:.1f} cm; "
            f"reach w_e={e1} less w_e={e0} {dx.mean():+.2f} +- {se:.2f} cm over {len(dx)} "
            "paired episodes"
        )


if __name__ == "__main__":
    main()
