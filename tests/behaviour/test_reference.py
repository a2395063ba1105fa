"""Choosing the speed reference: baseline configuration, shipped baseline, run median."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from evorew.behaviour import reference as REF
from evorew.behaviour.features import features
from evorew.pour.config import TaskConfig
from tests.behaviour import synth


def pours(behaviour, n, seed):
    rng = np.random.default_rng(seed)
    return [
        synth.synth_record(behaviour, synth.variant(behaviour, rng), seed + i) for i in range(n)
    ]


@pytest.fixture(scope="module")
def table():
    """Fast and slow pours; the slow ones are the baseline configuration."""
    df = features(pours("fast_pour", 4, 0) + pours("slow_pour", 4, 10))
    df["candidate"] = ["c0"] * 4 + ["c1"] * 4
    df[REF.BASELINE_COLUMN] = df["candidate"] == "c1"
    return df


@pytest.fixture()
def shipped(tmp_path):
    """A policy file with a stored measurement (made from base pours) next to it."""
    policy = tmp_path / "baseline_pour.npz"
    policy.write_bytes(b"a policy")
    data = REF.reference_data(pours("base_pour", 5, 20), policy, TaskConfig(), seed=7)
    REF.reference_path(policy).write_text(json.dumps(data))
    return policy, data


def test_the_baseline_configuration_comes_first(table, shipped):
    ref, notes = REF.choose_reference(table, TaskConfig(), shipped[0])
    slow = table.loc[table["candidate"] == "c1", "time_to_target"]
    assert ref.source == "baseline configuration" and notes == []
    assert ref.time_s == pytest.approx(float(np.median(slow)))
    assert ref.detail == "c1: 4/4 episodes"


def test_a_baseline_that_fails_the_task_falls_back_to_the_shipped_policy(table, shipped):
    df = table.copy()
    df.loc[df["candidate"] == "c1", "original_task"] = [True, False, False, False]
    ref, notes = REF.choose_reference(df, TaskConfig(), shipped[0])
    assert ref.source == "shipped baseline policy"
    assert ref.time_s == shipped[1]["time_to_target_s"]
    assert ref.detail == "baseline_pour.npz, 5/5 episodes achieve the task, seed 7"
    assert notes == [
        "baseline configuration: the baseline configuration achieves the original task in only "
        "1/4 episodes"
    ]


def test_the_run_median_is_the_last_resort(table, shipped, tmp_path):
    df = table.drop(columns=REF.BASELINE_COLUMN)
    ref, notes = REF.choose_reference(df, None, shipped[0])
    assert ref.source == "run median"
    assert ref.time_s == pytest.approx(float(np.median(df["time_to_target"])))
    assert notes[1] == "shipped baseline policy: the run's task is unknown, so it is not compared"
    other = dataclasses.replace(TaskConfig(), n_particles=32)
    ref, notes = REF.choose_reference(df, other, shipped[0])
    assert ref.source == "run median" and "n_particles: 32 vs 84" in notes[1]
    assert np.isnan(REF.choose_reference(df.assign(original_task=False), None, None)[0].time_s)


def test_a_stale_or_missing_measurement_is_not_used(shipped):
    policy, _ = shipped
    assert REF.load_shipped(policy, TaskConfig())[0] is not None
    policy.write_bytes(b"a retrained policy")
    ref, why = REF.load_shipped(policy, TaskConfig())
    assert ref is None and "changed since baseline_pour.json was measured" in why
    REF.reference_path(policy).unlink()
    ref, why = REF.load_shipped(policy, TaskConfig())
    assert ref is None and why.startswith("no baseline_pour.json")
    REF.reference_path(policy).write_text("{not json")
    assert "unreadable" in REF.load_shipped(policy)[1]


def test_a_policy_that_does_not_pour_is_no_reference(tmp_path):
    policy = tmp_path / "p.npz"
    policy.write_bytes(b"x")
    with pytest.raises(ValueError, match="achieves the original task in 0/3 episodes"):
        REF.reference_data(pours("no_policy", 3, 0), policy, TaskConfig(), seed=0)


@pytest.mark.slow
def test_measuring_an_untrained_policy_refuses(tmp_path):
    """measure_shipped evaluates the checkpoint in the task; an untrained policy is no pour."""
    import jax

    from evorew.pour.batch import BatchEnv
    from evorew.ppo.checkpoint import Checkpoint
    from evorew.ppo.config import POUR_BASELINE
    from evorew.ppo.learner import init_member

    env = BatchEnv(1, 0)
    state = init_member(jax.random.PRNGKey(0), env.obs_dim, env.act_dim, POUR_BASELINE)
    ck = Checkpoint.from_member(state, POUR_BASELINE, np.ones(3), env.obs_dim, env.act_dim)
    path = ck.save(tmp_path / "untrained.npz")
    with pytest.raises(ValueError, match="no base pour to refer to"):
        REF.measure_shipped(path, episodes=2)
    assert not REF.reference_path(path).exists()


def _liquids(times: dict[str, list[float]], base: str) -> pd.DataFrame:
    """A table of the same 3 episodes (seed 5) for each candidate of ``times`` (NaN: missed)."""
    rows = [
        {
            "candidate": c,
            "seed": 5,
            "episode": i,
            "time_to_target": t,
            "original_task": bool(np.isfinite(t)),
            "still_pouring": False,
            REF.BASELINE_COLUMN: c == base,
        }
        for c, ts in times.items()
        for i, t in enumerate(ts)
    ]
    return pd.DataFrame(rows)


def test_a_pour_is_timed_against_the_baseline_on_the_same_episode():
    """The liquid of episode i takes the baseline 1, 2 or 4 s: a policy twice as fast on each is
    0.5 x the reference (2 s) paired, though its own times span 0.5-2 s."""
    df = _liquids(
        {"b": [1.0, 2.0, np.nan], "f": [0.5, 1.0, 2.0], "s": [np.nan, 4.0, 7.0]}, base="b"
    )
    t = REF.paired_times(df, 2.0)
    # b is the reference on its episodes; f is paired on 0 and 1 and its third episode (which the
    # baseline missed) gets its median ratio; s misses episode 0 and keeps its 2x on episode 2
    np.testing.assert_allclose(t, [2.0, 2.0, np.nan, 1.0, 1.0, 1.0, np.nan, 4.0, 4.0])
    assert REF.paired_count(df) == 3  # f twice, s once
    assert REF.paired_count(df.assign(seed=[5, 5, 5, 6, 6, 6, 6, 6, 6])) == 0  # other episodes
    # without a baseline pour, or the episode keys, the raw times
    raw = df["time_to_target"].to_numpy()
    np.testing.assert_array_equal(
        REF.paired_times(df.assign(**{REF.BASELINE_COLUMN: False}), 2.0), raw
    )
    np.testing.assert_array_equal(REF.paired_times(df.drop(columns="seed"), 2.0), raw)
