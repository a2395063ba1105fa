"""``benchmarks/gradient_snr.py``: policy gradients of independent batches, and how well they
agree."""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
import pytest

from evorew.pour.config import TaskConfig
from evorew.ppo.checkpoint import Checkpoint
from tests.scripts import load_script

BASELINE = Path(__file__).resolve().parents[2] / "assets" / "baseline_pour.npz"


def _bench():
    return load_script("benchmarks/gradient_snr.py")


def test_agreement_tells_a_shared_direction_from_noise():
    rng = np.random.default_rng(0)
    direction = rng.normal(size=500)
    shared = direction + 0.1 * rng.normal(size=(6, 500))
    noise = rng.normal(size=(6, 500))
    a, b = _bench().agreement(shared), _bench().agreement(noise)
    assert a["cos"] > 0.95 and a["snr"] > 50
    assert abs(b["cos"]) < 0.1 and abs(b["snr"]) < 0.1


@pytest.mark.slow
def test_each_batch_gives_its_own_gradient_of_the_actor():
    ck = Checkpoint.load(BASELINE)
    task = TaskConfig(episode_seconds=2.0)
    bench = _bench()
    g, corr = bench.gradients(ck, -2.0, batches=2, envs=4, seed=0, task=task)
    n_actor = sum(np.asarray(x).size for x in jax.tree.leaves(ck.params["actor"]["mlp"]))
    assert g.shape == (2, n_actor) and corr.shape == (2,)
    assert np.isfinite(g).all() and np.isfinite(corr).all()
    assert not np.allclose(g[0], g[1])  # independent episodes
    again, _ = bench.gradients(ck, -2.0, batches=2, envs=4, seed=0, task=task)
    np.testing.assert_allclose(again, g, rtol=1e-5, atol=1e-7)  # seeded: repeatable
    other, _ = bench.gradients(ck, -4.0, batches=2, envs=4, seed=0, task=task)
    assert not np.allclose(other, g)


@pytest.mark.slow
def test_the_pour_and_the_wait_parts_sum_to_the_batchs_policy_gradient():
    """Split at any time, the two parts add up to the gradient the loss gives (its actor part:
    no entropy term, no smoothness term without their samples); split at 0 the wait is all of
    it. The step down each part moves the wait's x command by a finite amount, and the
    sample-weighted mean |advantage| of the two phases is that of the whole batch."""
    ck = Checkpoint.load(BASELINE)
    task = TaskConfig(episode_seconds=2.0)
    bench = _bench()
    full, _ = bench.gradients(ck, -2.0, batches=2, envs=4, seed=0, task=task)
    split = bench.phase_gradients(ck, -2.0, batches=2, envs=4, seed=0, task=task, wait_from=1.0)
    np.testing.assert_allclose(split["pour"] + split["wait"], full, rtol=1e-4, atol=1e-6)
    assert np.linalg.norm(split["pour"]) > 0 and np.linalg.norm(split["wait"]) > 0
    at0 = bench.phase_gradients(ck, -2.0, batches=2, envs=4, seed=0, task=task, wait_from=0.0)
    np.testing.assert_allclose(at0["wait"], full, rtol=1e-4, atol=1e-6)
    assert np.all(at0["pour"] == 0)
    assert np.isfinite(split["park_wait"]).all() and np.isfinite(split["park_pour"]).all()
    steps = task.episode_steps
    share = int(round(1.0 * task.control_hz)) / steps  # the pour's share of the samples
    whole = share * split["adv_pour"] + (1 - share) * split["adv_wait"]
    assert np.all(whole > 0) and np.all(whole <= 1.0 + 1e-6)  # E|z| <= sqrt(E z^2) = 1


@pytest.mark.slow
def test_the_effort_push_is_the_paired_difference_and_vanishes_without_an_effort_weight():
    """Scored on the same batches, the push is with - without; a checkpoint whose own w_e is 0
    has no effort term to push with, so its push is exactly 0."""
    import dataclasses

    ck = Checkpoint.load(BASELINE)
    task = TaskConfig(episode_seconds=2.0)
    bench = _bench()
    r = bench.effort_push(ck, -2.0, batches=2, envs=4, seed=0, task=task, wait_from=1.0)
    np.testing.assert_allclose(r["push"], r["with"] - r["without"])
    assert ck.weights[2] > 0 and not np.allclose(r["with"], r["without"])
    zero = np.array(ck.weights, np.float32)
    zero[2] = 0.0
    z = bench.effort_push(
        dataclasses.replace(ck, weights=zero),
        -2.0,
        batches=2,
        envs=4,
        seed=0,
        task=task,
        wait_from=1.0,
    )
    np.testing.assert_array_equal(z["push"], 0.0)
