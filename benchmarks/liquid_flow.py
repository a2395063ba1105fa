"""How the liquid pours: stream duration at a steady tip, flow rate against tilt, stop time, cost.

Scripted joint-7 tips from upright (joint servos, ``action_mode="joint_delta"``), side by side for
settings of the liquid (``evorew.pour.liquid``). Times come from particle counts: "first out" is
the first step with a particle outside the glass, "target in" the first step with the target's
worth of particles inside the container (``evorew.pour.episode.target_count``).

* ``tip``: joint 7 turns at ``--omega`` rad/s until the target is in; reports first out, target
  in, the stream (target in - first out) and the final amount (the tip then holds).
* ``rate``: tip at 1 rad/s to a fixed tilt and hold it: particles out in the first second of
  flow, per tilt (the rate grows with the tilt).
* ``stop``: tip at ``--omega``, and tip back at 2.5 rad/s once half the target is out; reports
  the time from the tip-back to the last particle leaving the glass.
* ``cost``: CPU seconds per simulated second of the ``tip`` episodes.

    python benchmarks/liquid_flow.py [--omega 0.25] [--models stream,stream-water]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import CONTAINER, GLASS, target_count

#: Named liquid settings: TaskConfig overrides.
MODELS = {
    "stream": {},
    "stream-water": {"discharge_coefficient": 0.6},
    "stream-cd0.15": {"discharge_coefficient": 0.15},
    "stream-cd0.08": {"discharge_coefficient": 0.08},
    "stream-40x7.5mm": {"n_particles": 40, "particle_radius": 0.0075},
}


def tip_run(
    cfg: TaskConfig,
    omega: float,
    hold_at: float | None = None,
    back_at: float | None = None,
    seconds: float = 8.0,
    seed: int = 0,
    n: int = 2,
):
    """Run ``n`` episodes of a scripted joint-7 tip; returns per-step counts [T, N, 4], time [T],
    the tilt [T] and the CPU seconds."""
    cfg = dataclasses.replace(
        cfg, action_mode="joint_delta", init_tilt=0.0, episode_seconds=seconds
    )
    env = BatchEnv(n, seed=seed, config=cfg, autoreset=False)
    q0 = env.target_q.copy()
    tilt = np.zeros(n)
    back = np.zeros(n, bool)
    counts, tilts = [], []
    need = target_count(cfg)
    t0 = time.process_time()
    for _ in range(cfg.episode_steps):
        out = cfg.n_particles - env.last.counts[:, GLASS]
        if back_at is not None:
            back |= out >= back_at * need
        step = omega * env.control_dt
        tilt = np.where(back, np.maximum(tilt - 2.5 * env.control_dt, 0.0), tilt + step)
        if hold_at is not None:
            tilt = np.minimum(tilt, hold_at)
        q = q0.copy()
        q[:, 6] -= tilt
        env.set_joint_targets(q)
        env.step(np.zeros((n, env.act_dim)))
        counts.append(env.last.counts.copy())
        tilts.append(tilt.copy())
    cpu = time.process_time() - t0
    return (
        np.array(counts),
        (np.arange(cfg.episode_steps) + 1) * env.control_dt,
        np.array(tilts),
        cpu,
    )


def first(mask: np.ndarray, time: np.ndarray) -> np.ndarray:
    """[N] first time each column of ``mask`` [T, N] is true (NaN if never)."""
    idx = np.argmax(mask, axis=0)
    return np.where(mask.any(0), time[idx], np.nan)


def last_rise(series: np.ndarray, time: np.ndarray) -> float:
    """Time of the last step at which ``series`` [T] grew (NaN if it never did)."""
    rises = np.flatnonzero(np.diff(series, prepend=series[0]) > 0)
    return float(time[rises[-1]]) if len(rises) else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omega", type=float, default=0.25)
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--tilts", default="1.2,1.4,1.6,1.8")
    args = ap.parse_args()
    print(
        f"{'model':>20} | first out s | target in s | stream s | final x target | "
        f"stop s | CPU s / sim s | out in 1 s of flow at tilts {args.tilts}"
    )
    for name in args.models.split(","):
        cfg = TaskConfig(**MODELS[name])
        need = target_count(cfg)
        c, t, _, cpu = tip_run(cfg, args.omega, n=args.episodes)
        out = cfg.n_particles - c[..., GLASS]
        t_out = first(out > 0, t)
        t_in = first(c[..., CONTAINER] >= need, t)
        final = c[-1, :, CONTAINER] / (cfg.target_fraction * cfg.n_particles)
        cost = cpu / (args.episodes * t[-1])
        c2, t2, tilt2, _ = tip_run(cfg, args.omega, back_at=0.5, n=args.episodes)
        out2 = cfg.n_particles - c2[..., GLASS]
        back_t = first(np.diff(tilt2, axis=0, prepend=0) < 0, t2)
        last_out = np.array([last_rise(out2[:, i], t2) for i in range(args.episodes)])
        rates = []
        for hold in (float(v) for v in args.tilts.split(",")):
            c3, t3, _, _ = tip_run(cfg, 1.0, hold_at=hold, n=args.episodes)
            out3 = cfg.n_particles - c3[..., GLASS]
            start = first(out3 > 0, t3)
            rate = [
                out3[min(len(t3) - 1, int(np.searchsorted(t3, s + 1.0))), i]
                if np.isfinite(s)
                else 0
                for i, s in enumerate(start)
            ]
            rates.append(f"{np.mean(rate):.1f}")
        print(
            f"{name:>20} | {np.nanmean(t_out):11.2f} | {np.nanmean(t_in):11.2f} | "
            f"{np.nanmean(t_in - t_out):8.2f} | {np.mean(final):14.2f} | "
            f"{np.nanmean(last_out - back_t):6.2f} | {cost:13.3f} | {' '.join(rates)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
