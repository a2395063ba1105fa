"""The candidates table of a run: its columns and their types, the statuses a candidate passes
through, and typed frames of it. :class:`evorew.search.store.RunStore` stores it
(``RUN/candidates.parquet``) and every row as it changes."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

STATUSES = ("pending", "running", "done", "failed")

#: Candidate columns and their dtypes (label columns are filled by the behaviour layer;
#: ``novelty``/``archived`` are the search's own bookkeeping; ``baseline`` marks the candidates
#: the planner made with the configured baseline weights, the speed reference of the labels).
COLUMNS: dict[str, Any] = {
    "candidate": "str",
    "w_a": "float64",
    "w_t": "float64",
    "w_e": "float64",
    "seed": "int64",
    "parent": "str",
    "generation": "int64",
    "grid_i": "int64",
    "grid_j": "int64",
    "init": "str",
    "baseline": "bool",
    "status": "str",
    "reason": "str",
    "train_env_steps": "int64",
    "train_seconds": "float64",
    "eval_seconds": "float64",
    "final_return": "float64",
    "poured_mean": "float64",
    "spilled_mean": "float64",
    "time_to_target_mean": "float64",
    "eval_return_mean": "float64",
    "sampled_poured_mean": "float64",
    "sampled_return_mean": "float64",
    "novelty": "float64",
    "archived": "bool",
    "label": "str",
    "label_class": "str",
    "label_agreement": "float64",
    "label_explanation": "str",
}
#: Columns that depend on wall-clock timing (excluded when comparing runs).
TIMING_COLUMNS = ("train_seconds", "eval_seconds")
_DEFAULTS = {"str": "", "float64": np.nan, "int64": 0, "bool": False}


def empty_table() -> pd.DataFrame:
    """A candidates table without rows."""
    return typed(pd.DataFrame({c: pd.Series(dtype=t) for c, t in COLUMNS.items()}))


def make_rows(rows: list[Mapping[str, Any]]) -> pd.DataFrame:
    """A candidates table from partial row dicts; unspecified columns get their defaults."""
    full = [{c: r.get(c, _DEFAULTS[t]) for c, t in COLUMNS.items()} for r in rows]
    return typed(pd.DataFrame(full, columns=list(COLUMNS)))


def typed(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with every :data:`COLUMNS` column (missing ones at their defaults) of its type, in
    that order, followed by any other columns; the index reset."""
    for c, t in COLUMNS.items():
        if c not in df:
            df[c] = _DEFAULTS[t]
        if t == "str":
            if df[c].dtype != object or df[c].map(type).ne(str).any():
                df[c] = df[c].astype(str)
        elif df[c].dtype != t:
            df[c] = df[c].astype(t)
    extra = [c for c in df.columns if c not in COLUMNS]
    return df[list(COLUMNS) + extra].reset_index(drop=True)
