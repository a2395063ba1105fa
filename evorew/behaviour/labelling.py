"""Label a run's policies from their evaluation episodes: features, a label model, one label
per policy, and the rule the pours were named by.

Pure functions of tables and records; reading and writing the run store is the caller's
(:func:`evorew.pipeline.label_run` wires them to :class:`evorew.search.store.RunStore`).
A run's baseline configuration (the candidates the planner marks ``baseline``) gives the speed
reference of its pours (:mod:`evorew.behaviour.reference`).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable

import numpy as np
import pandas as pd

from evorew.behaviour.features import features
from evorew.behaviour.model import LabelModel, fit_label_model, label, policy_labels
from evorew.behaviour.reference import BASELINE_COLUMN
from evorew.pour.episode import EpisodeRecord

#: The per-policy label columns of a run's candidates table.
POLICY_COLUMNS = ("label", "label_class", "label_agreement", "label_explanation")


def candidate_features(
    records: Iterable[tuple[str, list[EpisodeRecord]]], baseline: Collection[str] = ()
) -> pd.DataFrame:
    """Episode features of each (candidate id, its evaluation records), with a ``candidate``
    column and the ``baseline_config`` column marking the candidates in ``baseline``;
    ``attrs["task"]`` holds the task config of the first episode (or None)."""
    tables, task = [], None
    for cid, recs in records:
        if not recs:
            continue
        df = features(recs)
        df["candidate"] = cid
        df[BASELINE_COLUMN] = cid in baseline
        task = task or recs[0].meta.get("task")
        tables.append(df)
    feats = pd.concat(tables, ignore_index=True) if tables else features([])
    feats.attrs["task"] = task
    return feats


def label_episodes(
    feats: pd.DataFrame, model: LabelModel | None = None, **fit_kwargs
) -> tuple[pd.DataFrame, LabelModel | None]:
    """(episode labels, the model used) of a feature table from :func:`candidate_features`.

    ``model`` applies a saved label model; otherwise one is fitted on these episodes
    (``fit_kwargs`` go to :func:`fit_label_model`, with the episodes' task so the shipped
    baseline's measurement can be checked against it); the model is None when every episode
    is still pouring (all are then excluded)."""
    if model is None and len(feats) and not feats["still_pouring"].all():
        model = fit_label_model(feats, **{"task": feats.attrs.get("task"), **fit_kwargs})
    return label(feats, model=model), model


def policy_columns(
    candidates: Iterable[str], episodes: pd.DataFrame
) -> dict[str, dict[str, object]]:
    """Candidate id -> its :data:`POLICY_COLUMNS` (the majority label of its episodes, see
    :func:`policy_labels`), for every id of ``candidates``; candidates without labelled
    episodes get empty labels (agreement NaN)."""
    pol = policy_labels(episodes, by="candidate").set_index("candidate")
    empty = {c: (np.nan if c == "label_agreement" else "") for c in POLICY_COLUMNS}
    out = {}
    for cid in map(str, candidates):
        if cid in pol.index:
            row = {c: pol.at[cid, c] for c in POLICY_COLUMNS}
            out[cid] = {**row, "label_agreement": float(row["label_agreement"])}
        else:
            out[cid] = dict(empty)
    return out


def speed_summary(model: LabelModel | None) -> dict:
    """The labelling's speed rule, as ``RUN/labels.json`` holds it: ``speed`` (reference
    seconds, source, detail, fast / slow boundaries), ``speed_rule`` (one line),
    ``reference_notes`` (the references skipped, and why) and ``n_original``."""
    info = model.info if model is not None else {}
    return {
        "speed": model.speed.to_dict() if model is not None else None,
        "speed_rule": model.speed.describe() if model is not None else "no label model",
        "reference_notes": info.get("reference_notes", []),
        "n_original": info.get("n_original"),
    }


def summary(cands: pd.DataFrame, episodes: pd.DataFrame) -> str:
    """Human-readable counts of policies per label and class, and of excluded episodes."""
    done = cands[cands["label"].astype(str) != ""]
    lines = [f"labelled {len(done)} candidates from {len(episodes)} episodes"]
    if len(episodes):
        lines.append(f"  episodes excluded (still pouring): {int(episodes['excluded'].sum())}")
    for title, col in (("label", "label"), ("class", "label_class")):
        lines.append(f"per {title}:")
        for name, n in done[col].value_counts().sort_index().items():
            lines.append(f"  {name:<14} {n}")
    return "\n".join(lines)
