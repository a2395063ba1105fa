"""GAE and the PPO loss terms against plain references."""

import jax.numpy as jnp
import numpy as np
import pytest

from evorew.ppo import losses, networks
from evorew.ppo.config import PPOConfig


def gae_loop(rewards, values, dones, last_value, gamma, lam):
    """CleanRL's Python-loop GAE (true terminals: done[t] cuts the bootstrap from t+1)."""
    t_len = len(rewards)
    adv = np.zeros_like(rewards)
    last = np.zeros_like(last_value)
    for t in reversed(range(t_len)):
        next_v = last_value if t == t_len - 1 else values[t + 1]
        nd = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_v * nd - values[t]
        last = delta + gamma * lam * nd * last
        adv[t] = last
    return adv, adv + values


@pytest.mark.parametrize("gamma,lam", [(0.99, 0.95), (0.9, 1.0), (1.0, 0.0)])
def test_gae_scan_equals_python_loop(gamma, lam):
    rng = np.random.default_rng(0)
    r = rng.normal(size=(17, 5)).astype(np.float32)
    v = rng.normal(size=(17, 5)).astype(np.float32)
    d = rng.random((17, 5)) < 0.2
    lv = rng.normal(size=5).astype(np.float32)
    adv, ret = losses.gae(
        jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.asarray(lv), gamma, lam
    )
    ref_adv, ref_ret = gae_loop(r, v, d.astype(np.float32), lv, gamma, lam)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_terminal_does_not_bootstrap():
    # One env, 2 steps, done at step 0: A_0 = r_0 - V_0 exactly, whatever V_1 is.
    adv, _ = losses.gae(
        jnp.array([[1.0], [0.0]]),
        jnp.array([[0.5], [100.0]]),
        jnp.array([[True], [False]]),
        jnp.array([7.0]),
        0.9,
        0.8,
    )
    assert float(adv[0, 0]) == pytest.approx(0.5)
    assert float(adv[1, 0]) == pytest.approx(0.0 + 0.9 * 7.0 - 100.0)


def test_clipped_surrogate_hand_computed():
    # ratios 0.5, 1, 1.5, 1.5 with advantages 1, -1, 1, -1 and eps 0.2:
    # max(-0.5, -0.8) = -0.5; max(1, 1) = 1; max(-1.5, -1.2) = -1.2; max(1.5, 1.2) = 1.5
    ratio = np.array([0.5, 1.0, 1.5, 1.5])
    old = np.array([0.3, -1.0, 2.0, 0.1])
    logp = jnp.asarray(old + np.log(ratio))
    adv = jnp.array([1.0, -1.0, 1.0, -1.0])
    got = losses.clipped_surrogate(logp, jnp.asarray(old), adv, 0.2)
    assert float(got) == pytest.approx((-0.5 + 1.0 - 1.2 + 1.5) / 4, abs=1e-6)


def test_value_loss_hand_computed():
    v, old, ret = jnp.array([1.0, 2.0]), jnp.array([0.0, 2.0]), jnp.array([2.0, 1.0])
    # unclipped: 0.5 * mean(1, 1) = 0.5; clipped: v_clip = (0.2, 2) -> max(1, 3.24), max(1, 1)
    assert float(losses.value_loss(v, old, ret, 0.2, clipped=False)) == pytest.approx(0.5)
    assert float(losses.value_loss(v, old, ret, 0.2, clipped=True)) == pytest.approx(1.06)


def test_gaussian_log_prob_and_entropy_match_formula():
    x, mean, log_std = np.array([0.3, -1.0]), np.array([0.0, 0.5]), np.array([0.1, -0.4])
    std = np.exp(log_std)
    ref = np.sum(-0.5 * ((x - mean) / std) ** 2 - np.log(std * np.sqrt(2 * np.pi)))
    assert float(networks.log_prob(jnp.asarray(x), jnp.asarray(mean), jnp.asarray(log_std))) == (
        pytest.approx(ref, rel=1e-5)
    )
    ent_ref = np.sum(0.5 * np.log(2 * np.pi * np.e * std**2))
    assert float(networks.entropy(jnp.asarray(log_std))) == pytest.approx(ent_ref, rel=1e-5)


def test_ppo_loss_at_behaviour_policy():
    # When the batch was produced by these very parameters the ratio is 1: no KL, no clipping,
    # and with normalised advantages the policy loss is -mean(normalised adv) = 0.
    import jax

    cfg = PPOConfig(
        envs_per_member=2, rollout_steps=4, minibatches=1, total_env_steps=8, ent_coef=0.1
    )
    params = networks.init_params(jax.random.PRNGKey(0), 3, 2, cfg)
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 3))
    mean, log_std = networks.actor(params, obs, cfg.activation)
    act = networks.sample(jax.random.PRNGKey(2), mean, log_std)
    values = networks.critic(params, obs, cfg.activation)
    batch = losses.Batch(
        obs,
        act,
        networks.log_prob(act, mean, log_std),
        values,
        jnp.arange(8.0),
        values + 1.0,
        jnp.zeros((8, 0)),
    )
    loss, m = losses.ppo_loss(params, batch, cfg)
    assert float(m["approx_kl"]) == pytest.approx(0.0, abs=1e-6)
    assert float(m["clip_frac"]) == 0.0
    assert float(m["policy_loss"]) == pytest.approx(0.0, abs=1e-6)
    assert float(m["value_loss"]) == pytest.approx(0.5)
    assert float(loss) == pytest.approx(-0.1 * float(m["entropy"]) + 0.5 * 0.5, abs=1e-5)
