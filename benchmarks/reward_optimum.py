"""Does hurrying cost? The return-optimal scripted pour per weight pair, metered as a policy meters.

PPO can only find what the reward pays for. This benchmark runs closed-loop scripted pours on
the default (randomised) task and scores them under the paper's reward
``R = exp(-t / w_t) w_a A - w_e E`` for every weight pair of the 5 x 5 grid.

The script sees only what the policy sees: it tips the glass quickly to a pre-tilt just short of
the flow, then tilts on at a steady pace ``omega`` (rad/s) and tips back to a resting tilt, at
the robot's fastest, once the scale's *display* (the filtered reading in the observation)
reaches ``stop`` x the target. It never reads the liquid left in the glass, the particle
counts or the episode's drawn liquid and container. Each pace gets the turn-back rule ``stop``
that maximises its mean credited accuracy, one rule for all episodes, as a policy must use one.

Prints per pace: the best ``stop``, mean and spread of the credited accuracy and of the final
fill, stream duration (first particle out to the target in the container) and effort; then,
the fit ``credit ~ 1 - k / stream`` over the paces up to the knee (how much accuracy a longer
stream buys, and so from which w_t a slower pour pays); then, per weight pair, the
return-optimal pace and its stream duration, and whether not pouring at all beats every pour
(``none``); and the share of the optimal pour's episodes that the rubric calls accurate
(0.8-1.3 x the target), so that a policy failing that check is known to miss the reward's
optimum rather than to follow it. Required by the task (issue "Make the weights matter"): mean
credited accuracy <= 0.85 at the fastest pace and >= 0.93 at the slowest; the fill's spread
grows with pace; for every w_e the optimal stream at the grid's largest w_t lasts >= 1.5x that
at its smallest (the issue asked for w_t = 7 s against 1 s, the ends of the first grid; the
grid is now 1-100 s on a log scale, ``evorew.search.config.SearchConfig.t_scale``, and the
ratio is printed for the ``--w-t`` given).

Effort's lever: the effort of holding the glass still across the command's position box
(:func:`print_hold_efforts`), and ``--park-x``, which holds the glass at another place once
the pour is over, so that the return-optimal pour per weight pair can be compared with and
without the cheapest place to wait (BENCHMARKS.md "Session 17").

    python benchmarks/reward_optimum.py [--episodes 20] [--seed 0] [--save raw.npz]
        [--w-t 1,7,30,100] [--w-e 0,0.5,1] [--stops 0.5,0.6] [--omegas 0.1,0.2,1.4]
        [--park-x -0.15]
    python benchmarks/reward_optimum.py --load raw.npz --w-t 1,10,100   # re-analyse
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from evorew.behaviour.rubric import ACCURATE
from evorew.behaviour.speed import SpeedReference, fit_speed_rule
from evorew.config import apply_overrides, from_dict, to_dict
from evorew.pour import actions
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import CONTAINER, GLASS, target_count
from evorew.record.paper import spearman
from evorew.reward import RewardWeights, credited_fraction, reward
from evorew.search.config import SearchConfig

OMEGAS = (0.2, 0.35, 0.6, 0.8, 1.0, 1.2, 1.4, 1.7, 2.0, 2.5)
#: Turn-back rules tried per pace. A grid of 0.1 capped the slow pours' best credit at 0.95
#: (the display stopped at 0.8 or at 0.9 x, nothing between), which hid how much slowing down
#: buys; 0.05 resolves it.
STOPS = tuple(round(0.1 + 0.05 * i, 2) for i in range(18))
PRE_TILT = 1.0
REST_TILT = 0.3
#: Seconds after the turn-back before the glass moves to ``--park-x``, so that the stream's
#: last drops leave over the container.
PARK_AFTER = 1.0
#: The default grid's weights (``SearchConfig``: w_t 1-100 s on a log scale around 10 s).
W_T = SearchConfig().grid().w_t
W_E = SearchConfig().grid().w_e


def run(
    config: TaskConfig,
    episodes: int,
    seed: int,
    threads: int = 1,
    stops=STOPS,
    omegas=OMEGAS,
    pre_rate: float = np.inf,
    back_rate: float = np.inf,
    park_x: float = 0.0,
) -> dict[str, np.ndarray]:
    """Run every (pace, stop) pair over ``episodes`` randomised episodes in one batch;
    ``park_x`` (m, along the command's x): where the glass is held once the pour is over
    (:data:`PARK_AFTER` after the turn-back), 0 at the home pose.

    Returns arrays over the batch: ``omega``, ``stop`` [N]; ``terms`` [T, N, 3]; ``fill``
    (final scale fraction), ``stream`` (s), ``effort`` [N]."""
    grid = [(w, s) for w in omegas for s in stops]
    n = len(grid) * episodes
    omega = np.repeat([g[0] for g in grid], episodes)
    stop = np.repeat([g[1] for g in grid], episodes)
    # episode e of every pair sees the same draw: seeds depend on the episode index only
    seeds = np.tile(np.arange(episodes) + 1000 * seed, len(grid))
    env = BatchEnv(n, seed=seeds, config=config, autoreset=False, threads=threads)
    lo, hi = actions.pose_limits(config)
    tilt = np.zeros(n)
    back = np.zeros(n, bool)
    since_back = np.zeros(n)
    terms, glass, inside = [], [], []
    dt = config.control_dt
    for _ in range(config.episode_steps):
        back |= env.scale_display >= stop
        since_back = np.where(back, since_back + dt, 0.0)
        ahead = np.where(
            tilt < PRE_TILT, np.minimum(tilt + pre_rate * dt, PRE_TILT), tilt + omega * dt
        )
        home = np.maximum(tilt - back_rate * dt, REST_TILT)
        tilt = np.where(back, home, np.minimum(ahead, hi[3]))
        pose = np.zeros((n, 6))
        pose[:, 3] = tilt
        pose[:, 0] = np.where(since_back > PARK_AFTER, park_x, 0.0)
        a = actions.action_from_pose(pose, config)
        _, t, _, _ = env.step(a)
        terms.append(t)
        glass.append(env.last.counts[:, GLASS])
        inside.append(env.last.counts[:, CONTAINER])
    terms = np.stack(terms)
    time_ = (np.arange(config.episode_steps) + 1) * dt
    glass, inside = np.stack(glass), np.stack(inside)
    need = np.array(
        [
            target_count(_Masses(config.target_mass, env.episode_params(i)["particle_mass"]))
            for i in range(n)
        ]
    )
    first = _first(glass < config.n_particles, time_)
    reach = _first(inside >= need[None], time_)
    return {
        "omega": omega,
        "stop": stop,
        "park": np.full(n, float(park_x)),
        "terms": terms,
        "fill": env.last.fraction.copy(),
        "stream": reach - first,
        "reach": reach,
        "effort": terms[:, :, 2].sum(0),
    }


def concat(runs: list[dict]) -> dict[str, np.ndarray]:
    """One result of several :func:`run` results (e.g. one per ``park_x``), along the batch.
    A save from before ``park`` and ``reach`` were kept reads as waiting at home (0 m) with
    unknown times to target (NaN)."""
    out = {}
    for key in ("omega", "stop", "park", "fill", "stream", "reach", "effort"):
        out[key] = np.concatenate([_field(r, key) for r in runs])
    out["terms"] = np.concatenate([r["terms"] for r in runs], axis=1)
    return out


def _field(r: dict, key: str) -> np.ndarray:
    if key in r:
        return np.asarray(r[key])
    n = len(r["omega"])
    return np.zeros(n) if key == "park" else np.full(n, np.nan)


class _Masses:
    def __init__(self, target_mass: float, particle_mass: float):
        self.target_mass, self.particle_mass = target_mass, particle_mass


def _first(mask: np.ndarray, time_: np.ndarray) -> np.ndarray:
    """[N] first time a [T, N] mask holds (NaN if never)."""
    hit = mask.any(0)
    return np.where(hit, time_[np.argmax(mask, 0)], np.nan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="physics threads (0: every CPU)")
    ap.add_argument("--task", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--save", default=None, help="write the raw results to this .npz")
    ap.add_argument(
        "--load", default=None, help="analyse the raw results a --save wrote (same --task)"
    )
    ap.add_argument("--w-t", default=None, help="comma-separated w_t (default: the grid's 5)")
    ap.add_argument("--w-e", default=None, help="comma-separated w_e (default: the grid's 5)")
    ap.add_argument(
        "--stops", default=None, help="comma-separated turn-back rules (default: 0.10-0.95)"
    )
    ap.add_argument(
        "--park-x",
        default="0",
        help="comma-separated places to hold the glass once the pour is over (m along the "
        "pose's x; the box's back end is -pose_position_range[0]), each tried with every pace "
        "and the optimum taken over them all; default the home pose",
    )
    ap.add_argument(
        "--pre-rate",
        type=float,
        default=np.inf,
        help="tip to the pre-tilt at this rate, rad/s (default: at once, the robot's fastest)",
    )
    ap.add_argument(
        "--back-rate",
        type=float,
        default=np.inf,
        help="tip back to rest at this rate, rad/s (default: at once, the robot's fastest)",
    )
    ap.add_argument(
        "--omegas", default=None, help="comma-separated paces, rad/s (default: 0.2-2.5)"
    )
    ap.add_argument(
        "--baseline",
        default=None,
        metavar="W_T,W_E",
        help="the baseline weights whose optimum is the speed rule's reference in item 5's "
        "check (default RewardWeights(): the grid's centre)",
    )
    args = ap.parse_args()
    config = from_dict(TaskConfig, apply_overrides(to_dict(TaskConfig()), args.task))
    print(f"task {config}")
    t0 = time.perf_counter()
    if args.load:
        r = concat([dict(np.load(f)) for f in args.load.split(",")])
        print(f"{len(r['omega'])} scripted pours loaded from {args.load}\n")
    else:
        stops = tuple(float(v) for v in args.stops.split(",")) if args.stops else STOPS
        omegas = tuple(float(v) for v in args.omegas.split(",")) if args.omegas else OMEGAS
        parks = [float(v) for v in str(args.park_x).split(",")]
        r = concat(
            [
                run(
                    config,
                    args.episodes,
                    args.seed,
                    args.threads,
                    stops,
                    omegas,
                    args.pre_rate,
                    args.back_rate,
                    park,
                )
                for park in parks
            ]
        )
        if args.save:
            np.savez_compressed(args.save, **r)
        print(
            f"{len(r['omega'])} scripted pours ({args.episodes} randomised episodes per pace, "
            f"rule and place to wait) in {time.perf_counter() - t0:.0f} s\n"
        )
    credit = credited_fraction(r["fill"], config.overfill_penalty)
    best = best_stops(r, credit)
    print(
        "omega rad/s | wait x m | best stop | credited mean | fill mean +- sd | stream s | effort E"
    )
    for (w, park), s in best.items():
        k = (r["omega"] == w) & (r["park"] == park) & (r["stop"] == s)
        print(
            f"{w:11.2f} | {park:+8.2f} | {s:9.2f} | {credit[k].mean():13.3f} | "
            f"{r['fill'][k].mean():5.2f} +- {r['fill'][k].std():4.2f} | "
            f"{np.nanmedian(r['stream'][k]):8.2f} | {r['effort'][k].mean():8.2f}"
        )
    home = min({p for _, p in best}, key=abs)
    _print_slope(r, credit, {w: s for (w, p), s in best.items() if p == home})
    print_hold_efforts(config)
    w_ts = tuple(float(v) for v in args.w_t.split(",")) if args.w_t else W_T
    w_es = tuple(float(v) for v in args.w_e.split(",")) if args.w_e else W_E
    opt = optima(r, config, best, w_ts, w_es)
    print(
        "\nreturn-optimal pour per weight pair (w_a = 10): omega rad/s, where it waits (x m), "
        "(stream s) mean return (a learnt policy that earns less under the same weights has "
        "not found this optimum)"
    )
    print("w_e \\ w_t | " + " | ".join(f"{w:>25.1f}" for w in w_ts))
    for we in w_es:
        cells = []
        for wt in w_ts:
            o = opt[we, wt]
            cells.append(
                "none"
                if o is None
                else f"{o['omega']:4.2f} {o['park']:+5.2f} ({o['stream']:4.2f}) {o['ret']:5.2f}"
            )
        print(f"{we:9.2f} | " + " | ".join(f"{c:>25}" for c in cells))
    found = [o for o in opt.values() if o is not None]
    if found:
        # item 3's rubric asks >= 8 of 10 episodes accurate: the reward's optimum must allow it
        acc = [o["accurate"] for o in found]
        print(
            f"\nepisodes of the return-optimal pour at {ACCURATE[0]}-{ACCURATE[1]} x the target "
            f"(the rubric's accuracy), over the weight pairs: {min(acc):.2f}-{max(acc):.2f}"
        )
    if len(w_ts) >= 2:
        lo, hi = min(w_ts), max(w_ts)
        streams = {k: (np.nan if o is None else o["stream"]) for k, o in opt.items()}
        ratios = [streams[we, hi] / streams[we, lo] for we in w_es]
        order = [
            bool(np.all(np.diff([streams[we, wt] for wt in sorted(w_ts)]) >= 0)) for we in w_es
        ]
        print(
            f"\noptimal stream, w_t = {hi:g} over w_t = {lo:g}, per w_e: "
            + " ".join(f"{x:.2f}" for x in ratios)
            + " (>= 1.5); never shorter as w_t grows, per w_e: "
            + " ".join(str(o) for o in order)
        )
    base = RewardWeights()
    if args.baseline:
        w_t, w_e = (float(v) for v in args.baseline.split(","))
        base = RewardWeights(w_t=w_t, w_e=w_e)
    print_item5(opt, base)
    print_indifferent_effort(r, best, opt)


def print_indifferent_effort(r: dict, best: dict, opt: dict) -> None:
    """Where a reward without an effort price (w_e = 0) waits is up to the policy: its optimum
    ties between the places to wait. Spearman(w_e, effort) over the optima with the w_e = 0
    pours re-scored waiting at each place (the same pace and rule), so that the bar's reach is
    known for either end of the tie."""
    parks = sorted({p for _, p in best})
    zero = {k: o for k, o in opt.items() if k[0] == 0.0 and o is not None}
    if len(parks) < 2 or not zero:
        return
    cells = []
    for park in parks:
        effort = {}
        for k, o in opt.items():
            if o is None:
                continue
            effort[k] = o["effort"]
            if k in zero and (o["omega"], park) in best:
                m = (r["omega"] == o["omega"]) & (r["park"] == park)
                effort[k] = float(r["effort"][m & (r["stop"] == best[o["omega"], park])].mean())
        w_e = pd.Series([k[0] for k in effort])
        rho = spearman(w_e, pd.Series(list(effort.values())))
        cells.append(f"{rho:+.2f} waiting at {park:+.2f} m")
    print("Spearman(w_e, effort) with the w_e = 0 optima (indifferent) " + ", ".join(cells))


def best_stops(r: dict, credit: np.ndarray) -> dict[tuple[float, float], float]:
    """(pace, place to wait) -> the turn-back rule with the best mean credited accuracy: one
    rule for all episodes, as a policy must use one."""
    best = {}
    for w, park in sorted({(float(w), float(p)) for w, p in zip(r["omega"], r["park"])}):
        k = (r["omega"] == w) & (r["park"] == park)
        stops = np.unique(r["stop"][k])
        means = [credit[k & (r["stop"] == s)].mean() for s in stops]
        best[w, park] = float(stops[int(np.argmax(means))])
    return best


def optima(r: dict, config: TaskConfig, best: dict, w_ts, w_es) -> dict:
    """(w_e, w_t) -> the return-optimal scripted pour under those weights, over the paces and
    places to wait (each with its best rule): its ``omega``, ``park``, median ``stream`` and
    time to target (``reach``, s), mean ``effort`` per episode, mean return ``ret`` and the
    share of its episodes the rubric calls ``accurate``; None where pouring nothing and
    holding the glass still, at the cheapest of the places to wait, earns more than every
    pour."""
    t = (np.arange(config.episode_steps) + 1) * config.control_dt
    still = _hold_effort(config, tuple(sorted({p for _, p in best})))
    out = {}
    for we in w_es:
        for wt in w_ts:
            wts = RewardWeights(w_t=wt, w_e=we)
            ret = reward(r["terms"][..., 0], t[:, None], r["terms"][..., 2], wts).sum(0)
            masks = {
                key: (r["omega"] == key[0]) & (r["park"] == key[1]) & (r["stop"] == s)
                for key, s in best.items()
            }
            means = {key: ret[k].mean() for key, k in masks.items()}
            top = max(means, key=means.get)
            if means[top] < -we * still:
                out[we, wt] = None
                continue
            k = masks[top]
            fill = r["fill"][k]
            out[we, wt] = {
                "omega": top[0],
                "park": top[1],
                "stream": float(np.nanmedian(r["stream"][k])),
                "reach": float(np.nanmedian(r["reach"][k])),
                "effort": float(r["effort"][k].mean()),
                "ret": float(means[top]),
                "accurate": float(np.mean((fill >= ACCURATE[0]) & (fill <= ACCURATE[1]))),
            }
    return out


def print_item5(opt: dict, baseline: RewardWeights) -> None:
    """Item 5's bars (the quick profile's) asked of the reward's own optimum: if the pours the
    reward prefers have no fast pour by the labeller's speed rule, or an effort that does not
    fall with w_e, then a policy that follows the reward has none either. The speed rule is
    the labeller's (:func:`evorew.behaviour.speed.fit_speed_rule`) with the optimum at the
    baseline weights as its reference, as a run's baseline configuration is."""
    key = next(
        (k for k in opt if np.isclose(k[0], baseline.w_e) and np.isclose(k[1], baseline.w_t)),
        None,
    )
    rows = [(we, wt, o) for (we, wt), o in opt.items() if o is not None]
    if key is None or opt[key] is None or not np.isfinite(opt[key]["reach"]) or len(rows) < 3:
        print(
            f"\nitem 5 at the optimum: needs the baseline pair (w_t {baseline.w_t:g}, w_e "
            f"{baseline.w_e:g}) among the weights, a pour there, and saved times to target"
        )
        return
    ref = SpeedReference(opt[key]["reach"], "given", "the optimum at the baseline weights")
    rule = fit_speed_rule(np.array([o["reach"] for _, _, o in rows]), ref)
    print(f"\nitem 5 at the reward's optimum; speed rule: {rule.describe()}")
    print("w_e \\ w_t | " + " | ".join(f"{wt:>21.1f}" for wt in sorted({r[1] for r in rows})))
    for we in sorted({r[0] for r in rows}):
        cells = []
        for wt in sorted({r[1] for r in rows}):
            o = opt.get((we, wt))
            cells.append(
                "none"
                if o is None
                else f"{rule.label(o['reach']).split()[0]} {o['reach']:4.2f} s E {o['effort']:4.2f}"
            )
        print(f"{we:9.2f} | " + " | ".join(f"{c:>21}" for c in cells))
    labels = [rule.label(o["reach"]) for _, _, o in rows]
    w_t, w_e = (pd.Series([r[i] for r in rows]) for i in (1, 0))
    reach = pd.Series([o["reach"] for _, _, o in rows])
    effort = pd.Series([o["effort"] for _, _, o in rows])
    print(
        f"fast pours {labels.count('fast pour')}, slow pours {labels.count('slow pour')} "
        f"(>= 1 each); Spearman(w_t, time to target) {spearman(w_t, reach):+.2f} (>= 0.5); "
        f"Spearman(w_e, effort) {spearman(w_e, effort):+.2f} (<= -0.5), over {len(rows)} pairs"
    )


