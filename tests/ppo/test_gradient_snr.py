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
