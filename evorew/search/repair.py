"""Rebuild a run's candidates table from its candidate folders (``evorew repair RUN``).

The table (``candidates.parquet``) is an index over the candidate folders: every candidate's
folder holds its own row (``candidate.json``, written before the table row, see
:mod:`evorew.search.store`). When the table is missing or corrupt, :func:`repair` reads the
rows back, re-plans the grid's candidates that never got a folder, rebuilds a row from the
files for a folder without ``candidate.json`` (runs written before it existed) and restores the
labels from ``labels.parquet`` (or labels the run afresh). It never deletes a candidate folder;
a damaged table is kept next to the new one as ``candidates.parquet.damaged-<time>``.

A candidate counts as finished only if its row says so and its files are there (checkpoint,
metrics, features and every evaluation episode for ``done``): anything less is set back to
``pending`` so that ``evorew resume`` retrains it.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evorew.reward import WEIGHT_NAMES
from evorew.search.config import SearchConfig
from evorew.search.store import LABELS_FILE, RunStore, StoreError, read_parquet
from evorew.search.table import make_rows


@dataclasses.dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` found and did.

    Attributes:
      run: the run directory.
      problem: what was wrong with the table ("" when it was intact and left alone).
      counts: status -> number of candidates in the (rebuilt) table.
      from_rows: candidates recovered from their own ``candidate.json``.
      from_files: ids rebuilt from checkpoint, metrics and episodes (no ``candidate.json``).
      replanned: grid candidates re-planned from the config (never started, no folder).
      reset: ids whose row said finished but whose files are incomplete (set to pending).
      labels: how the labels were restored ("" when nothing was labelled).
      backup: where the damaged table was kept, or None.
    """

    run: Path
    problem: str
    counts: dict[str, int] = dataclasses.field(default_factory=dict)
    from_rows: int = 0
    from_files: tuple[str, ...] = ()
    replanned: int = 0
    reset: tuple[str, ...] = ()
    labels: str = ""
    backup: Path | None = None

    def text(self) -> str:
        """A human-readable account, one fact per line."""
        if not self.problem:
            return f"{self.run}: candidates table is intact ({_counts(self.counts)}); nothing to do"
        lines = [
            f"{self.run}: candidates table was {self.problem}; rebuilt it from the candidate "
            f"folders: {_counts(self.counts)}",
            f"  {self.from_rows} from their candidate.json",
        ]
        if self.from_files:
            lines.append(f"  {len(self.from_files)} from their files: {', '.join(self.from_files)}")
        if self.replanned:
            lines.append(f"  {self.replanned} never started, re-planned from the config")
        if self.reset:
            lines.append(f"  set back to pending (files incomplete): {', '.join(self.reset)}")
        if self.labels:
            lines.append(f"  labels: {self.labels}")
        if self.backup:
            lines.append(f"  the damaged table is kept at {self.backup}")
        return "\n".join(lines)


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "no candidates"


def table_problem(run_dir: str | os.PathLike) -> str:
    """What is wrong with the run's candidates table: "" (readable), "missing" or
    "corrupt (<reader error>)"."""
    path = Path(run_dir) / "candidates.parquet"
    if not path.is_file():
        return "missing"
    try:
        df = read_parquet(path, "candidates table")
    except StoreError as e:
        return f"corrupt ({str(e.__cause__ or e)[:200]})"
    if "candidate" not in df or "status" not in df:
        return "corrupt (no candidate/status columns)"
    return ""


def _complete(store: RunStore, cid: str, eval_episodes: int) -> bool:
    """A done candidate's files are all there: checkpoint, metrics, features, every episode."""
    d = store.candidate_dir(cid)
    n_eps = len(list(store.episodes_dir(cid).glob("episode_*.npz")))
    parts = ("checkpoint.npz", "metrics.parquet", "features.parquet")
    return all((d / p).is_file() for p in parts) and n_eps >= eval_episodes


def _checkpoint_header(path: Path) -> dict[str, Any]:
    """Weights and seed from a checkpoint of either backend ({} if unreadable)."""
    from evorew.io import HEADER_KEY, load_npz

    try:
        header, _ = load_npz(path, StoreError, "checkpoint", "")
        return {"weights": header["weights"], "seed": header.get("meta", {}).get("seed", 0)}
    except (StoreError, KeyError, TypeError):
        pass
    try:  # the fake backend's file: plain arrays
        with np.load(path, allow_pickle=False) as z:
            if HEADER_KEY not in z.files and "weights" in z.files:
                return {"weights": z["weights"].tolist(), "seed": int(z["seed"])}
    except (OSError, ValueError, KeyError):
        pass
    return {}


