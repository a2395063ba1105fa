"""How much faster or slower than the baseline does each policy pour, on the same episodes?

Every policy of a run is evaluated on the same randomised episodes (the search's evaluation
seed: the same liquid amount, discharge and container place in episode i for every policy), and
the liquid alone moves the time to target by up to 2x (the committed quick result's baseline
pours reach the target in 1.76-3.64 s over its 10 episodes). The labeller's speed rule
(:mod:`evorew.behaviour.speed`) compares each episode's time with one reference time, so the
liquid's spread and the policy's speed mix. This pairs them: per policy, the median over the
episodes where both reach the target of ``t / t_baseline`` on the *same* episode (the baseline:
the run's baseline-configuration policies, their median per episode), with the labeller's zones
on the same scale (a ratio within 1/1.1 of 1 is always base, one beyond 1/1.8 always fast).

Reads an exported result folder (``paper_repro/export.py``: ``episodes.csv`` with the
``baseline_config``, ``seed``, ``episode``, ``original_task`` and ``still_pouring`` columns, and
``candidates.csv``); BENCHMARKS.md, session 26.

    python benchmarks/paired_speed.py [paper_repro/results/quick]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.behaviour.speed import ZONE
from evorew.record.paper import spearman

NEED = ("candidate", "seed", "episode", "time_to_target", "original_task", "still_pouring")


def paired(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per policy with a paired episode: ``candidate``, ``pairs`` (episodes where it and
    the baseline both achieve the original task), ``ratio`` (median t / t_baseline over them),
    ``ratio_lo`` / ``ratio_hi`` (their quartiles) and ``t_median`` (its own median time).
    ValueError when the table lacks a column or holds no baseline pour."""
    missing = [c for c in (*NEED, "baseline_config") if c not in episodes]
    if missing:
        raise ValueError(f"the episodes table lacks {missing}: export the run again")
    ok = episodes["original_task"].astype(bool) & ~episodes["still_pouring"].astype(bool)
    ok &= np.isfinite(episodes["time_to_target"].astype(float))
    pours = episodes[ok]
    base = pours[pours["baseline_config"].astype(bool)]
    if not len(base):
        raise ValueError("no episode of the baseline configuration achieves the original task")
    ref = base.groupby(["seed", "episode"])["time_to_target"].median().rename("t_ref")
    both = pours.join(ref, on=["seed", "episode"], how="inner")
    both = both.assign(r=both["time_to_target"] / both["t_ref"])
    g = both.groupby("candidate")
    return pd.DataFrame(
        {
            "pairs": g.size(),
            "ratio": g["r"].median(),
            "ratio_lo": g["r"].quantile(0.25),
            "ratio_hi": g["r"].quantile(0.75),
            "t_median": g["time_to_target"].median(),
        }
    ).reset_index()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result", nargs="?", default="paper_repro/results/quick", type=Path)
    args = ap.parse_args(argv)
    files = [args.result / "episodes.csv", args.result / "candidates.csv"]
    if not all(f.is_file() for f in files):
        raise SystemExit(
            f"error: {args.result} has no episodes.csv and candidates.csv: give a folder that "
            "paper_repro/export.py wrote"
        )
    episodes, cands = (pd.read_csv(f, keep_default_na=False, na_values=[""]) for f in files)
    try:
        df = paired(episodes)
    except ValueError as e:
        raise SystemExit(f"error: {args.result}: {e}") from None
    cols = [c for c in ("candidate", "w_t", "w_e", "label") if c in cands]
    df = cands[cols].merge(df, on="candidate", how="inner")
    pd.set_option("display.width", 200)
    print(df.round(3).to_string(index=False))
    print(
        f"\nlabeller's zones on this scale: always fast below {1 / ZONE[1]:.2f}, base within "
        f"{1 / ZONE[0]:.2f}-{ZONE[0]:.2f}, always slow above {ZONE[1]:.2f} "
        "(in between: the widest gap of the run's times)"
    )
    if "w_t" in df:
        by = df.groupby("w_t")["ratio"].agg(["median", "min", "max", "size"])
        for wt, r in by.iterrows():
            print(
                f"w_t {wt:8.3g} s: {int(r['size'])} policies, paired ratio median "
                f"{r['median']:.2f} ({r['min']:.2f}-{r['max']:.2f})"
            )
        print(f"Spearman(w_t, paired ratio) {spearman(df.w_t, df.ratio):+.2f} over {len(df)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
