"""A run's path: ``train_population(snapshot=...)`` and the Polyak-Ruppert average of its
snapshots (``evorew.ppo.checkpoint.average_actor``)."""

import dataclasses

import jax
import numpy as np
import pytest

from evorew.ppo import PPOConfig, train_population
from evorew.ppo.checkpoint import average_actor
from tests.ppo.ppo_toy_env import PointMassEnv
from tests.ppo.test_train import TINY

FOUR = dataclasses.replace(TINY, total_env_steps=4 * TINY.batch_size, keep="last")
W = np.array([[1.0, 4.0, 0.0], [1.0, 4.0, 0.5]])


def _train(config: PPOConfig = FOUR, **kw):
    return train_population(
        lambda n, s: PointMassEnv(n, s), W, [0, 1], config, progress=False, **kw
    )


@pytest.fixture(scope="module")
def path():
    seen: list = []
    res = _train(snapshot_every=2, snapshot=lambda u, cks: seen.append((u, cks)))
    return res, seen


def test_snapshots_come_every_nth_update_and_change_nothing(path):
    res, seen = path
    assert [u for u, _ in seen] == [1, 3]
    assert all(len(cks) == 2 for _, cks in seen)
    assert [ck.meta["update"] for ck in seen[0][1]] == [1, 1]
    assert seen[1][1][0].meta["env_steps"] == 4 * TINY.batch_size
    # the last update's snapshot is the policy the run hands back (keep = "last")
    for snap, final in zip(seen[-1][1], res.checkpoints):
        assert dataclasses.replace(snap, meta=final.meta) == final
    # an earlier one is another policy, and snapshotting leaves the training as it was
    assert seen[0][1][0] != res.checkpoints[0]
    assert _train().checkpoints == res.checkpoints


def test_snapshot_arguments_are_checked():
    with pytest.raises(ValueError, match="give both or neither"):
        _train(snapshot_every=2)
    with pytest.raises(ValueError, match="give both or neither"):
        _train(snapshot=lambda u, cks: None)
    with pytest.raises(ValueError, match="snapshot_every must be an int >= 0"):
        _train(snapshot_every=-1, snapshot=lambda u, cks: None)


def test_average_actor_is_the_mean_of_the_actors_and_the_rest_the_last(path):
    _, seen = path
    a, b = seen[0][1][0], seen[1][1][0]
    avg = average_actor([a, b])
    means = jax.tree.map(
        lambda x, y: (x + y) / 2, a.params["actor"]["mlp"], b.params["actor"]["mlp"]
    )
    for got, want in zip(jax.tree.leaves(avg.params["actor"]["mlp"]), jax.tree.leaves(means)):
        np.testing.assert_allclose(got, want, rtol=1e-6)
    assert not np.allclose(
        jax.tree.leaves(avg.params["actor"]["mlp"])[0], jax.tree.leaves(b.params["actor"]["mlp"])[0]
    )
    np.testing.assert_array_equal(avg.params["actor"]["log_std"], b.params["actor"]["log_std"])
    for got, want in zip(
        jax.tree.leaves(avg.params["critic"]), jax.tree.leaves(b.params["critic"])
    ):
        np.testing.assert_array_equal(got, want)
    assert avg.meta["averaged"] == [1, 3]
    one = average_actor([b])
    for got, want in zip(jax.tree.leaves(one.params), jax.tree.leaves(b.params)):
        np.testing.assert_array_equal(got, want)
    obs = np.random.default_rng(0).normal(size=(5, b.obs_dim)).astype(np.float32)
    assert not np.allclose(avg.policy()(obs), b.policy()(obs))


def test_average_actor_refuses_what_it_cannot_average(path):
    _, seen = path
    with pytest.raises(ValueError, match="at least one"):
        average_actor([])
    ck = seen[0][1][0]
    wide = dataclasses.replace(ck, config=dataclasses.replace(ck.config, actor_hidden=(32,)))
    with pytest.raises(ValueError, match="one member's run"):
        average_actor([ck, wide])
