"""Where a run's time went: physics, policy inference, learner, training setup, evaluation,
from the timings the search records (no clock of its own).

Each candidate's ``train_seconds`` is its share of its chunk's training wall time (the chunk's
members train in lockstep) and ``eval_seconds`` its evaluation. Each update row of a member's
training curve (``metrics.parquet``) carries that update's seconds, shared by the chunk:
``rollout_s`` (collecting the rollout), ``physics_s`` (of it, stepping the simulations) and
``learn_s`` (the PPO update). The members of one chunk have identical timing rows, so a chunk
is counted once: its rows are found by their ``wall_s`` (the same floats for every member).
Runs made before those columns existed split training into nothing finer than ``train``.
:func:`split_training` gives every candidate its share of the split (the columns an export
keeps in ``candidates.csv``), :func:`time_breakdown` sums a table's shares into phases.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

#: Phases of :func:`time_breakdown`, in order, with what each one is.
PHASES = {
    "physics": "stepping the env during training rollouts (the MuJoCo simulations, their "
    "measurements and observations)",
    "policy inference": "acting (the policy network) and bookkeeping during rollouts",
    "learner": "the PPO updates (gradient steps)",
    "training setup": "building the envs, compiling, checkpoints (training wall time not in an "
    "update)",
    "training (not split)": "training of candidates whose curves lack the per-update split",
    "evaluation": "the evaluation episodes, their records and features",
}
_SPLIT = ("rollout_s", "physics_s", "learn_s")


#: Per-candidate columns of :func:`split_training`, and the phase each one is.
SPLIT_COLUMNS = {
    "physics_seconds": "physics",
    "inference_seconds": "policy inference",
    "learner_seconds": "learner",
    "setup_seconds": "training setup",
}


def split_training(cands: pd.DataFrame, metrics: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Each finished candidate's share of its chunk's physics, policy inference, learner and
    setup seconds (:data:`SPLIT_COLUMNS`; the chunk's seconds over its members, as
    ``train_seconds`` is), indexed by candidate; NaN where its curve lacks the split."""
    done = cands[cands["status"].isin(["done", "failed"])]
    train = done.set_index("candidate")["train_seconds"].astype(float).fillna(0.0)
    chunks: dict[float, list[str]] = {}
    for cid in train.index:
        m = metrics.get(str(cid))
        if m is not None and len(m) and set(_SPLIT) <= set(m.columns):
            chunks.setdefault(float(m["wall_s"].iloc[-1]), []).append(str(cid))
    out = pd.DataFrame(math.nan, index=train.index, columns=list(SPLIT_COLUMNS))
    for members in chunks.values():
        m = metrics[members[0]]
        rollout, physics, learn = (float(m[c].sum()) for c in _SPLIT)
        setup = max(0.0, float(train[members].sum()) - rollout - learn)
        share = [physics, rollout - physics, learn, setup]
        out.loc[members] = [[v / len(members) for v in share]] * len(members)
    return out


def time_breakdown(cands: pd.DataFrame) -> dict[str, float]:
    """Seconds per phase (:data:`PHASES`) over the finished candidates of ``cands``, whose
    :data:`SPLIT_COLUMNS` (when present, e.g. joined from :func:`split_training`) split their
    ``train_seconds``; training of candidates without them is "training (not split)"."""
    done = cands[cands["status"].isin(["done", "failed"])]
    train = done["train_seconds"].astype(float).fillna(0.0)
    out = dict.fromkeys(PHASES, 0.0)
    out["evaluation"] = float(done["eval_seconds"].astype(float).fillna(0.0).sum())
    split = pd.Series(False, index=done.index)
    if set(SPLIT_COLUMNS) <= set(done.columns):
        split = done[list(SPLIT_COLUMNS)].notna().all(axis=1)
        for col, phase in SPLIT_COLUMNS.items():
            out[phase] = float(done.loc[split, col].astype(float).sum())
    out["training (not split)"] = float(train[~split].sum())
    return out


def breakdown_rows(
    phases: Mapping[str, float], extra: Mapping[str, float] | None = None
) -> pd.DataFrame:
    """A table of the phases (and ``extra`` ones: labelling, recordings, report, other) with
    their seconds, minutes and share of the total; phases of 0 s are left out."""
    allp = {**phases, **(extra or {})}
    total = sum(v for v in allp.values() if math.isfinite(v))
    rows = [
        {
            "phase": k,
            "seconds": v,
            "minutes": v / 60,
            "share %": 100 * v / total if total else math.nan,
        }
        for k, v in allp.items()
        if v
    ]
    return pd.DataFrame(rows, columns=["phase", "seconds", "minutes", "share %"])
