"""A seed fixes a candidate: on the pour task, one trained and evaluated alone or third in a
chunk of four beside other weights and seeds gives the same checkpoint, training curve and
evaluation records, bit for bit (with correlated, annealed exploration noise, the state that the
acting step carries from step to step; tests/ppo/test_train.py covers white noise too)."""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evorew.pour.config import TaskConfig
from evorew.pour.episode import EpisodeRecord
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.config import PPOConfig
from evorew.search.executors import CandidateJob, ChunkSettings, run_chunk

pytestmark = pytest.mark.slow

#: Two updates of 2 simulations x 25 steps per member in a 1 s task; two evaluation episodes.
SETTINGS = ChunkSettings(
    TaskConfig(episode_seconds=1.0),
    PPOConfig(
        envs_per_member=2,
        rollout_steps=25,
        minibatches=2,
        epochs=1,
        total_env_steps=100,
        actor_hidden=(16,),
        critic_hidden=(16,),
        noise_correlation=0.875,
        final_log_std=-1.0,
        keep="last",
    ),
    eval_episodes=2,
    eval_seed=7,
)
TIMING = ["steps_per_s", "wall_s", "rollout_s", "physics_s", "learn_s"]


def _checkpoint(data: bytes) -> Checkpoint:
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "c.npz").write_bytes(data)
        return Checkpoint.load(Path(d) / "c.npz")


def _record(data: bytes) -> EpisodeRecord:
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "e.npz").write_bytes(data)
        return EpisodeRecord.load(Path(d) / "e.npz")


def _assert_same_record(a: EpisodeRecord, b: EpisodeRecord) -> None:
    for f in dataclasses.fields(EpisodeRecord):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_a_candidate_trains_and_evaluates_the_same_alone_and_in_a_chunk():
    me = CandidateJob("me", (1.0, 3.0, 0.5), seed=11)
    others = [
        CandidateJob("a", (1.0, 1.0, 0.0), seed=2),
        CandidateJob("b", (1.0, 8.0, 1.0), seed=3),
        CandidateJob("c", (1.0, 3.0, 0.1), seed=4),
    ]
    (alone,) = run_chunk([me], SETTINGS)
    inside = run_chunk([others[0], others[1], me, others[2]], SETTINGS)[2]
    assert alone.status == inside.status == "done", (alone.reason, inside.reason)
    assert _checkpoint(inside.checkpoint) == _checkpoint(alone.checkpoint)
    pd.testing.assert_frame_equal(
        inside.metrics.drop(columns=TIMING), alone.metrics.drop(columns=TIMING)
    )
    assert len(inside.episodes) == len(alone.episodes) == SETTINGS.eval_episodes
    for x, y in zip(inside.episodes, alone.episodes, strict=True):
        _assert_same_record(_record(x), _record(y))
    pd.testing.assert_frame_equal(inside.features, alone.features)
    timing = ("train_seconds", "eval_seconds")
    np.testing.assert_equal(  # NaN (no time to target) equals NaN here
        {k: v for k, v in inside.summary.items() if k not in timing},
        {k: v for k, v in alone.summary.items() if k not in timing},
    )


def test_the_noise_check_scores_the_trained_noisy_policy_beside_its_mean():
    """With ``noise_check`` a policy is also run with the noise it was trained with (here std
    exp(-1)) over the same episodes; its fill and return are stored beside the mean's, and a
    second evaluation repeats them (the noise is seeded by the evaluation seed)."""
    from evorew.search.executors import episode_returns

    settings = dataclasses.replace(SETTINGS, noise_check=True)
    me = CandidateJob("me", (1.0, 3.0, 0.5), seed=11)
    (a,) = run_chunk([me], settings)
    (b,) = run_chunk([me], settings)
    assert a.status == "done", a.reason
    s = a.summary
    records = [_record(e) for e in a.episodes]
    assert s["eval_return_mean"] == pytest.approx(episode_returns(records, me.weights).mean())
    assert np.isfinite([s["sampled_poured_mean"], s["sampled_return_mean"]]).all()
    assert s["sampled_return_mean"] != s["eval_return_mean"]  # the noise acted
    assert {k: b.summary[k] for k in ("sampled_poured_mean", "sampled_return_mean")} == {
        k: s[k] for k in ("sampled_poured_mean", "sampled_return_mean")
    }
    (off,) = run_chunk([me], SETTINGS)
    assert "sampled_return_mean" not in off.summary
    assert off.summary["eval_return_mean"] == s["eval_return_mean"]
