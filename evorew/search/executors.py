"""Units of work and the executors that run them.

The unit of work is a chunk of candidates trained in lockstep by one call of the backend's
``train`` (one population), then evaluated one by one: :func:`run_chunk`. It is a module-level
function of plain picklable data, so a Ray task can ship it; it writes nothing. Results carry
everything the driver stores (checkpoint bytes, metrics, features, encoded episode files): the
driver alone writes the run store.

Failure handling inside a chunk: if training the chunk raises, each candidate is retrained
alone so one bad candidate does not fail the others; a candidate fails (``status="failed"``,
with a reason) when its training raises, its training metrics are non-finite (a diverged
learner), more than ``max_diverged_share`` of its training episodes diverged in the physics
(metrics columns ``diverged`` / ``episodes``), its evaluation raises, or more than that share of
its evaluation episodes carry a "diverged" warning.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
import traceback
from collections import deque
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from evorew.pour.config import TaskConfig
from evorew.pour.episode import EpisodeRecord
from evorew.ppo.config import PPOConfig
from evorew.reward import RewardWeights, reward
from evorew.search.backends import Backend, TrainOutput, get_backend
from evorew.search.config import FakeBackendConfig


@dataclasses.dataclass(frozen=True)
class CandidateJob:
    """One candidate to train and evaluate.

    Attributes:
      candidate: the candidate id.
      weights: (w_a, w_t, w_e).
      seed: training seed.
      init: the parent's checkpoint file bytes to fine-tune from, or None (from scratch).
      train_fraction: share of ``ppo.total_env_steps`` to train (1 from scratch).
    """

    candidate: str
    weights: tuple[float, float, float]
    seed: int
    init: bytes | None = None
    train_fraction: float = 1.0


@dataclasses.dataclass(frozen=True)
class ChunkSettings:
    """Everything a worker needs besides the jobs (picklable).

    Attributes:
      task, ppo: the task and learner configs.
      eval_episodes: evaluation episodes per policy.
      eval_seed: seed of the evaluation episodes (the same for every policy).
      backend: backend name (``ppo`` or ``fake``), see :mod:`evorew.search.backends`.
      fake: settings of the fake backend.
      max_diverged_share: the share of diverged training or evaluation episodes above which
        a candidate fails.
      physics_threads: threads stepping the chunk's simulations (results do not depend on it).
      noise_check: also evaluate each policy with its training noise
        (``SearchConfig.noise_check``).
      train_state_dir: a folder the worker can write, where a chunk keeps its training state
        between updates (:func:`evorew.search.backends.train_state_path`,
        :mod:`evorew.ppo.train_state`), so that a
        chunk killed mid-training goes on where it stopped when it is run again, to the same
        result; empty: none (a killed chunk trains again from its first update).
    """

    task: TaskConfig
    ppo: PPOConfig
    eval_episodes: int
    eval_seed: int
    backend: str = "ppo"
    fake: FakeBackendConfig = FakeBackendConfig()
    max_diverged_share: float = 0.1
    physics_threads: int = 1
    noise_check: bool = False
    train_state_dir: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class CandidateResult:
    """What a worker returns for one candidate.

    Attributes:
      candidate: the id.
      status: ``done`` or ``failed``.
      reason: why it failed ("" when done).
      checkpoint: checkpoint file bytes (None if training failed).
      metrics: training curve (no member column), or None.
      episodes: encoded ``episode_XXX.npz`` files, in order.
      features: behaviour features, one row per episode, or None.
      summary: table fields: train_env_steps, train_seconds, eval_seconds, final_return,
        poured_mean, spilled_mean, time_to_target_mean, eval_return_mean and, with
        ``noise_check``, sampled_poured_mean and sampled_return_mean.
      lost: failed because its chunk was lost with its worker, node or cluster (not for a
        reason of its own): its training state is kept for ``resume --retry-failed``.
    """

    candidate: str
    status: str
    reason: str = ""
    checkpoint: bytes | None = None
    metrics: pd.DataFrame | None = None
    episodes: tuple[bytes, ...] = ()
    features: pd.DataFrame | None = None
    summary: dict[str, Any] = dataclasses.field(default_factory=dict)
    lost: bool = False


def summarise_records(records: list[EpisodeRecord]) -> dict[str, float]:
    """Per-policy means over episodes.

    * poured_mean: final scale mass / target mass (1 = exact target).
    * spilled_mean: final share of particles spilled (class ``spilled``).
    * time_to_target_mean: the records' time to target (s; ``EpisodeRecord.time_to_target``,
      the first time the container holds ``target_count`` particles, the one definition the
      features, the labels and the report use), mean over the episodes that reach it; NaN if
      none does.
    """
    poured = [float(r.scale_mass[-1] / r.target_mass) for r in records]
    spilled = [r.final_fractions["spilled"] for r in records]
    ttt = [r.time_to_target for r in records if np.isfinite(r.time_to_target)]
    return {
        "poured_mean": float(np.mean(poured)),
        "spilled_mean": float(np.mean(spilled)),
        "time_to_target_mean": float(np.mean(ttt)) if ttt else float("nan"),
    }


def episode_returns(
    records: list[EpisodeRecord], weights: tuple[float, float, float]
) -> np.ndarray:
    """[episodes] each record's return under ``weights`` (w_a, w_t, w_e): the paper's reward
    (:func:`evorew.reward.reward`) summed over the episode."""
    w = RewardWeights.from_array(weights)
    return np.array([float(reward(r.accuracy, r.time, r.effort, w).sum()) for r in records])


def _encode(record: EpisodeRecord) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        return record.save(Path(d) / "episode.npz").read_bytes()


def _reason(e: BaseException) -> str:
    tb = traceback.extract_tb(e.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return f"{type(e).__name__}: {e}{where}"[:500]


class ChunkObserver(Protocol):
    """Watches a chunk while it runs in this process (live viewing, see
    :mod:`evorew.record.live`). A Ray task sends its updates to the driver's observer
    (:mod:`evorew.search.ray_executor`)."""

    def update(self, candidate: str, row: dict[str, Any]) -> None:
        """One training update's metrics row of ``candidate`` (``evorew.ppo.train`` columns)."""

    def evaluated(self, candidate: str, records: list[EpisodeRecord]) -> None:
        """``candidate``'s evaluation episodes, as soon as they are finished."""


