"""The skills a run found: one entry per distinct label, its policies best first.

Reads the run store only (``candidates.parquet`` with the label columns that ``evorew label``
writes); ranks the done policies within each label by the label's agreement, then by the task
score (credited poured fraction minus spilled fraction), then by time to target.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from evorew.record.run_data import load_run
from evorew.search.novelty import task_score

#: Columns of :func:`run_skills`.
COLUMNS = (
    "label",
    "rank",
    "candidate",
    "label_class",
    "label_agreement",
    "label_explanation",
    "w_a",
    "w_t",
    "w_e",
    "seed",
    "time_to_target_mean",
    "poured_mean",
    "spilled_mean",
    "score",
)


class SkillError(ValueError):
    """A run has no skills to list or export, or a skill folder is unusable; the message says
    what is wrong and what to do."""


def run_skills(run_dir: str | os.PathLike) -> pd.DataFrame:
    """One row per labelled done policy of the run (:data:`COLUMNS`), grouped by label (labels
    by their best policy's score), best first within each label (``rank`` 1, 2, ...).

    Raises :class:`SkillError` when no done policy is labelled (run ``evorew label RUN``).
    """
    run = load_run(run_dir)
    t = run.candidates
    if "label" not in t or "status" not in t:
        raise SkillError(f"{run.path} is not labelled; run `evorew label {run.path}` first")
    t = t[(t["status"] == "done") & (t["label"].fillna("").astype(str) != "")].copy()
    if not len(t):
        raise SkillError(
            f"{run.path} has no labelled policy (none done, or not labelled yet): run "
            f"`evorew label {run.path}` after the run has finished candidates"
        )
    t["score"] = task_score(t["poured_mean"].to_numpy(float), t["spilled_mean"].to_numpy(float))
    t["label_agreement"] = t["label_agreement"].astype(float).fillna(0.0)
    ttt = t["time_to_target_mean"].astype(float).fillna(np.inf)
    t = t.assign(_ttt=ttt).sort_values(
        ["label_agreement", "score", "_ttt", "candidate"], ascending=[False, False, True, True]
    )
    t["rank"] = t.groupby("label").cumcount() + 1
    best = t[t["rank"] == 1].set_index("label")["score"]
    t["_label_score"] = t["label"].map(best)
    t = t.sort_values(["_label_score", "label", "rank"], ascending=[False, True, True])
    return t[list(COLUMNS)].reset_index(drop=True)


def format_skills(skills: pd.DataFrame) -> str:
    """A human-readable listing of :func:`run_skills`: a heading per label, one line per policy."""
    lines = []
    for label, g in skills.groupby("label", sort=False):
        first = g.iloc[0]
        lines.append(
            f"{label} [{first['label_class']}]: {len(g)} "
            f"polic{'y' if len(g) == 1 else 'ies'} - {first['label_explanation']}"
        )
        for r in g.itertuples():
            ttt = (
                "-" if not np.isfinite(r.time_to_target_mean) else f"{r.time_to_target_mean:.2f} s"
            )
            lines.append(
                f"  {r.rank}. {r.candidate}: w_t {r.w_t:.3g}, w_e {r.w_e:.3g}, seed {r.seed}; "
                f"agreement {r.label_agreement:.2f}, time to target {ttt}, poured "
                f"{r.poured_mean:.2f}, spilled {r.spilled_mean:.2f}"
            )
    return "\n".join(lines)
