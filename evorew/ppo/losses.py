"""GAE and the PPO losses, as pure array functions (shapes ``[T, B]`` for time and batch)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from evorew.ppo import networks
from evorew.ppo.config import PPOConfig


def gae(
    rewards: jax.Array,
    values: jax.Array,
    dones: jax.Array,
    last_value: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation by a reverse ``lax.scan``.

    ``done[t]`` means the transition at step t ended its episode (a true terminal: no bootstrap
    from the next observation, which belongs to the next episode).

    Args:
      rewards, values, dones: [T, B]; ``values[t] = V(s_t)``.
      last_value: [B] ``V(s_T)``, the value of the observation after the last step.

    Returns:
      (advantages [T, B], returns = advantages + values [T, B]).
    """
    next_values = jnp.concatenate([values[1:], last_value[None]], axis=0)
    not_done = 1.0 - dones.astype(values.dtype)

    def step(adv, xs):
        r, v, nv, nd = xs
        delta = r + gamma * nv * nd - v
        adv = delta + gamma * lam * nd * adv
        return adv, adv

    xs = (rewards, values, next_values, not_done)
    _, adv = jax.lax.scan(step, jnp.zeros_like(last_value), xs, reverse=True)
    return adv, adv + values


def clipped_surrogate(
    logp: jax.Array, old_logp: jax.Array, adv: jax.Array, clip_eps: float
) -> jax.Array:
    """PPO policy loss ``mean(max(-A r, -A clip(r, 1-eps, 1+eps)))``, ``r = exp(logp - old)``.

    All arrays share one shape ``[B]``; returns a scalar.
    """
    ratio = jnp.exp(logp - old_logp)
    return jnp.mean(jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps)))


def value_loss(
    value: jax.Array, old_value: jax.Array, returns: jax.Array, clip_eps: float, clipped: bool
) -> jax.Array:
    """``0.5 * mean((v - R)^2)``, or with ``clipped`` the max against ``old + clip(v - old)``."""
    err = (value - returns) ** 2
    if clipped:
        v_clip = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
        err = jnp.maximum(err, (v_clip - returns) ** 2)
    return 0.5 * jnp.mean(err)


class Batch(NamedTuple):
    """A flat batch of samples ``[B, ...]`` for the loss."""

    obs: jax.Array  # [B, D] normalised observations the policy saw
    actions: jax.Array  # [B, A] unclipped actions
    logp: jax.Array  # [B] behaviour log-probability
    values: jax.Array  # [B] behaviour value estimate
    adv: jax.Array  # [B]
    returns: jax.Array  # [B]
    critic_obs: jax.Array  # [B, C] normalised critic-only state (C = 0 without one)
    next_obs: jax.Array | None = None  # [B, D] normalised observation after the sample's step
    next_same: jax.Array | None = None  # [B] 1 where next_obs is the same episode's, else 0
    near_obs: jax.Array | None = None  # [B, D] obs plus a small perturbation (spatial_coef)


def action_change(
    mean: jax.Array, next_mean: jax.Array, same: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """CAPS's temporal term: the mean Euclidean distance between the policy's mean actions
    ``[B, A]`` at consecutive steps of one episode (``same`` [B] masks the steps whose next
    observation starts a new episode), and the share of samples it averages over. The
    distance is ``sqrt(d^2 + 1e-8)``, so that its gradient is finite where the means agree."""
    dist = jnp.sqrt(jnp.sum((mean - next_mean) ** 2, axis=-1) + 1e-8)
    n = jnp.sum(same)
    return jnp.sum(same * dist) / jnp.maximum(n, 1.0), n / same.shape[0]


def action_sensitivity(mean: jax.Array, near_mean: jax.Array) -> jax.Array:
    """CAPS's spatial term: the mean Euclidean distance between the policy's mean actions
    ``[B, A]`` at the observations and at perturbed ones (``sqrt(d^2 + 1e-8)``, finite
    gradient where they agree)."""
    return jnp.mean(jnp.sqrt(jnp.sum((mean - near_mean) ** 2, axis=-1) + 1e-8))


def ppo_loss(params: networks.Params, batch: Batch, config: PPOConfig) -> tuple[jax.Array, dict]:
    """Total loss ``pg - ent_coef * entropy + vf_coef * value_loss + smooth_coef *
    action_change + spatial_coef * action_sensitivity`` and diagnostics (``action_change``, the
    policy's mean step-to-step change of its mean action, is reported whenever the batch has
    ``next_obs``; ``action_sensitivity``, its change under the perturbation, whenever it has
    ``near_obs``; NaN otherwise)."""
    mean, log_std = networks.actor(params, batch.obs, config.activation)
    logp = networks.log_prob(batch.actions, mean, log_std)
    adv = batch.adv
    if config.normalize_advantages:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg = clipped_surrogate(logp, batch.logp, adv, config.clip_eps)
    value = networks.critic(
        params, networks.critic_input(batch.obs, batch.critic_obs), config.activation
    )
    vl = value_loss(value, batch.values, batch.returns, config.clip_eps, config.clip_value_loss)
    ent = networks.entropy(log_std)
    loss = pg - config.ent_coef * ent + config.vf_coef * vl
    change = jnp.float32(jnp.nan)
    if batch.next_obs is not None:
        next_mean, _ = networks.actor(params, batch.next_obs, config.activation)
        change, _ = action_change(mean, next_mean, batch.next_same)
        if config.smooth_coef > 0:
            loss = loss + config.smooth_coef * change
    sensitivity = jnp.float32(jnp.nan)
    if batch.near_obs is not None:
        near_mean, _ = networks.actor(params, batch.near_obs, config.activation)
        sensitivity = action_sensitivity(mean, near_mean)
        if config.spatial_coef > 0:
            loss = loss + config.spatial_coef * sensitivity
    log_ratio = logp - batch.logp
    ratio = jnp.exp(log_ratio)
    return loss, {
        "loss": loss,
        "policy_loss": pg,
        "value_loss": vl,
        "entropy": ent,
        "action_change": change,
        "action_sensitivity": sensitivity,
        "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
        "clip_frac": jnp.mean((jnp.abs(ratio - 1.0) > config.clip_eps).astype(jnp.float32)),
    }