def _train(
    backend: Backend,
    jobs: list[CandidateJob],
    settings: ChunkSettings,
    observer: ChunkObserver | None = None,
) -> list[TrainOutput | str]:
    """Train the chunk; on an exception retrain each job alone. A str entry is a failure."""
    kw = {"on_update": observer.update} if observer is not None else {}
    try:
        outs = list(backend.train(jobs, settings, **kw))
        if len(outs) != len(jobs):
            raise RuntimeError(f"backend returned {len(outs)} trained members for {len(jobs)} jobs")
        return outs
    except Exception as e:  # noqa: BLE001 - any training error fails candidates, not the run
        if len(jobs) == 1:
            return [_reason(e)]
    out: list[TrainOutput | str] = []
    for job in jobs:
        out.extend(_train(backend, [job], settings, observer))
    return out


def run_chunk(
    jobs: list[CandidateJob],
    settings: ChunkSettings,
    backend: Backend | None = None,
    observer: ChunkObserver | None = None,
) -> list[CandidateResult]:
    """Train ``jobs`` in lockstep (they must share ``train_fraction``), evaluate each, return
    one result per job in order. ``backend`` overrides ``settings.backend`` (tests);
    ``observer`` sees every training update and evaluation as it happens."""
    if not jobs:
        return []
    if len({j.train_fraction for j in jobs}) != 1:
        raise ValueError("jobs of one chunk must share train_fraction (lockstep training)")
    backend = backend or get_backend(settings.backend)
    t0 = time.perf_counter()
    trained = _train(backend, jobs, settings, observer)
    train_s = (time.perf_counter() - t0) / len(jobs)  # lockstep: each member's share
    results = []
    for job, out in zip(jobs, trained, strict=True):
        if isinstance(out, str):
            results.append(
                CandidateResult(
                    job.candidate,
                    "failed",
                    f"training failed: {out}",
                    summary={"train_seconds": train_s},
                )
            )
            continue
        results.append(_evaluate(backend, job, out, settings, train_s, observer))
    return results


