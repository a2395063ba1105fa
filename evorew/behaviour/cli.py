"""``evorew label RUN``: label every done candidate of a run store from its evaluation episodes.

Writes ``label``, ``label_class``, ``label_agreement`` and ``label_explanation`` into
``RUN/candidates.parquet``, one row per episode into ``RUN/labels.parquet`` and the speed rule
(which reference named the pours fast / base / slow, and the references skipped) into
``RUN/labels.json`` (all atomically), and prints the counts per label and class.

The candidates trained under the run's configured baseline weights (``run.json``'s
``config.baseline``: the grid's centre, explore's generation-0 baseline) are the baseline
configuration whose pours are the speed reference (:mod:`evorew.behaviour.reference`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.behaviour.cluster import METHODS
from evorew.behaviour.features import features
from evorew.behaviour.model import LabelModel, fit_label_model, label, policy_labels
from evorew.behaviour.reference import BASELINE_COLUMN
from evorew.io import atomic_write_bytes, atomic_write_path
from evorew.pour.episode import load_records

POLICY_COLUMNS = ("label", "label_class", "label_agreement", "label_explanation")
#: The mutated weights that identify a candidate's configuration, and the tolerance of the match.
WEIGHT_COLUMNS, WEIGHT_ATOL = ("w_t", "w_e"), 1e-9


def write_parquet(df: pd.DataFrame, path: Path) -> Path:
    """Write ``df`` to ``path`` atomically (temp file in the same folder, then rename)."""
    return atomic_write_path(path, lambda tmp: df.to_parquet(tmp, index=False))


def baseline_candidates(cands: pd.DataFrame, run_json: dict) -> set[str]:
    """Ids of the candidates whose mutated weights equal the run's configured baseline
    (``run_json["config"]["baseline"]``); empty when the run or the table lacks them."""
    base = run_json.get("config", {}).get("baseline")
    if not isinstance(base, dict) or not all(c in cands and c in base for c in WEIGHT_COLUMNS):
        return set()
    same = np.ones(len(cands), bool)
    for c in WEIGHT_COLUMNS:
        same &= np.isclose(cands[c].astype(float), float(base[c]), rtol=0, atol=WEIGHT_ATOL)
    return set(cands.loc[same, "candidate"].astype(str))


def run_features(run: Path) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """(candidates table, episode features of all done candidates, ids of done candidates
    without episodes). The ``candidate`` column of the features is the candidate id; the
    ``baseline_config`` column marks the episodes of :func:`baseline_candidates`, and
    ``features.attrs["task"]`` holds the task config of the first episode (or None)."""
    path = run / "candidates.parquet"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: is {run} a run store (made by `evorew search`)?"
        )
    cands = pd.read_parquet(path)
    for col in ("candidate", "status"):
        if col not in cands:
            raise ValueError(f"{path} has no {col!r} column; it is not a candidates table")
    run_json = run / "run.json"
    base = (
        baseline_candidates(cands, json.loads(run_json.read_text()))
        if run_json.is_file()
        else set()
    )
    tables, empty, task = [], [], None
    for cid in cands.loc[cands["status"] == "done", "candidate"].astype(str):
        episodes = run / "candidates" / cid / "episodes"
        records = load_records(episodes) if episodes.is_dir() else []
        if not records:
            empty.append(cid)
            continue
        df = features(records)
        df["candidate"] = cid
        df[BASELINE_COLUMN] = cid in base
        task = task or records[0].meta.get("task")
        tables.append(df)
    feats = pd.concat(tables, ignore_index=True) if tables else features([])
    feats.attrs["task"] = task
    return cands, feats, empty


def label_run(
    run: str | os.PathLike,
    model: LabelModel | None = None,
    **fit_kwargs,
) -> tuple[pd.DataFrame, pd.DataFrame, LabelModel | None]:
    """Label a run store in place; returns (candidates, episode labels, the model used).

    ``model`` applies a saved label model; otherwise one is fitted on this run's episodes
    (``fit_kwargs`` go to :func:`fit_label_model`, with the run's task so the shipped
    baseline's measurement can be checked against it; ``None`` is returned as model when every
    episode is still pouring). Candidates not done, or done without episodes, get empty labels.
    """
    run = Path(run)
    cands, feats, _ = run_features(run)
    if model is None and len(feats) and not feats["still_pouring"].all():
        model = fit_label_model(feats, **{"task": feats.attrs.get("task"), **fit_kwargs})
    episodes = label(feats, model=model)
    pol = policy_labels(episodes, by="candidate").set_index("candidate")
    cands = cands.copy()
    ids = cands["candidate"].astype(str)
    for col in POLICY_COLUMNS:
        default = np.nan if col == "label_agreement" else ""
        cands[col] = [pol.at[c, col] if c in pol.index else default for c in ids]
    cands["label_agreement"] = cands["label_agreement"].astype(float)
    write_parquet(episodes, run / "labels.parquet")
    write_parquet(cands, run / "candidates.parquet")
    write_speed(run, model)
    return cands, episodes, model


def write_speed(run: Path, model: LabelModel | None) -> Path:
    """Write ``RUN/labels.json``: the speed rule (``speed``: reference seconds, source,
    detail, fast / slow boundaries) and ``reference_notes`` (the references skipped)."""
    info = model.info if model is not None else {}
    data = {
        "speed": model.speed.to_dict() if model is not None else None,
        "speed_rule": model.speed.describe() if model is not None else "no label model",
        "reference_notes": info.get("reference_notes", []),
        "n_original": info.get("n_original"),
    }
    return atomic_write_bytes(run / "labels.json", (json.dumps(data, indent=1) + "\n").encode())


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


def cmd_label(args: argparse.Namespace) -> int:
    """Handler of ``evorew label``."""
    try:
        model = LabelModel.load(args.model) if args.model else None
        fit = {"method": args.method, "k": args.k, "seed": args.seed}
        fit["reference"] = args.baseline_time
        cands, episodes, model = label_run(args.run, model=model, **({} if model else fit))
    except (FileNotFoundError, ValueError) as e:
        print(f"evorew label: {e}", file=sys.stderr)
        return 2
    print(summary(cands, episodes))
    if model is not None:
        print(f"speed: {model.speed.describe()}")
    if args.save_model:
        if model is None:
            print("evorew label: no model to save (every episode still pouring)", file=sys.stderr)
            return 2
        print(f"saved label model to {model.save(args.save_model)}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``label`` command to an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "label",
        help="label the behaviour of every done candidate of a run",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run", type=Path, help="run store directory (holds candidates.parquet)")
    p.add_argument("--model", type=Path, help="apply this saved label model instead of fitting")
    p.add_argument("--save-model", type=Path, help="save the label model used to this path")
    p.add_argument("--method", choices=METHODS, default="gmm", help="clusterer (default gmm)")
    p.add_argument("--k", type=int, default=None, help="number of clusters (default: chosen)")
    p.add_argument("--seed", type=int, default=0, help="clustering seed")
    p.add_argument(
        "--baseline-time",
        type=float,
        default=None,
        help="time to target of a base pour, s (default: the baseline configuration's pours, "
        "else the shipped baseline policy's, else the run's median pour)",
    )
    p.set_defaults(func=cmd_label)
    return p
