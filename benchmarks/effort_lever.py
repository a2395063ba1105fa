"""Does a learnt policy answer the effort weight with where it waits? Per policy of a run.

On the pour the effort term counts the arm's own weight (``TaskConfig.effort_gravity``), so
its lever is where the glass is held once the pour is over: at the back of the command's box
holding costs about half what it costs at home (``benchmarks/reward_optimum.py`` prints the
table). This reads a run's evaluation episodes and prints, per policy, where the glass mouth
waits in each episode's last ``--tail`` seconds (mean position relative to the start, median
over the episodes), the effort of that tail and of the whole episode (mean over episodes),
then the rank correlations with w_e over the run's policies (BENCHMARKS.md, session 24).

    python benchmarks/effort_lever.py RUN [--tail 3]
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from evorew.record.paper import spearman
from evorew.search.store import RunStore


def parked(store: RunStore, tail_s: float = 3.0) -> pd.DataFrame:
    """One row per done policy: ``candidate``, ``w_t``, ``w_e``, ``label`` (when labelled),
    ``x``, ``z`` (m, where the glass mouth waits in the last ``tail_s``), ``tail_effort`` and
    ``effort`` (the effort term summed over that tail and over the episode)."""
    table = store.candidates()
    rows = []
    for r in table[table["status"] == "done"].itertuples():
        recs = store.load_episodes(r.candidate)
        if not recs:
            continue
        n = max(1, int(round(tail_s / float(np.median(np.diff(recs[0].time))))))
        rows.append(
            {
                "candidate": r.candidate,
                "w_t": float(r.w_t),
                "w_e": float(r.w_e),
                "label": getattr(r, "label", ""),
                "x": float(np.median([rec.ee_pos[-n:, 0].mean() for rec in recs])),
                "z": float(np.median([rec.ee_pos[-n:, 2].mean() for rec in recs])),
                "tail_effort": float(np.mean([rec.effort[-n:].sum() for rec in recs])),
                "effort": float(np.mean([rec.effort.sum() for rec in recs])),
            }
        )
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run directory (evorew grid / paper_repro/run.py --out)")
    ap.add_argument("--tail", type=float, default=3.0, help="seconds at the episode's end")
    args = ap.parse_args()
    df = parked(RunStore.open(args.run), args.tail)
    if not len(df):
        raise SystemExit(f"{args.run} has no done policy with evaluation episodes")
    pd.set_option("display.width", 200)
    print(df.round(3).to_string(index=False))
    print(
        f"\nover {len(df)} policies: Spearman(w_e, parked x) {spearman(df.w_e, df.x):+.2f}, "
        f"Spearman(w_e, effort of the last {args.tail:g} s) "
        f"{spearman(df.w_e, df.tail_effort):+.2f}, Spearman(w_e, episode effort) "
        f"{spearman(df.w_e, df.effort):+.2f}"
    )


if __name__ == "__main__":
    main()
