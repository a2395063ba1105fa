"""The policy's temporal smoothness term (``PPOConfig.smooth_coef``, CAPS): measured on every
update, off by default, and where the reward prices nothing it keeps the policy's action still."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from evorew.ppo import PPOConfig, losses, networks, train_population
from tests.ppo.ppo_toy_env import PointMassEnv


def test_action_change_is_the_mean_step_distance_within_episodes():
    mean = jnp.array([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0]])
    nxt = jnp.array([[3.0, 4.0], [3.0, 4.0], [9.0, 9.0]])
    change, share = losses.action_change(mean, nxt, jnp.array([1.0, 1.0, 0.0]))
    assert float(change) == pytest.approx((5.0 + 1e-4) / 2, abs=1e-4)
    assert float(share) == pytest.approx(2 / 3)
    # no step continues an episode: nothing to average, and no NaN
    change, _ = losses.action_change(mean, nxt, jnp.zeros(3))
    assert float(change) == 0.0


def _batch(cfg, with_next):
    params = networks.init_params(jax.random.PRNGKey(0), 3, 2, cfg)
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 3))
    mean, log_std = networks.actor(params, obs, cfg.activation)
    act = networks.sample(jax.random.PRNGKey(2), mean, log_std)
    values = networks.critic(params, obs, cfg.activation)
    extra = {}
    if with_next:
        extra = dict(next_obs=jnp.roll(obs, -1, axis=0), next_same=jnp.ones(8))
    batch = losses.Batch(
        obs,
        act,
        networks.log_prob(act, mean, log_std),
        values,
        jnp.arange(8.0),
        values + 1.0,
        jnp.zeros((8, 0)),
        **extra,
    )
    return params, batch


def test_the_term_enters_the_loss_only_when_asked():
    cfg = PPOConfig(envs_per_member=2, rollout_steps=4, minibatches=1, total_env_steps=8)
    params, plain = _batch(cfg, False)
    _, with_next = _batch(cfg, True)
    loss0, m0 = losses.ppo_loss(params, plain, cfg)
    loss1, m1 = losses.ppo_loss(params, with_next, cfg)
    assert np.isnan(float(m0["action_change"])) and float(m1["action_change"]) > 0
    assert float(loss1) == pytest.approx(float(loss0), abs=1e-7)  # off by default
    loss2, m2 = losses.ppo_loss(params, with_next, cfg.replace(smooth_coef=0.5))
    want = float(loss0) + 0.5 * float(m1["action_change"])
    assert float(loss2) == pytest.approx(want, abs=1e-6)


def test_a_bad_coefficient_is_refused():
    with pytest.raises(ValueError, match="smooth_coef"):
        PPOConfig(smooth_coef=-1.0)


class IndifferentEnv(PointMassEnv):
    """The point mass whose reward is noise that no action changes: the policy gradient is
    pure noise, as after a pour, where the reward prices nothing."""

    def step(self, action):
        obs, terms, done, info = super().step(action)
        terms[:, 0] = np.array([r.normal() for r in self._rngs], np.float32)
        terms[:, 2] = 0.0
        return obs, terms, done, info


#: A short run on :class:`IndifferentEnv`.
INDIFFERENT = PPOConfig(
    envs_per_member=16,
    rollout_steps=20,
    minibatches=2,
    total_env_steps=16 * 20 * 30,
    actor_hidden=(32, 32),
    lr=3e-3,
    lr_schedule="constant",
    init_log_std=-1.0,
)


@pytest.mark.slow
def test_where_the_reward_is_indifferent_the_term_keeps_the_action_still():
    cfg, w = INDIFFERENT, np.array([[1.0, 1e6, 0.0]])
    change = {}
    for coef in (0.0, 1.0):
        r = train_population(
            lambda n, s: IndifferentEnv(n, s), w, [0], cfg.replace(smooth_coef=coef)
        )
        change[coef] = r.metrics["action_change"].iloc[-5:].mean()
    assert change[1.0] < 0.3 * change[0.0], change


def test_the_spatial_term_is_the_mean_change_under_the_perturbation_and_enters_only_when_asked():
    mean = jnp.array([[0.0, 0.0], [1.0, 1.0]])
    near = jnp.array([[3.0, 4.0], [1.0, 1.0]])
    assert float(losses.action_sensitivity(mean, near)) == pytest.approx(2.5, abs=1e-3)
    cfg = PPOConfig(envs_per_member=2, rollout_steps=4, minibatches=1, total_env_steps=8)
    params, plain = _batch(cfg, False)
    near_batch = plain._replace(near_obs=plain.obs + 0.1)
    loss0, m0 = losses.ppo_loss(params, plain, cfg)
    loss1, m1 = losses.ppo_loss(params, near_batch, cfg)
    assert np.isnan(float(m0["action_sensitivity"])) and float(m1["action_sensitivity"]) > 0
    assert float(loss1) == pytest.approx(float(loss0), abs=1e-7)  # off by default
    loss2, _ = losses.ppo_loss(params, near_batch, cfg.replace(spatial_coef=2.0))
    want = float(loss0) + 2.0 * float(m1["action_sensitivity"])
    assert float(loss2) == pytest.approx(want, abs=1e-6)
    for bad in (dict(spatial_coef=-1.0), dict(spatial_sigma=0.0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            PPOConfig(**bad)


@pytest.mark.slow
def test_the_spatial_term_lowers_the_policys_gain_on_its_observation():
    """Where the reward is indifferent, nothing asks the policy to react to what it observes,
    so its gain on the observation is free; the term lowers it."""
    cfg, w = INDIFFERENT.replace(spatial_sigma=0.3), np.array([[1.0, 1e6, 0.0]])
    gain = {}
    for coef in (0.0, 1.0):
        r = train_population(
            lambda n, s: IndifferentEnv(n, s), w, [0], cfg.replace(spatial_coef=coef)
        )
        assert np.isnan(r.metrics["action_sensitivity"]).all() == (coef == 0)
        ck = r.checkpoints[0]
        pol = ck.policy()
        obs = np.random.default_rng(0).normal(size=(256, ck.obs_dim)).astype(np.float32)
        gain[coef] = np.abs(pol(obs) - pol(obs + 0.1)).mean()
    assert gain[1.0] < 0.5 * gain[0.0], gain