def _row_from_files(store: RunStore, cid: str, planned: dict | None, config: SearchConfig) -> dict:
    """A row for a folder without ``candidate.json``: the plan's fields where the grid plan
    knows the id, weights and seed from the checkpoint otherwise, results from the files."""
    from evorew.pour.episode import RecordError
    from evorew.search.executors import summarise_records

    row: dict[str, Any] = dict(planned or {"candidate": cid, "grid_i": -1, "grid_j": -1})
    m = re.fullmatch(r"gen(\d+)_\d+", cid)
    if m and planned is None:
        row["generation"] = int(m.group(1))
    head = _checkpoint_header(store.checkpoint_path(cid))
    if planned is None and head:
        row.update(zip(WEIGHT_NAMES, map(float, head["weights"]), strict=True))
        row["seed"] = int(head["seed"])
    row["status"] = "pending"
    if head and _complete(store, cid, config.eval_episodes):
        try:
            metrics = store.load_metrics(cid)
            row.update(summarise_records(store.load_episodes(cid)))
        except (StoreError, RecordError, OSError, ValueError):
            return row
        ret = metrics["return"].to_numpy(float) if "return" in metrics else np.zeros(0)
        finite = ret[np.isfinite(ret)]
        row["final_return"] = float(finite[-1]) if len(finite) else float("nan")
        if "env_steps" in metrics and len(metrics):
            row["train_env_steps"] = int(metrics["env_steps"].max())
        row["status"] = "done"
    return row


def rebuild_table(store: RunStore) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The candidates table rebuilt from the folders, and what came from where (the
    :class:`RepairReport` fields ``from_rows``, ``from_files``, ``replanned``, ``reset``)."""
    from evorew.search.plan import plan_grid

    config = SearchConfig.from_saved(store.meta["config"])
    plan: dict[str, tuple[int, dict]] = {}
    if store.meta["mode"] == "grid":
        plan = {r["candidate"]: (i, r) for i, r in enumerate(plan_grid(config)[0])}
    folders = sorted(p.name for p in (store.path / "candidates").glob("*") if p.is_dir())
    found: dict[str, tuple[float, dict]] = {}
    from_files, reset = [], []
    for cid in folders:
        try:
            index, row = store.load_row(cid)
        except StoreError:
            planned = plan.get(cid, (None, None))
            index = planned[0] if planned[0] is not None else len(plan) + len(found)
            row = _row_from_files(store, cid, planned[1], config)
            from_files.append(cid)
        else:
            if row.get("status") == "done" and not _complete(store, cid, config.eval_episodes):
                row = {**row, "status": "pending", "reason": ""}
                reset.append(cid)
            elif row.get("status") == "running":  # an attempt the kill interrupted
                row = {**row, "status": "pending", "reason": ""}
        found[cid] = (float(index), row)
    replanned = 0
    for cid, (i, row) in plan.items():
        if cid not in found:
            found[cid] = (float(i), row)
            replanned += 1
    ordered = [row for _, row in sorted(found.values(), key=lambda x: x[0])]
    table = make_rows(ordered)
    return table, {
        "from_rows": len(folders) - len(from_files),
        "from_files": tuple(from_files),
        "replanned": replanned,
        "reset": tuple(reset),
    }


def _restore_labels(store: RunStore, table: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """Label columns from ``labels.parquet`` (the episode labels), else "" (not labelled)."""
    from evorew.behaviour.labelling import POLICY_COLUMNS
    from evorew.behaviour.model import policy_labels

    if not (store.path / LABELS_FILE).is_file():
        return table, ""
    try:
        episodes = store.episode_labels()
        pol = policy_labels(episodes, by="candidate").set_index("candidate")
    except (StoreError, KeyError, ValueError):
        return table, "labels.parquet is unreadable too: run `evorew label RUN`"
    table = table.copy()
    ids = table["candidate"].astype(str)
    have = ids.isin(pol.index) & (table["status"] == "done")
    for col in POLICY_COLUMNS:
        table.loc[have, col] = [pol.at[c, col] for c in ids[have]]
    return table, f"restored for {int(have.sum())} candidates from labels.parquet"


def repair(run_dir: str | os.PathLike, force: bool = False) -> RepairReport:
    """Rebuild ``RUN/candidates.parquet`` from the candidate folders if it is missing or
    corrupt (or always, with ``force``); returns what was recovered.

    Raises :class:`StoreError` when ``run.json`` itself is missing or corrupt (nothing says
    what the run was) or when another live process drives the run.
    """
    store = RunStore.open(run_dir, check_table=False)
    problem = table_problem(store.path)
    if not problem and not force:
        counts = store.candidates()["status"].value_counts().to_dict()
        return RepairReport(store.path, "", {k: int(v) for k, v in counts.items()})
    with store.driving():
        table, found = rebuild_table(store)
        table, labels = _restore_labels(store, table)
        backup = store.set_aside_table()
        store.write_table(table)
    counts = {s: int((table["status"] == s).sum()) for s in ("done", "failed", "pending")}
    return RepairReport(
        store.path, problem or "rebuilt on request", counts, labels=labels, backup=backup, **found
    )