def _print_slope(r: dict, credit: np.ndarray, best: dict) -> None:
    """How much accuracy a longer stream buys: the fit ``credit = 1 - k / stream`` over the
    paces up to the knee (the last pace whose credit is within 0.05 of the slowest's), and
    the w_t that fit makes the knee's pace optimal for (``w_t = T^2 / k`` at the knee's
    stream T: the issue's theory, ``T* ~ sqrt(k w_t)``)."""
    rows = []
    for w, s in best.items():
        k = (r["omega"] == w) & (r["stop"] == s)
        rows.append((w, np.nanmedian(r["stream"][k]), credit[k].mean()))
    top = rows[0][2]
    knee = [row for row in rows if row[2] >= top - 0.05]
    stream = np.array([row[1] for row in knee])
    loss = 1.0 - np.array([row[2] for row in knee])
    k_fit = float(np.sum(loss / stream) / np.sum(1.0 / stream**2))  # least squares, through 0
    t_knee = float(stream[-1])
    print(
        f"\naccuracy bought by a longer stream, paces {knee[0][0]:.2f}-{knee[-1][0]:.2f} rad/s: "
        f"credit ~ 1 - k / stream with k = {k_fit:.3f} s; the knee's {t_knee:.2f} s stream is "
        f"return-optimal up to w_t ~ T^2 / k = {t_knee**2 / max(k_fit, 1e-9):.1f} s"
    )