def _evaluate(
    backend: Backend,
    job: CandidateJob,
    out: TrainOutput,
    settings: ChunkSettings,
    train_s: float,
    observer: ChunkObserver | None = None,
) -> CandidateResult:
    summary: dict[str, Any] = {"train_env_steps": int(out.env_steps), "train_seconds": train_s}
    ret = out.metrics["return"].to_numpy(float) if "return" in out.metrics else np.zeros(0)
    finite = ret[np.isfinite(ret)]
    summary["final_return"] = float(finite[-1]) if len(finite) else float("nan")
    numeric = out.metrics.select_dtypes("number").to_numpy(float)
    reason = out.diverged or (
        "non-finite (inf) training metrics" if np.isinf(numeric).any() else ""
    )
    if not reason and {"diverged", "episodes"} <= set(out.metrics):
        n_div, n_ep = out.metrics["diverged"].sum(), out.metrics["episodes"].sum()
        if n_div > settings.max_diverged_share * max(n_ep, 1):
            reason = f"physics diverged in {int(n_div)} of {int(n_ep)} training episodes"
    if reason:
        return CandidateResult(
            job.candidate,
            "failed",
            f"training diverged: {reason}",
            out.checkpoint,
            out.metrics,
            summary=summary,
        )
    t0 = time.perf_counter()
    try:
        records = backend.evaluate(job, out.checkpoint, settings)
        if observer is not None:
            observer.evaluated(job.candidate, records)
        feats = backend.features(records)
        summary.update(summarise_records(records))
        summary["eval_return_mean"] = float(episode_returns(records, job.weights).mean())
        if settings.noise_check:
            noisy = backend.evaluate(job, out.checkpoint, settings, deterministic=False)
            summary["sampled_poured_mean"] = summarise_records(noisy)["poured_mean"]
            summary["sampled_return_mean"] = float(episode_returns(noisy, job.weights).mean())
        episodes = tuple(_encode(r) for r in records)
    except Exception as e:  # noqa: BLE001
        summary["eval_seconds"] = time.perf_counter() - t0
        return CandidateResult(
            job.candidate,
            "failed",
            f"evaluation failed: {_reason(e)}",
            out.checkpoint,
            out.metrics,
            summary=summary,
        )
    summary["eval_seconds"] = time.perf_counter() - t0
    n_div = sum(any("diverg" in w.lower() for w in r.warnings) for r in records)
    status, reason = "done", ""
    if n_div > settings.max_diverged_share * len(records):
        status, reason = (
            "failed",
            f"physics diverged in {n_div} of {len(records)} evaluation episodes",
        )
    return CandidateResult(
        job.candidate, status, reason, out.checkpoint, out.metrics, episodes, feats, summary
    )


class LocalExecutor:
    """Runs chunks one at a time in this process (``max_in_flight`` = 1); ``observer`` (may be
    set later) watches each chunk as it runs."""

    max_in_flight = 1

    def __init__(self, backend: Backend | None = None, observer: ChunkObserver | None = None):
        self.backend = backend
        self.observer = observer
        self._queue: deque = deque()

    def submit(self, jobs: list[CandidateJob], settings: ChunkSettings) -> Any:
        handle = object()
        self._queue.append((handle, jobs, settings))
        return handle

    def wait(self, handles: list[Any]) -> tuple[Any, list[CandidateResult]]:
        """Run the oldest submitted chunk; returns (its handle, its results)."""
        handle, jobs, settings = self._queue.popleft()
        return handle, run_chunk(jobs, settings, self.backend, self.observer)

    def close(self) -> None:
        self._queue.clear()
