"""What does the paper's reward charge for moving the glass after the pour?

The rubric's *at rest* check (``evorew.behaviour.rubric``) asks that a finished pour hold the
glass still or put it back. This benchmark asks whether the reward ``R = exp(-t / w_t) w_a A -
w_e E`` asks the same. Every simulation runs one scripted pour on the same randomised episode.
It tips the glass to a pre-tilt short of the flow, tilts on at 0.6 rad/s and tips back to
0.3 rad once the scale's display reaches ``--stop`` x the target. From 5 s on, with the flow
stopped, each simulation moves the glass in one way: it holds it still, it creeps the tilt
forward (as learnt policies that fail *at rest* do), it waves the tilt, or it swings the glass
sideways. Each motion gets the same accuracy, because no liquid leaves after the pour.

Prints per motion: the effort over the closing 5 s, and the accuracy earned after 5 s. Then,
for each weight pair, the return the motion gives up against holding still, as a share of
what the pour's accuracy earns (``exp(-t / w_t) w_a A`` summed). That share is all the
reward charges for the motion.

    python benchmarks/post_pour_motion.py [--seed 7] [--stop 0.6] [--w-t 1,10,100] [--w-e 0.5,1]
"""

from __future__ import annotations

import argparse

import numpy as np

from evorew.pour import actions
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.reward import RewardWeights, reward

REST_TILT = 0.3
PRE_TILT = 1.0
PACE = 0.6
START = 5.0


def motion(name: str, s: float) -> tuple[float, float]:
    """(tilt, x offset) of motion ``name`` at ``s`` seconds after :data:`START`."""
    return {
        "still": (REST_TILT, 0.0),
        "creep +0.9 rad in 5 s": (REST_TILT + 0.9 * s / 5, 0.0),
        "tilt 0.5 Hz +-0.4 rad": (REST_TILT + 0.4 * np.sin(np.pi * s), 0.0),
        "tilt 1 Hz +-0.4 rad": (REST_TILT + 0.4 * np.sin(2 * np.pi * s), 0.0),
        "swing 1 Hz +-5 cm": (REST_TILT, 0.05 * np.sin(2 * np.pi * s)),
    }[name]


MOTIONS = (
    "still",
    "creep +0.9 rad in 5 s",
    "tilt 0.5 Hz +-0.4 rad",
    "tilt 1 Hz +-0.4 rad",
    "swing 1 Hz +-5 cm",
)


def run(config: TaskConfig, seed: int, stop: float) -> dict[str, np.ndarray]:
    """Per-step reward terms [T, M, 3] of every motion, on episode ``seed``."""
    n = len(MOTIONS)
    env = BatchEnv(n, seed=np.full(n, seed), config=config, autoreset=False)
    dt = config.control_dt
    tilt, back = np.zeros(n), np.zeros(n, bool)
    terms = []
    for k in range(config.episode_steps):
        t = (k + 1) * dt
        back |= env.scale_display >= stop
        tilt = np.where(back, REST_TILT, np.where(tilt < PRE_TILT, PRE_TILT, tilt + PACE * dt))
        pose = np.zeros((n, 6))
        if t > START:
            late = np.array([motion(m, t - START) for m in MOTIONS])
            tilt = np.where(back, late[:, 0], tilt)
            pose[:, 0] = np.where(back, late[:, 1], 0.0)
        pose[:, 3] = tilt
        _, step_terms, _, _ = env.step(actions.action_from_pose(pose, config))
        terms.append(step_terms)
    if not back.all():
        raise RuntimeError(f"a pour never reached {stop} x the target; lower --stop")
    return {"terms": np.stack(terms), "fill": env.last.fraction.copy()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7, help="the episode every motion shares")
    ap.add_argument("--stop", type=float, default=0.6, help="turn back at this display")
    ap.add_argument("--w-t", default="1,10,100")
    ap.add_argument("--w-e", default="0.5,1")
    args = ap.parse_args()
    config = TaskConfig()
    r = run(config, args.seed, args.stop)
    terms = r["terms"]
    t = (np.arange(config.episode_steps) + 1) * config.control_dt
    late = t > START
    print(f"episode seed {args.seed}, turn back at display {args.stop}, fill {r['fill'][0]:.2f} x")
    print("motion after 5 s       | effort 5-10 s | vs still | accuracy after 5 s")
    still = terms[late, 0, 2].sum()
    for i, m in enumerate(MOTIONS):
        e = terms[late, i, 2].sum()
        print(
            f"{m:22s} | {e:13.4f} | {100 * (e / still - 1):+7.2f} % | "
            f"{terms[late, i, 0].sum():+.4f}"
        )
    print("\nreturn given up against holding still, % of the pour's accuracy return")
    print(" w_t   w_e | " + " | ".join(f"{m:>21s}" for m in MOTIONS[1:]))
    for wt in (float(v) for v in args.w_t.split(",")):
        for we in (float(v) for v in args.w_e.split(",")):
            w = RewardWeights(w_t=wt, w_e=we).as_array()
            ret = reward(terms[..., 0], terms[..., 1], terms[..., 2], w).sum(0)
            earned = reward(terms[..., 0, 0], terms[..., 0, 1], 0.0, w).sum()
            lost = 100 * (ret[0] - ret[1:]) / earned
            print(f"{wt:4.0f} {we:5.2f} | " + " | ".join(f"{v:20.2f}%" for v in lost))


if __name__ == "__main__":
    main()
