"""Exploration noise: correlated (AR(1)) action noise and the annealed log-std cap."""

import jax
import numpy as np
import pytest

from evorew.ppo import Checkpoint, PPOConfig, networks, train_population
from tests.ppo.ppo_toy_env import PointMassEnv
from tests.ppo.test_train import TINY, make_env


def _noise_sequence(c: float, steps: int = 20000) -> np.ndarray:
    key, z = jax.random.PRNGKey(0), np.zeros(4, np.float32)
    out = []
    for _ in range(steps):
        key, sub = jax.random.split(key)
        z = networks.correlated_noise(sub, z, c)
        out.append(np.asarray(z))
    return np.array(out)


@pytest.mark.parametrize("c", [0.0, 0.875])
def test_correlated_noise_has_unit_variance_and_the_asked_for_correlation(c):
    z = _noise_sequence(c)[200:]  # past the start-up from zero
    assert np.allclose(z.var(0), 1.0, atol=0.1)
    lag1 = np.mean([np.corrcoef(z[:-1, j], z[1:, j])[0, 1] for j in range(4)])
    assert lag1 == pytest.approx(c, abs=0.03)


def test_white_noise_is_the_plain_normal_draw():
    key = jax.random.PRNGKey(3)
    z = networks.correlated_noise(key, np.ones((2, 3), np.float32), 0.0)
    np.testing.assert_array_equal(np.asarray(z), np.asarray(jax.random.normal(key, (2, 3))))


def test_noise_settings_are_validated():
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="noise_correlation"):
            PPOConfig(noise_correlation=bad)
    with pytest.raises(ValueError, match="final_log_std"):
        PPOConfig(init_log_std=-2.0, final_log_std=-1.0, keep="last")
    with pytest.raises(ValueError, match="keep='last'"):
        PPOConfig(final_log_std=-3.0, keep="best")
    cfg = PPOConfig(
        keep="last",
        init_log_std=-2.0,
        final_log_std=-4.0,
        envs_per_member=4,
        rollout_steps=10,
        minibatches=2,
        total_env_steps=400,
    )
    assert cfg.num_updates == 10
    assert cfg.log_std_ceiling(0) == pytest.approx(-2.2)
    assert cfg.log_std_ceiling(9) == pytest.approx(-4.0)
    assert PPOConfig().log_std_ceiling(3) is None
    late = cfg.replace(anneal_start=0.5)
    assert [late.log_std_ceiling(u) for u in (0, 4)] == [-2.0, -2.0]
    assert late.log_std_ceiling(6) == pytest.approx(-2.8)
    assert late.log_std_ceiling(9) == pytest.approx(-4.0)
    held = cfg.replace(anneal_start=0.2, anneal_end=0.6)
    assert held.log_std_ceiling(3) == pytest.approx(-3.0)
    assert held.log_std_ceiling(5) == held.log_std_ceiling(9) == pytest.approx(-4.0)
    with pytest.raises(ValueError, match="anneal_start"):
        PPOConfig(anneal_start=1.0)
    with pytest.raises(ValueError, match="anneal_end"):
        PPOConfig(anneal_start=0.5, anneal_end=0.5)


@pytest.mark.slow
def test_the_log_std_ends_at_the_cap_and_correlated_training_is_seeded():
    cfg = TINY.replace(
        total_env_steps=4 * TINY.batch_size,
        init_log_std=-1.0,
        final_log_std=-3.0,
        noise_correlation=0.8,
        keep="last",
    )
    w = np.array([[1.0, 4.0, 0.0]])
    a = train_population(make_env, w, [0], cfg, progress=False)
    b = train_population(make_env, w, [0], cfg, progress=False)
    assert a.checkpoints[0] == b.checkpoints[0]
    log_std = np.asarray(a.checkpoints[0].params["actor"]["log_std"])
    assert np.all(log_std <= -3.0 + 1e-6)
    white = train_population(make_env, w, [0], cfg.replace(noise_correlation=0.0), progress=False)
    assert white.checkpoints[0] != a.checkpoints[0]


def test_a_stochastic_checkpoint_policy_carries_its_correlated_noise(tmp_path):
    cfg = TINY.replace(init_log_std=0.0, noise_correlation=0.95)
    ck = train_population(make_env, np.array([[1.0, 4.0, 0.0]]), [0], cfg, progress=False)
    ck = Checkpoint.load(ck.checkpoints[0].save(tmp_path / "c.npz"))
    env = PointMassEnv(64, 0)
    obs = env.reset(0)
    det, sto = ck.policy(), ck.policy(deterministic=False)
    noise = [sto(obs) - det(obs) for _ in range(40)]
    d = np.array(noise)[:, np.abs(det(obs)).max(1) < 0.5]  # rows away from the clip
    lag1 = np.corrcoef(d[:-1].ravel(), d[1:].ravel())[0, 1]
    assert lag1 > 0.8


@pytest.mark.slow
def test_an_annealed_child_explores_again_from_init_log_std():
    """A parent trained down to almost no noise hands its child the config's starting noise."""
    w = np.array([[1.0, 4.0, 0.0]])
    parent = train_population(make_env, w, [0], TINY.replace(init_log_std=-3.0), progress=False)
    cfg = TINY.replace(
        total_env_steps=2 * TINY.batch_size, init_log_std=-1.0, final_log_std=-1.5, keep="last"
    )
    child = train_population(make_env, w, [0], cfg, init=parent.checkpoints, progress=False)
    log_std = np.asarray(child.checkpoints[0].params["actor"]["log_std"])
    assert np.all(log_std > -1.6) and np.all(log_std <= -1.5 + 1e-6)
