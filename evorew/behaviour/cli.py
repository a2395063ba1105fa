"""``evorew label RUN``: label every done candidate of a run store from its evaluation episodes.

Writes ``label``, ``label_class``, ``label_agreement`` and ``label_explanation`` into
``RUN/candidates.parquet``, one row per episode into ``RUN/labels.parquet`` and the speed rule
(which reference named the pours fast / base / slow, and the references skipped) into
``RUN/labels.json`` (all atomically, under the run's lock), and prints the counts per label and
class.

The candidates the planner made with the run's baseline weights (the grid's centre, explore's
generation-0 baseline) are the baseline configuration whose pours are the speed reference
(:mod:`evorew.behaviour.reference`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from evorew.behaviour.cluster import METHODS
from evorew.behaviour.labelling import summary
from evorew.behaviour.model import LabelModel
from evorew.pipeline import label_run
from evorew.search.store import StoreError


def cmd_label(args: argparse.Namespace) -> int:
    """Handler of ``evorew label``."""
    try:
        model = LabelModel.load(args.model) if args.model else None
        fit = {"method": args.method, "k": args.k, "seed": args.seed}
        fit["reference"] = args.baseline_time
        cands, episodes, model = label_run(args.run, model=model, **({} if model else fit))
    except (StoreError, ValueError) as e:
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
