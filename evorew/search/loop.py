"""The search loop: the paper's grid and open-ended exploration, resumable after any crash.

Determinism: candidate ids, weights and seeds derive only from the config and its seeds (see
:mod:`evorew.search.plan`). A killed run (even ``kill -9``) resumes with :func:`resume`:
finished candidates are kept, ``running`` ones are cleared and retrained, and the table ends the
same as an uninterrupted run (timing columns aside). A wall-time budget is the exception: where
it stops depends on the machine. The explore mode plans generation g only once every candidate
of generations < g has finished, so it depends on nothing else.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

from evorew import resources
from evorew.config import from_dict, to_dict
from evorew.reward import RewardWeights
from evorew.search.backends import train_state_path
from evorew.search.config import BudgetConfig, SearchConfig
from evorew.search.executors import (
    CandidateJob,
    CandidateResult,
    ChunkSettings,
    LocalExecutor,
)
from evorew.search.plan import (
    FINISHED,
    Features,
    plan_generation,
    plan_grid,
    reset_failed,
    update_novelty,
)
from evorew.search.repair import repair, table_problem
from evorew.search.store import RunStore


# -- running -------------------------------------------------------------------------------------
def physics_threads(config: SearchConfig) -> int:
    """The physics threads of a chunk (``SearchConfig.physics_threads``, 0 resolved)."""
    if config.physics_threads:
        return config.physics_threads
    if config.executor == "ray":
        return max(1, int(round(config.ray_cpus_per_task)))
    return max(1, os.cpu_count() or 1)


def settings_of(config: SearchConfig) -> ChunkSettings:
    return ChunkSettings(
        config.task,
        config.ppo,
        config.eval_episodes,
        config.eval_seed,
        config.backend,
        config.fake,
        config.max_diverged_share,
        physics_threads(config),
        config.noise_check,
    )


def _budget(
    config: SearchConfig, table: pd.DataFrame, t0: float, in_flight: int
) -> tuple[int | None, str]:
    """(trainings still allowed or None for unlimited, stop reason or "")."""
    b = config.budget
    fin = table["status"].isin(FINISHED)
    if b.max_wall_s and time.monotonic() - t0 >= b.max_wall_s:
        return 0, f"wall-time budget of {b.max_wall_s} s reached"
    if b.max_env_steps and int(table.loc[fin, "train_env_steps"].sum()) >= b.max_env_steps:
        return 0, f"env-step budget of {b.max_env_steps} reached"
    if b.max_trainings:
        left = b.max_trainings - int(fin.sum()) - in_flight
        return (left, "") if left > 0 else (0, f"training budget of {b.max_trainings} reached")
    return None, ""


def planned_chunks(rows: pd.DataFrame, size: int) -> list[list[str]]:
    """Consecutive groups of at most ``size`` ids sharing from-scratch/fine-tune training."""
    out: list[list[str]] = []
    last = None
    for cid, init in zip(rows["candidate"], rows["init"], strict=True):
        kind = bool(init)
        if not out or kind != last or len(out[-1]) >= size:
            out.append([])
        out[-1].append(cid)
        last = kind
    return out


def _job(store: RunStore, cid: str, row: pd.Series, config: SearchConfig) -> CandidateJob:
    init = store.load_checkpoint_bytes(row["init"]) if row["init"] else None
    fraction = config.finetune_fraction if init is not None else 1.0
    if init is None and config.init_from:
        init = Path(config.init_from).read_bytes()  # checked by resolve_init_from
    return CandidateJob(
        cid,
        RewardWeights.from_row(row).as_tuple(),
        int(row["seed"]),
        init,
        fraction,
    )


def resolve_init_from(config: SearchConfig) -> SearchConfig:
    """``config`` with ``init_from`` made absolute (``assets/<name>``: the file evorew ships,
    :func:`evorew.resources.resolve`), after checking it is a loadable policy checkpoint (a
    clear error naming the file otherwise)."""
    if not config.init_from:
        return config
    kind = "a policy checkpoint (e.g. RUN/candidates/<id>/checkpoint.npz), or leave it empty"
    try:  # a user's file wins; assets/<name> is the shipped one (evorew.resources)
        path = resources.resolve(config.init_from, "init_from", kind)
    except FileNotFoundError as e:
        raise ValueError(str(e)) from None
    if config.backend == "ppo":
        from evorew.ppo.checkpoint import Checkpoint

        Checkpoint.load(path)  # raises CheckpointError on a corrupt or foreign file
    return dataclasses.replace(config, init_from=str(path))


def _write_results(store: RunStore, results: list[CandidateResult]) -> None:
    """Candidate files first (its own row, ``candidate.json``, last among them), the table
    rows last: a done row implies complete files, and the folders can rebuild the table."""
    for r in results:
        if r.checkpoint is not None:
            store.save_checkpoint_bytes(r.candidate, r.checkpoint)
        if r.metrics is not None:
            store.save_metrics(r.candidate, r.metrics)
        if r.features is not None:
            store.save_features(r.candidate, r.features)
        store.save_episode_bytes(r.candidate, list(r.episodes))
    store.update_many(
        {r.candidate: {"status": r.status, "reason": r.reason, **r.summary} for r in results},
        save_rows=True,
    )


def train_state_dir(store: RunStore, config: SearchConfig) -> Path | str:
    """``RUN/train_state``, where the chunks in training keep their state between updates, so
    that a run killed mid-chunk goes on where it stopped (:mod:`evorew.ppo.train_state`); ""
    (none) for a Ray cluster joined by address, whose workers may not see this folder."""
    if config.executor == "ray" and config.address:
        return ""
    return store.path / "train_state"


def _drop_train_states(folder: str, chunk: list[str], results: list[CandidateResult]) -> None:
    """Delete a stored chunk's training states: its own, and those of its members retrained
    alone after it failed, except the states the retry of its lost members
    (``resume --retry-failed``) will look for. A member is lost when its chunk was lost with
    its worker or its Ray (:attr:`CandidateResult.lost`); the retry trains the lost members as
    one chunk, so such a chunk keeps its own state and each lost member its own (a chunk whose
    training raised retrains each member alone), and the retry goes on from the last saved
    update instead of from the start. A member that failed for its own reasons (a NaN, a
    diverged learner) keeps nothing: its retry, perhaps after a fix, trains from the start."""
    if not folder:
        return
    lost = [c for c in chunk if c in {r.candidate for r in results if r.lost}]
    keep = {tuple(lost), *((c,) for c in lost)} if lost else set()
    for ids in [chunk, *([c] for c in chunk)]:
        if tuple(ids) in keep:
            continue
        path = train_state_path(folder, ids)
        path.unlink(missing_ok=True)
        path.with_name(path.name + ".unusable").unlink(missing_ok=True)
    try:
        Path(folder).rmdir()  # once no chunk is left in training
    except OSError:
        pass


def _chunk_updates(config: SearchConfig, jobs: list[CandidateJob]) -> int:
    """PPO updates a chunk of ``jobs`` trains for (fine-tuning trains a fraction)."""
    return config.ppo.scaled(jobs[0].train_fraction).num_updates


def run_candidates(
    store: RunStore,
    config: SearchConfig,
    ids: list[str],
    executor: Any,
    t0: float,
    live: Any = None,
) -> str:
    """Train/evaluate the unfinished candidates among ``ids``; returns a stop reason or "".
    ``live`` (a watcher: :class:`evorew.record.live.LiveStream`,
    :class:`evorew.search.progress.Progress`, or several in a ``Watchers``) is told when a
    chunk starts (``started``, if it has it) and of every stored result (``finished``)."""
    table = store.candidates()
    rows = table.set_index("candidate")
    # Chunk boundaries come from the plan, not from what is left (a candidate's result does not
    # depend on its chunk; this keeps a resumed run's chunks those of the plan). A chunk's
    # results are written in one table write, so it is all finished or none of it.
    planned = planned_chunks(table[table["candidate"].isin(ids)], config.chunk)
    finished = set(table.loc[table["status"].isin(FINISHED), "candidate"])
    queue = [c for c in ([i for i in ch if i not in finished] for ch in planned) if c]
    settings = dataclasses.replace(
        settings_of(config), train_state_dir=str(train_state_dir(store, config))
    )
    in_flight: dict[Any, list[str]] = {}
    stop = ""
    while queue or in_flight:
        while queue and not stop and len(in_flight) < executor.max_in_flight:
            n_flying = sum(len(v) for v in in_flight.values())
            allowed, stop = _budget(config, store.candidates(), t0, n_flying)
            if stop:
                break
            chunk = queue.pop(0)
            if allowed is not None and allowed < len(chunk):
                chunk, queue = chunk[:allowed], [chunk[allowed:]] + queue
            for cid in chunk:
                store.clear_candidate(cid)
            store.update_many({cid: {"status": "running", "reason": ""} for cid in chunk})
            jobs = [_job(store, cid, rows.loc[cid], config) for cid in chunk]
            in_flight[executor.submit(jobs, settings)] = chunk
            started = getattr(live, "started", None)
            if started is not None:  # e.g. the progress display
                n_done = int(store.candidates()["status"].isin(FINISHED).sum())
                started(chunk, _chunk_updates(config, jobs), total=len(table), done=n_done)
        if not in_flight:
            break
        handle, results = executor.wait(list(in_flight))
        done = in_flight.pop(handle)
        _write_results(store, results)
        _drop_train_states(settings.train_state_dir, done, results)
        if live is not None:
            live.finished(store, results)
    return stop


def _open_executor(config: SearchConfig, executor: Any, live: Any = None) -> tuple[Any, bool]:
    """(executor, whether this call made it); an executor that can (the local one, Ray's)
    streams the chunks' training updates to ``live``."""
    ex, owned = (executor, False) if executor is not None else (_make(config), True)
    if live is not None and hasattr(ex, "observer"):
        ex.observer = live
    return ex, owned


def _make(config: SearchConfig) -> Any:
    """The configured executor: ``local`` -> :class:`LocalExecutor`; ``ray`` ->
    :class:`~evorew.search.ray_executor.RayExecutor` joining ``config.address`` (empty: a local
    Ray)."""
    if config.executor == "local":
        return LocalExecutor()
    if config.executor == "ray":
        from evorew.search.ray_executor import RayExecutor

        return RayExecutor(
            address=config.address,
            num_cpus=config.ray_num_cpus,
            cpus_per_task=config.ray_cpus_per_task,
            gpus_per_task=config.ray_gpus_per_task,
            max_in_flight=config.max_in_flight,
            retries=config.fault_retries,
        )
    raise ValueError(f"executor must be 'local' or 'ray', got {config.executor!r}")


def _finish(store: RunStore, stop: str) -> RunStore:
    store.update_meta(last_stop=stop or "complete", pid=os.getpid())
    return store


def _grid(store: RunStore, config: SearchConfig, executor: Any, live: Any = None) -> RunStore:
    t0 = time.monotonic()
    if not len(store.candidates()):
        rows, adjustments, values = plan_grid(config)
        store.update_meta(adjustments=adjustments, grid=values)
        store.add_candidates(rows)
    ex, owned = _open_executor(config, executor, live)
    try:
        stop = run_candidates(store, config, list(store.candidates()["candidate"]), ex, t0, live)
    finally:
        if owned:
            ex.close()
    update_novelty(store, Features(store), None)
    return _finish(store, stop)


def _explore(store: RunStore, config: SearchConfig, executor: Any, live: Any = None) -> RunStore:
    t0 = time.monotonic()
    feats = Features(store)
    ex, owned = _open_executor(config, executor, live)
    stop = ""
    try:
        for g in range(config.budget.max_generations):
            table = store.candidates()
            if not (table["generation"] == g).any():
                done = table[(table["status"] == "done") & (table["generation"] < g)]
                vecs = {c: feats[c] for c in done["candidate"]}
                rows, adjustments = plan_generation(config, g, table, vecs)
                ids = {r["candidate"] for r in rows}
                kept = [a for a in store.meta.get("adjustments", []) if a["where"] not in ids]
                store.update_meta(adjustments=kept + adjustments)
                store.add_candidates(rows)
            ids = list(store.candidates().query("generation == @g")["candidate"])
            stop = run_candidates(store, config, ids, ex, t0, live)
            if stop:
                break
            update_novelty(store, feats, g)
    finally:
        if owned:
            ex.close()
    return _finish(store, stop)


def run_grid(
    config: SearchConfig, run_dir: str | os.PathLike, executor: Any = None, live: Any = None
) -> RunStore:
    """Create a grid run at ``run_dir`` and run it until done or out of budget; ``live`` (an
    :class:`evorew.record.live.LiveStream`) watches it train."""
    config = resolve_init_from(config)
    store = RunStore.create(run_dir, to_dict(config), "grid")
    with store.driving():
        return _grid(store, config, executor, live)


def run_explore(
    config: SearchConfig, run_dir: str | os.PathLike, executor: Any = None, live: Any = None
) -> RunStore:
    """Create an explore run at ``run_dir`` and run its generations until done or out of
    budget (``budget.max_generations`` and the limits); ``live`` watches it train."""
    config = resolve_init_from(config)
    store = RunStore.create(run_dir, to_dict(config), "explore")
    with store.driving():
        return _explore(store, config, executor, live)


#: Config fields that :func:`resume` may change (where and how fast it runs, not what).
RESUME_CHANGES = (
    "executor",
    "physics_threads",
    "address",
    "max_in_flight",
    "ray_num_cpus",
    "ray_cpus_per_task",
    "ray_gpus_per_task",
    "fault_retries",
)


def resume(
    run_dir: str | os.PathLike,
    executor: Any = None,
    budget: BudgetConfig | None = None,
    live: Any = None,
    retry_failed: bool = False,
    **changes: Any,
) -> RunStore:
    """Continue the run at ``run_dir`` with its saved config; finished candidates are skipped,
    failed ones too unless ``retry_failed`` (:func:`evorew.search.plan.reset_failed`: they
    are trained again with their own weights and seeds; in explore, generations already planned
    keep their plan).

    A missing or corrupt candidates table is first rebuilt from the candidate folders
    (:func:`evorew.search.repair.repair`; what it recovered is printed to stderr), so finished
    candidates are kept rather than retrained.

    ``budget`` replaces the saved budget (e.g. to extend it) and ``changes`` set any of
    :data:`RESUME_CHANGES` (e.g. ``executor="ray"``); both are saved in run.json.
    """
    if isinstance(executor, str):  # a name ("local" / "ray") is a config change, not an object
        changes["executor"], executor = executor, None
    bad = sorted(set(changes) - set(RESUME_CHANGES))
    if bad:
        raise ValueError(f"resume cannot change {bad}; it may change {RESUME_CHANGES} and budget")
    if table_problem(run_dir):
        print(repair(run_dir).text(), file=sys.stderr)
    store = RunStore.open(Path(run_dir))
    if store.meta["mode"] not in ("grid", "explore"):
        raise ValueError(
            f"{run_dir} is an {store.meta['mode']} run: `evorew resume {run_dir}` continues it"
            " (evorew.atlas.run.resume_atlas)"
        )
    with store.driving():
        config = SearchConfig.from_saved(store.meta["config"])
        if budget is not None:
            changes["budget"] = to_dict(budget)
        if changes:
            config = from_dict(SearchConfig, {**to_dict(config), **changes})
            store.update_meta(config=to_dict(config))
        if retry_failed:
            reset_failed(store)
        run = _grid if store.meta["mode"] == "grid" else _explore
        return run(store, config, executor, live)