def print_hold_efforts(config: TaskConfig) -> None:
    """What holding the full glass upright and still costs, per 10 s episode, across the
    command's position box: the effort term's lever on where a policy holds the glass (its
    own links' weight and the glass's, ``TaskConfig.effort_gravity``)."""
    px, _, pz = config.pose_position_range
    spots = [(x, z) for x in (-px, 0.0, px) for z in (-pz, 0.0, pz)]
    pose = np.zeros((len(spots), 6))
    pose[:, 0], pose[:, 2] = np.array(spots).T
    total = _hold_efforts(config, pose)
    print("\neffort E of holding the glass still for an episode, by x (rows) and z (cols), m:")
    print("   x \\ z | " + " | ".join(f"{z:+6.2f}" for z in (-pz, 0.0, pz)))
    for i, x in enumerate((-px, 0.0, px)):
        print(f"   {x:+.2f} | " + " | ".join(f"{e:6.2f}" for e in total[3 * i : 3 * i + 3]))


def _hold_effort(config: TaskConfig, parks: tuple[float, ...] = (0.0,)) -> float:
    """Effort of an episode that pours nothing and holds the glass still at the cheapest of
    ``parks`` (m along the pose's x; 0 the home pose)."""
    pose = np.zeros((4 * len(parks), 6))
    pose[:, 0] = np.repeat(parks, 4)
    return float(_hold_efforts(config, pose).reshape(len(parks), 4).mean(1).min())


def _hold_efforts(config: TaskConfig, pose: np.ndarray) -> np.ndarray:
    """[N] effort E of an episode that holds the glass still at each pose [N, 6] (seed 7)."""
    env = BatchEnv(len(pose), seed=7, config=config, autoreset=False)
    a = actions.action_from_pose(pose, config)
    total = np.zeros(len(pose))
    for _ in range(config.episode_steps):
        _, t, _, _ = env.step(a)
        total += t[:, 2]
    return total


if __name__ == "__main__":
    main()
