"""A read-only view of a run store (:class:`evorew.search.store.RunStore`) for its readers.

The report, the rerun recordings and the skill catalogue read a run through :class:`RunData`:
the config, the typed candidates table, each candidate's training curve and evaluation
episodes, and the labelling's speed rule. It never writes. Missing optional parts (metrics,
episodes, labels) read as empty; a missing or unreadable run is a
:class:`~evorew.search.store.StoreError` that says what is wrong and what to do.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pandas as pd

from evorew.pour.episode import EpisodeRecord
from evorew.search.store import RunStore, StoreError


class RunData:
    """A run store opened for reading.

    Attributes:
      path: the run directory.
      config: the parsed ``run.json`` (config, mode, versions, commit, created, ...).
      candidates: one row per candidate (``candidates.parquet``, typed as the store types it),
        in planning order.
    """

    def __init__(self, store: RunStore) -> None:
        self._store = store
        self.path: Path = store.path
        self.config: dict[str, Any] = store.meta
        self.candidates: pd.DataFrame = store.candidates()

    def candidate_dir(self, candidate: str) -> Path:
        return self._store.candidate_dir(str(candidate))

    def checkpoint_path(self, candidate: str) -> Path:
        return self._store.checkpoint_path(str(candidate))

    def metrics(self, candidate: str) -> pd.DataFrame:
        """The training curve of ``candidate``; an empty frame if it has none."""
        if not (self.candidate_dir(candidate) / "metrics.parquet").is_file():
            return pd.DataFrame()
        return self._store.load_metrics(str(candidate))

    def episode_paths(self, candidate: str) -> list[Path]:
        """The evaluation record files of ``candidate`` in order; empty if it has none."""
        return self._store.episode_paths(str(candidate))

    def episodes(self, candidate: str) -> list[EpisodeRecord]:
        """The evaluation records of ``candidate`` in order; empty if it has none."""
        return [EpisodeRecord.load(p) for p in self.episode_paths(candidate)]

    def skill_links(self) -> dict[str, dict[str, str]]:
        """Skill library folder -> {candidate: skill id} of the skills exported from the run."""
        return self._store.skill_links()

    def label_rule(self) -> dict[str, Any] | None:
        """The speed rule of the run's labelling (``labels.json``); None when not labelled."""
        return self._store.label_rule()


def load_run(run_dir: str | os.PathLike) -> RunData:
    """Open the run store at ``run_dir`` for reading; :class:`StoreError` if it is missing,
    corrupt or not a run store."""
    return RunData(RunStore.open(run_dir))


__all__ = ["RunData", "StoreError", "load_run"]
