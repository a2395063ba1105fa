"""Trainer/evaluator backends of :func:`evorew.search.executors.run_chunk`.

* ``ppo``: the real one. Trains a chunk in lockstep with :func:`evorew.ppo.train.train_population`
  on :class:`evorew.pour.batch.BatchEnv`, evaluates with :func:`evorew.pour.evaluate.evaluate`
  and computes :func:`evorew.behaviour.features.features`. Imports are lazy so the search layer
  loads (and its tests run) without JAX/MuJoCo being touched.
* ``fake``: a deterministic stand-in taking milliseconds per candidate, for tests and the loop
  benchmark. Its "policy" is two numbers pulled towards (w_t, w_e) by training; evaluation
  makes small valid :class:`~evorew.pour.episode.EpisodeRecord` s whose pour speed follows
  1 / w_t and whose spill falls with w_e, so selection and novelty see structure.

A backend is a picklable object with ``train(jobs, settings, on_update=None) ->
list[TrainOutput]`` (one per job, in order; may raise; ``on_update(candidate, row)`` is called
with each training update's metrics row as it happens), ``evaluate(job, checkpoint_bytes,
settings, deterministic=True) -> list[EpisodeRecord]`` (``deterministic=False``: the policy with
the exploration noise it was trained with, over the same episodes) and
``features(records) -> DataFrame`` (one row per episode).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from evorew.pour.episode import EpisodeRecord


@dataclasses.dataclass(frozen=True, eq=False)
class TrainOutput:
    """One trained member: checkpoint file bytes, its metrics (no member column), the env
    steps it trained, and a non-empty ``diverged`` reason if training blew up."""

    checkpoint: bytes
    metrics: pd.DataFrame
    env_steps: int
    diverged: str = ""


#: ``on_update(candidate, row)``: one training update's metrics row of one candidate.
OnUpdate = Callable[[str, dict], None]


class Backend(Protocol):
    def train(
        self, jobs: list, settings: Any, on_update: OnUpdate | None = None
    ) -> list[TrainOutput]: ...

    def evaluate(
        self, job: Any, checkpoint: bytes, settings: Any, deterministic: bool = True
    ) -> list[EpisodeRecord]: ...

    def features(self, records: list[EpisodeRecord]) -> pd.DataFrame: ...


def train_state_path(folder: str | Path, candidates: list[str]) -> Path:
    """Where the chunk of ``candidates`` (in chunk order) keeps its training state
    (``ChunkSettings.train_state_dir``)."""
    digest = hashlib.sha256("\n".join(candidates).encode()).hexdigest()[:16]
    return Path(folder) / f"chunk-{digest}.npz"


# -- the real backend ------------------------------------------------------------------------
def _load_checkpoint(data: bytes) -> Any:
    from evorew.ppo.checkpoint import Checkpoint

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "checkpoint.npz"
        p.write_bytes(data)
        return Checkpoint.load(p)


def _checkpoint_bytes(ck: Any) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        return Path(ck.save(Path(d) / "checkpoint.npz")).read_bytes()


class PPOBackend:
    """Population PPO on the pouring task (see module docstring)."""

    def train(
        self, jobs: list, settings: Any, on_update: OnUpdate | None = None
    ) -> list[TrainOutput]:
        from evorew.pour.batch import BatchEnv
        from evorew.ppo.train import DIVERGENCE_KEYS, train_population

        ppo = settings.ppo.scaled(jobs[0].train_fraction)
        init = [None if j.init is None else _load_checkpoint(j.init) for j in jobs]
        task, threads = settings.task, getattr(settings, "physics_threads", 1)
        folder = getattr(settings, "train_state_dir", "")
        state = train_state_path(folder, [j.candidate for j in jobs]) if folder else None
        result = train_population(
            lambda n, seed: BatchEnv(n, seed, task, threads=threads),
            np.array([j.weights for j in jobs], np.float32),
            [j.seed for j in jobs],
            ppo,
            init=None if all(i is None for i in init) else init,
            callback=None if on_update is None else _per_candidate(jobs, on_update),
            progress=False,
            state_file=state,
        )
        outs = []
        for m, ck in enumerate(result.checkpoints):
            met = result.metrics[result.metrics["member"] == m]
            met = met.drop(columns="member").reset_index(drop=True)
            losses = met[[k for k in DIVERGENCE_KEYS if k in met]].to_numpy(float)
            diverged = "" if np.isfinite(losses).all() else "non-finite PPO losses"
            steps = int(met["env_steps"].max()) if len(met) else 0
            outs.append(TrainOutput(_checkpoint_bytes(ck), met, steps, diverged))
        return outs

    def evaluate(
        self, job: Any, checkpoint: bytes, settings: Any, deterministic: bool = True
    ) -> list[EpisodeRecord]:
        from evorew.pour.evaluate import evaluate

        # the sampled policy's noise is seeded by the evaluation seed: a re-evaluation repeats
        policy = _load_checkpoint(checkpoint).policy(deterministic, seed=settings.eval_seed)
        return evaluate(
            policy,
            settings.eval_episodes,
            settings.eval_seed,
            settings.task,
            source=f"policy:{job.candidate}",
            threads=getattr(settings, "physics_threads", 1),
        )

    def features(self, records: list[EpisodeRecord]) -> pd.DataFrame:
        from evorew.behaviour.features import features

        return features(records)


def _per_candidate(jobs: list, on_update: OnUpdate) -> Callable[[list[dict]], None]:
    """A ``train_population`` callback that hands each member's row to ``on_update`` under
    its candidate id (without the member column)."""

    def callback(rows: list[dict]) -> None:
        for row in rows:
            row = dict(row)
            on_update(jobs[row.pop("member")].candidate, row)

    return callback


# -- the fake backend ------------------------------------------------------------------------
_FAKE_STEPS = 1024  # env steps of a full fake training
_DT = 0.02


class FakeBackend:
    """Deterministic milliseconds-per-candidate stand-in (see module docstring)."""

    def train(
        self, jobs: list, settings: Any, on_update: OnUpdate | None = None
    ) -> list[TrainOutput]:
        fake = settings.fake
        if fake.delay_s:
            time.sleep(fake.delay_s)
        for j in jobs:
            if j.candidate in fake.fail:
                raise RuntimeError(f"fake training failure of {j.candidate}")
        outs = [self._train_one(j, j.candidate in fake.diverge) for j in jobs]
        if on_update is not None:  # lockstep, as the real learner: update u of every member
            for u in range(len(outs[0].metrics)):
                for j, out in zip(jobs, outs, strict=True):
                    on_update(j.candidate, out.metrics.iloc[u].to_dict())
        return outs

    def _train_one(self, job: Any, diverge: bool) -> TrainOutput:
        rng = np.random.default_rng(job.seed)
        target = np.array([job.weights[1], job.weights[2]]) * (1 + 0.1 * rng.normal(size=2))
        if job.init is not None:
            with np.load(io.BytesIO(job.init)) as z:
                start = z["theta"]
        else:
            start = np.array([4.0, 0.5]) + rng.normal(size=2)
        pull = min(1.0, job.train_fraction * 2)
        theta = start + pull * (target - start)
        buf = io.BytesIO()
        np.savez(buf, theta=theta, weights=np.asarray(job.weights), seed=np.int64(job.seed))
        n_up = 4
        steps = int(_FAKE_STEPS * job.train_fraction)
        ret = np.linspace(0.0, 1.0, n_up) * job.weights[0] / (1 + theta[1] ** 2)
        metrics = pd.DataFrame(
            {
                "update": np.arange(n_up),
                "env_steps": np.linspace(steps / n_up, steps, n_up).astype(int),
                "return": ret,
                "accuracy": ret,
                "time_discount": np.full(n_up, 0.5),
                "effort": np.zeros(n_up),
                "poured_fraction": np.linspace(0, 0.6, n_up),
                "spilled_fraction": np.zeros(n_up),
                "episodes": np.full(n_up, 4),
                "diverged": np.full(n_up, 2 if diverge else 0),  # half the episodes blew up
                "wall_s": np.zeros(n_up),
            }
        )
        return TrainOutput(buf.getvalue(), metrics, steps)

    def evaluate(
        self, job: Any, checkpoint: bytes, settings: Any, deterministic: bool = True
    ) -> list[EpisodeRecord]:
        with np.load(io.BytesIO(checkpoint)) as z:
            theta = z["theta"]
        if not deterministic:  # the "training noise": a seeded perturbation of the policy
            theta = theta + np.random.default_rng(settings.eval_seed).normal(0.0, 0.05, 2)
        return [
            fake_record(
                theta, settings.eval_seed + k, settings.fake.steps, f"policy:{job.candidate}"
            )
            for k in range(settings.eval_episodes)
        ]

    def features(self, records: list[EpisodeRecord]) -> pd.DataFrame:
        rows = []
        for i, r in enumerate(records):
            rows.append(
                {
                    "episode": i,
                    "mass_fraction": r.scale_mass[-1] / r.target_mass,
                    "spilled_fraction": r.final_fractions["spilled"],
                    "time_to_target": r.time_to_target,
                    "path_length": float(np.abs(np.diff(r.ee_pos, axis=0)).sum()),
                }
            )
        return pd.DataFrame(rows)


def fake_record(theta: np.ndarray, seed: int, steps: int, source: str) -> EpisodeRecord:
    """A small valid episode: 8 particles, pour rate ~ 1 / theta[0], spill ~ 1 / (1 + theta[1])."""
    rng = np.random.default_rng(seed)
    p, target_fraction, liquid = 8, 0.6, 0.2
    t = (np.arange(steps) + 1) * _DT
    rate = 1.0 / max(float(theta[0]), 0.05)
    spill = float(np.clip(0.3 / (1.0 + 4.0 * max(float(theta[1]), 0.0)), 0, 0.5))
    poured = np.clip(rate * t * 0.3 * (1 + 0.05 * rng.normal()), 0, 1.0)  # share of particles
    n_out = np.floor(poured * p).astype(int)
    n_spill = np.floor(n_out * spill).astype(int)
    n_cont = n_out - n_spill
    outcomes = np.stack([p - n_out, n_cont, np.zeros(steps, int), n_spill], axis=1)
    scale = n_cont * (liquid / p) * 9.81
    final = np.array([0] * outcomes[-1, 0] + [1] * n_cont[-1] + [3] * n_spill[-1])
    ee = np.cumsum(0.001 * rng.normal(size=(steps, 3)) + [0, -rate * 1e-3, 0], axis=0)
    meta = {
        "control_dt": _DT,
        "gravity": 9.81,
        "target_mass": liquid * target_fraction,
        "liquid_mass": liquid,
        "n_particles": p,
        "particle_mass": liquid / p,
        "seed": seed,
        "source": source,
        "container": {
            "center": [0.0, -0.13, 0.0],
            "inner_half": [0.06, 0.06],
            "wall_height": 0.08,
            "rim_band": 0.04,
        },
    }
    z = np.zeros
    return EpisodeRecord(
        time=t,
        ee_pos=ee,
        ee_rpy=z((steps, 3)),
        scale_force=scale,
        torques=z((steps, 7)),
        joint_pos=z((steps, 7)),
        accuracy=np.diff(scale, prepend=0.0),
        effort=z(steps),
        outcomes=outcomes,
        particle_pos=z((steps, p, 3), np.float32),
        link_pos=z((steps, 3, 3)),
        glass_quat=np.tile([1.0, 0, 0, 0], (steps, 1)),
        final_class=final,
        still_pouring=bool(poured[-1] < 1 and n_out[-1] < p),
        meta=meta,
    )


BACKENDS = {"ppo": PPOBackend, "fake": FakeBackend}


def get_backend(name: str) -> Backend:
    """The backend registered under ``name`` (``ppo`` or ``fake``)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose one of {sorted(BACKENDS)}")
    return BACKENDS[name]()
