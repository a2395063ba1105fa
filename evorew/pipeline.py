"""What every run finishes with: label its policies, write its rerun recordings and its report.

``evorew grid | explore | resume`` and ``evorew demo`` all end in :func:`finish_run`;
:func:`run_pipeline` is search and finish in one call (the demo, ``paper_repro/run.py``).
Every step reads the run store (episode records, metrics) and never re-simulates; the labels
are written through the store, under its lock (:meth:`evorew.search.store.RunStore.driving`).
"""

from __future__ import annotations

import datetime
import os
import time
from pathlib import Path
from typing import Any

import pandas as pd

from evorew.behaviour.labelling import (
    candidate_features,
    label_episodes,
    policy_columns,
    speed_summary,
    summary,
)
from evorew.behaviour.model import LabelModel
from evorew.config import ConfigError
from evorew.search.config import SearchConfig
from evorew.search.plan import baseline_mask
from evorew.search.store import RunStore
from evorew.versions import source_commit


def _baseline(store: RunStore, cands: pd.DataFrame) -> set[str]:
    """Ids of the run's baseline configuration: the planner's ``baseline`` column (for tables
    written before it existed, the planner's rule applied to their grid indices and ids)."""
    mark = cands["baseline"].to_numpy(bool)
    if not mark.any():
        try:
            config = SearchConfig.from_saved(store.meta["config"])
        except ConfigError:  # not a config this evorew plans: no baseline to find
            return set()
        mark = baseline_mask(config, store.meta["mode"], cands)
    return set(cands.loc[mark, "candidate"].astype(str))


def _features(store: RunStore) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    cands = store.candidates()
    done = [str(c) for c in cands.loc[cands["status"] == "done", "candidate"]]
    records = [(cid, store.load_episodes(cid)) for cid in done]
    feats = candidate_features(records, _baseline(store, cands))
    return cands, feats, [cid for cid, recs in records if not recs]


def run_features(run: str | os.PathLike) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """(candidates table, episode features of all done candidates, ids of done candidates
    without episodes) of the run store at ``run``; see
    :func:`evorew.behaviour.labelling.candidate_features` for the feature table's columns."""
    return _features(RunStore.open(run))


def label_run(
    run: str | os.PathLike, model: LabelModel | None = None, **fit_kwargs: Any
) -> tuple[pd.DataFrame, pd.DataFrame, LabelModel | None]:
    """Label a run store in place; returns (candidates, episode labels, the model used).

    ``model`` applies a saved label model; otherwise one is fitted on this run's episodes
    (``fit_kwargs`` go to :func:`evorew.behaviour.model.fit_label_model`; ``None`` is
    returned as model when every episode is still pouring). Candidates not done, or done
    without episodes, get empty labels. Writes ``labels.parquet``, ``labels.json`` and the label
    columns of ``candidates.parquet`` (:meth:`RunStore.write_labels`) while holding the run's
    lock: :class:`~evorew.search.store.StoreError` if another process drives the run.
    """
    store = RunStore.open(run)
    with store.driving():
        cands, feats, _ = _features(store)
        episodes, model = label_episodes(feats, model, **fit_kwargs)
        made = {  # which labeller made these labels, and when (a run is labelled again later)
            "labelled": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "commit": source_commit(),
        }
        store.write_labels(
            episodes,
            policy_columns(cands["candidate"], episodes),
            {**speed_summary(model), **made},
        )
    return store.candidates(), episodes, model


def renderable(run_dir: str | os.PathLike, config: SearchConfig | None = None) -> bool:
    """Whether the run's episodes can be rendered as storyboards: not for the fake backend
    (its records are synthetic). ``config`` is a new run's config; else run.json's is read."""
    if config is not None:
        return config.backend != "fake"
    return RunStore.open(run_dir, check_table=False).meta["config"].get("backend", "ppo") != "fake"


def finish_run(
    run_dir: str | os.PathLike, storyboards: bool | None = None, live: Any = None
) -> dict:
    """Label a run's policies, write its rerun recordings and its report; returns timings (s).

    ``storyboards``: draw a rendered storyboard above each skill figure of the report (default:
    when the run's records come from the real task, see :func:`renderable`). ``live`` (an
    :class:`evorew.record.live.LiveStream`) receives the labels.
    """
    from evorew.pour.render import storyboard
    from evorew.record.recordings import write_run_recordings
    from evorew.record.report import write_report

    run_dir = Path(run_dir)
    if storyboards is None:
        storyboards = renderable(run_dir)
    times = {}
    t0 = time.perf_counter()
    cands, episodes, _ = label_run(run_dir)
    print(summary(cands, episodes))
    if live is not None:
        live.labels(cands)
    times["label"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_run_recordings(run_dir, verbose=False)
    times["record"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = write_report(run_dir, storyboard=storyboard if storyboards else None)
    times["report"] = time.perf_counter() - t0
    print(f"report: {report.with_suffix('.html')} | recordings: {run_dir / 'recordings'}/")
    return times


def run_pipeline(
    run_dir: str | os.PathLike,
    config: SearchConfig | None = None,
    resume: bool = False,
    storyboards: bool = True,
    **resume_kwargs: Any,
) -> dict:
    """Search (grid) -> label -> recordings -> report for ``run_dir``; returns timings (s).

    Args:
      run_dir: the run directory.
      config: the ``SearchConfig`` of a new grid run (ignored when resuming).
      resume: continue the run already in ``run_dir`` (:func:`evorew.search.loop.resume`).
      storyboards: draw a rendered storyboard above each skill figure of the report (needs
        records of the real task; the fake backend's records cannot be rendered).
      resume_kwargs: passed to :func:`evorew.search.loop.resume` (``budget``, ``executor``,
        ``address``, ...).
    """
    from evorew.search import loop
    from evorew.search.progress import Progress

    run_dir = Path(run_dir)
    t0 = time.perf_counter()
    progress = Progress(run_dir, total=0)
    try:
        if resume:
            store = loop.resume(run_dir, live=progress, **resume_kwargs)
        else:
            store = loop.run_grid(config, run_dir, live=progress)
    finally:
        progress.close()
    times = {"search": time.perf_counter() - t0}
    stop = store.meta.get("last_stop", "complete")
    if stop != "complete":
        print(f"stopped ({stop}): {progress.line()}; run the same command again to go on")
    times.update(finish_run(run_dir, storyboards))
    return times
