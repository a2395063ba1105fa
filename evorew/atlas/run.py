"""The atlas's run directory: an ordinary evorew run (mode ``atlas``) plus the atlas itself.

::

    RUN/run.json                 mode "atlas"; config: the search part, atlas: the settings,
                                 atlas_env_steps / atlas_train_seconds once trained
    RUN/candidates.parquet       one row per lattice point (source = atlas, its weights; id
                                 atlas_tIJ_eKL) and per extra point (:func:`add_point`)
    RUN/candidates/<id>/...      each point's folded policy (checkpoint.npz), its evaluation
                                 episodes and features, as any candidate's
    RUN/atlas/state.npz          the training state after the last finished segment
    RUN/atlas/atlas.npz          the conditioned policy and value (obs_dim = task's + 2)
    RUN/atlas/metrics.parquet    the training curve, one row per update
    RUN/atlas/atlas_map.png|pdf  the filled weight -> skill map (:mod:`evorew.atlas.figure`)

A run is driven in steps that are each kept once done: train (resumable by segment), then
evaluate every lattice point not yet done (each point's files, then its row). A killed run
goes on from where it stopped with ``evorew resume RUN``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from evorew.atlas.config import AtlasConfig, from_parts
from evorew.atlas.fold import fold
from evorew.atlas.train import train_atlas
from evorew.atlas.weights import Box, LatticePoint, grid_box, lattice
from evorew.config import to_dict
from evorew.io import atomic_write_bytes
from evorew.ppo.checkpoint import Checkpoint
from evorew.reward import RewardWeights
from evorew.search.config import saved_defaults
from evorew.search.executors import summarise_records
from evorew.search.loop import physics_threads
from evorew.search.store import RunStore, frame_to_parquet_bytes, read_parquet

MODE = "atlas"
ATLAS_DIR, STATE, CHECKPOINT, METRICS = "atlas", "state.npz", "atlas.npz", "metrics.parquet"
#: The column that tells atlas rows from others, and its value.
SOURCE_COLUMN, SOURCE = "source", "atlas"


def atlas_dir(run: str | os.PathLike) -> Path:
    return Path(run) / ATLAS_DIR


def config_of(store: RunStore) -> AtlasConfig:
    """The :class:`AtlasConfig` saved in an atlas run's run.json."""
    if store.meta.get("mode") != MODE:
        raise ValueError(f"{store.path} is a {store.meta.get('mode')!r} run, not an atlas run")
    return from_parts(saved_defaults(store.meta["config"]), store.meta.get("atlas", {}))


def load_atlas(run: str | os.PathLike) -> tuple[Checkpoint, Box]:
    """(the conditioned checkpoint, its weight box) of a trained atlas run."""
    path = atlas_dir(run) / CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(
            f"the atlas of {run} is not trained yet ({path} missing); `evorew resume {run}`"
        )
    ck = Checkpoint.load(path)
    return ck, Box(**ck.meta["atlas"]["box"])


def _rows(points: list[LatticePoint], baseline: RewardWeights, seed: int) -> list[dict]:
    return [
        {
            "candidate": p.candidate,
            **p.weights.to_dict(),
            "seed": seed,
            "generation": 0,
            "grid_i": p.i,
            "grid_j": p.j,
            "baseline": bool(
                np.isclose(p.weights.w_t, baseline.w_t) and np.isclose(p.weights.w_e, baseline.w_e)
            ),
            "status": "pending",
        }
        for p in points
    ]


def _add_rows(store: RunStore, rows: list[dict]) -> None:
    """Append rows and mark them ``source = atlas`` (in the table and their folders)."""
    store.add_candidates(rows)
    _mark_source(store)


def _mark_source(store: RunStore) -> None:
    t = store.candidates()
    ids = set(t["candidate"][t["candidate"].str.startswith("atlas_")])
    col = t[SOURCE_COLUMN] if SOURCE_COLUMN in t else None
    if col is not None and (col[t["candidate"].isin(ids)] == SOURCE).all():
        return
    t[SOURCE_COLUMN] = np.where(t["candidate"].isin(ids), SOURCE, "" if col is None else col)
    store.write_table(t)
    store.update_many({c: {SOURCE_COLUMN: SOURCE} for c in sorted(ids)}, save_rows=True)


def run_atlas(config: AtlasConfig, run_dir: str | os.PathLike) -> RunStore:
    """Create the atlas run at ``run_dir``, train the atlas and evaluate its lattice."""
    if config.search.init_from:
        raise ValueError(
            "the atlas trains from scratch (its networks also see the weights); leave init_from "
            "empty"
        )
    store = RunStore.create(
        run_dir, to_dict(config.search), MODE, extra={"atlas": to_dict(config.atlas)}
    )
    with store.driving():
        box = grid_box(config.search)
        _add_rows(
            store,
            _rows(lattice(box, config.atlas.lattice), config.search.baseline, config.atlas.seed),
        )
        store.update_meta(box=box.to_dict())
        return _drive(store, config)


def resume_atlas(run_dir: str | os.PathLike) -> RunStore:
    """Go on with the atlas run at ``run_dir``: finished steps are kept."""
    from evorew.search.repair import repair, table_problem

    if table_problem(run_dir):
        print(repair(run_dir).text(), file=sys.stderr)
    store = RunStore.open(run_dir)
    with store.driving():
        config = config_of(store)
        _mark_source(store)
        return _drive(store, config)


def _make_env(config: AtlasConfig):
    from evorew.pour.batch import BatchEnv

    task, threads = config.search.task, physics_threads(config.search)
    return lambda n, seeds: BatchEnv(n, seeds, task, threads=threads)


def _drive(store: RunStore, config: AtlasConfig) -> RunStore:
    d = atlas_dir(store.path)
    d.mkdir(exist_ok=True)
    if not (d / CHECKPOINT).is_file():
        t0 = time.perf_counter()
        store.update_meta(last_stop="training the atlas")
        ck, metrics = train_atlas(config, d / STATE, _make_env(config))
        atomic_write_bytes(d / METRICS, frame_to_parquet_bytes(metrics))
        ck.save(d / CHECKPOINT)
        store.update_meta(
            atlas_env_steps=int(ck.meta["env_steps"]),
            atlas_train_seconds=float(store.meta.get("atlas_train_seconds", 0.0))
            + time.perf_counter()
            - t0,
        )
    atlas, box = load_atlas(store.path)
    pending = store.candidates()
    pending = pending[pending["status"] != "done"]
    for _, row in pending.iterrows():
        evaluate_point(store, config, atlas, box, str(row["candidate"]))
    store.update_meta(last_stop="complete", pid=os.getpid())
    return store


def evaluate_point(
    store: RunStore, config: AtlasConfig, atlas: Checkpoint, box: Box, cid: str
) -> None:
    """Fold the atlas at ``cid``'s weights, evaluate it as the grid evaluates a policy (the same
    episodes, seeds and features) and store its files, then its ``done`` row."""
    from evorew.behaviour.features import features
    from evorew.pour.evaluate import evaluate

    s = config.search
    row = store.candidates().set_index("candidate").loc[cid]
    w = RewardWeights.from_row(row)
    store.clear_candidate(cid)
    ck = fold(atlas, box, w, meta={"candidate": cid})
    ck.save(store.checkpoint_path(cid))
    t0 = time.perf_counter()
    records = evaluate(
        ck.policy(deterministic=True),
        s.eval_episodes,
        s.eval_seed,
        s.task,
        source=f"policy:{cid}",
        threads=physics_threads(s),
    )
    store.save_features(cid, features(records))
    store.save_episodes(cid, records)
    n_div = sum(any("diverg" in x.lower() for x in r.warnings) for r in records)
    status, reason = "done", ""
    if n_div > s.max_diverged_share * len(records):
        status, reason = "failed", f"physics diverged in {n_div} of {len(records)} episodes"
    store.update_many(
        {
            cid: {
                "status": status,
                "reason": reason,
                "eval_seconds": time.perf_counter() - t0,
                **summarise_records(records),
            }
        },
        save_rows=True,
    )


def point_id(w_t: float, w_e: float) -> str:
    """The id of an extra atlas point at (w_t, w_e)."""
    return f"atlas_w{w_t:.4g}_{w_e:.4g}".replace("-", "m")


def add_point(run_dir: str | os.PathLike, w_t: float, w_e: float) -> str:
    """Add the atlas at (w_t, w_e) as a row of the run (source = atlas; grid_i/j -1), evaluated
    like the lattice points; returns its id (already there: the id, nothing redone). Label the
    run afterwards to export it as a skill (``evorew atlas point`` does both)."""
    store = RunStore.open(run_dir)
    with store.driving():
        config = config_of(store)
        atlas, box = load_atlas(run_dir)
        w = RewardWeights(config.search.baseline.w_a, float(w_t), float(w_e))
        cid = point_id(w.w_t, w.w_e)
        t = store.candidates()
        if cid not in set(t["candidate"]):
            rows = _rows([LatticePoint(-1, -1, w)], config.search.baseline, config.atlas.seed)
            rows[0]["candidate"] = cid
            _add_rows(store, rows)
        if store.candidates().set_index("candidate").loc[cid, "status"] != "done":
            evaluate_point(store, config, atlas, box, cid)
    return cid


def metrics(run_dir: str | os.PathLike):
    """The atlas's training curve (``RUN/atlas/metrics.parquet``)."""
    return read_parquet(atlas_dir(run_dir) / METRICS, "atlas training metrics")
