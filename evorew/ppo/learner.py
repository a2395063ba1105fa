"""The pure core of population PPO: member state, the acting function and the update.

Every function here works on ONE member; :func:`make_act` and :func:`make_update` map them over
a leading population axis ``P`` with :func:`population_map` and ``jax.jit`` the result, so a
whole population acts in one call per control step and updates in one call per rollout. Reward
weights enter the update as a traced ``[P, 3]`` array, so one compilation serves any weights.
The jitted functions are cached per config, so repeated training calls with one config compile
once per shape.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from evorew import reward as reward_mod
from evorew.ppo import losses, networks
from evorew.ppo.config import ADAPTIVE_LR_RANGE, PPOConfig
from evorew.ppo.normalize import RunningStats, normalize, scale_rewards, stats_init, stats_update


class MemberState(NamedTuple):
    """Everything one member's learning carries from update to update."""

    params: networks.Params
    opt_state: Any  # optax state of make_optimizer(config)
    obs_stats: RunningStats  # [D] observation statistics
    ret_stats: RunningStats  # [1] discounted-return statistics for reward scaling
    ret_acc: jax.Array  # [E] running discounted return per env
    key: jax.Array  # PRNG key for minibatch shuffling
    critic_stats: RunningStats  # [C] statistics of the critic-only state (C = 0: none)


class Rollout(NamedTuple):
    """One member's rollout, ``[T, E, ...]``."""

    obs: jax.Array  # [T, E, D] normalised observations the policy saw
    raw_obs: jax.Array  # [T, E, D] raw observations (for the normaliser)
    actions: jax.Array  # [T, E, A] unclipped actions
    logp: jax.Array  # [T, E]
    values: jax.Array  # [T, E]
    terms: jax.Array  # [T, E, 3] reward terms in evorew.reward.TERMS order
    dones: jax.Array  # [T, E] bool
    last_obs: jax.Array  # [E, D] normalised observation after the last step
    critic_obs: jax.Array  # [T, E, C] normalised critic-only state (C = 0 without one)
    raw_critic_obs: jax.Array  # [T, E, C] raw critic-only state (for its normaliser)
    last_critic_obs: jax.Array  # [E, C] normalised critic-only state after the last step


def lr_schedule(config: PPOConfig) -> optax.Schedule:
    """Learning rate as a function of the optimiser step (minibatch count)."""
    if config.lr_schedule == "constant":
        return optax.constant_schedule(config.lr)
    steps = config.num_updates * config.epochs * config.minibatches
    if config.lr_schedule == "anneal":
        start = round(config.anneal_start * steps)
        return optax.join_schedules(
            [
                optax.constant_schedule(config.lr),
                optax.linear_schedule(config.lr, 0.0, steps - start),
            ],
            [start],
        )
    return optax.linear_schedule(config.lr, 0.0, steps)


def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """``chain(clip_by_global_norm, adam(schedule))``; with the ``adaptive`` schedule the
    rate is a hyperparameter in the optimiser's state (``optax.inject_hyperparams``), which
    :func:`adapt_lr` moves."""
    if config.lr_schedule == "adaptive":
        adam = optax.inject_hyperparams(optax.adam)(learning_rate=config.lr, eps=1e-5)
    else:
        adam = optax.adam(lr_schedule(config), eps=1e-5)
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), adam)


def adapt_lr(config: PPOConfig, opt_state: Any, kl: jax.Array) -> Any:
    """The optimiser state with its ``adaptive`` rate moved for a minibatch of KL ``kl``
    (``PPOConfig.lr_schedule``); the state itself for the other schedules."""
    if config.lr_schedule != "adaptive":
        return opt_state
    clip_state, adam_state = opt_state
    lr = adam_state.hyperparams["learning_rate"]
    lo, hi = ADAPTIVE_LR_RANGE
    lr = jnp.where(kl > 2.0 * config.desired_kl, jnp.maximum(lr / 1.5, lo), lr)
    lr = jnp.where(kl < 0.5 * config.desired_kl, jnp.minimum(lr * 1.5, hi), lr)
    hyper = {**adam_state.hyperparams, "learning_rate": lr}
    return clip_state, adam_state._replace(hyperparams=hyper)


def current_lr(config: PPOConfig, states: MemberState, p: int, step: int) -> np.ndarray:
    """[P] the learning rates of a population's ``p`` members (stacked ``states``) at
    optimiser step ``step`` (minibatch steps so far)."""
    if config.lr_schedule == "adaptive":
        lr = np.asarray(states.opt_state[1].hyperparams["learning_rate"], float)
        return np.broadcast_to(lr.reshape(-1), (p,)).copy()
    return np.full(p, float(lr_schedule(config)(step)))


def init_member(
    key: jax.Array,
    obs_dim: int,
    act_dim: int,
    config: PPOConfig,
    params: networks.Params | None = None,
    obs_stats: RunningStats | None = None,
    critic_dim: int = 0,
    critic_stats: RunningStats | None = None,
) -> MemberState:
    """A member's initial state; ``params``/``obs_stats``/``critic_stats`` override the fresh
    ones (inheritance). ``critic_dim`` is the size C of the critic-only state
    (``PPOConfig.privileged_critic``; 0 without one).

    The optimiser state and the reward scaler always start fresh.
    """
    k_init, k_train = jax.random.split(key)
    if params is None:
        params = networks.init_params(k_init, obs_dim, act_dim, config, critic_dim)
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), params)
    if obs_stats is None:
        obs_stats = stats_init(obs_dim)
    if critic_stats is None:
        critic_stats = stats_init(critic_dim)
    obs_stats = RunningStats(*(jnp.asarray(x, jnp.float32) for x in obs_stats))
    critic_stats = RunningStats(*(jnp.asarray(x, jnp.float32) for x in critic_stats))
    return MemberState(
        params=params,
        opt_state=make_optimizer(config).init(params),
        obs_stats=obs_stats,
        ret_stats=stats_init(1),
        ret_acc=jnp.zeros(config.envs_per_member, jnp.float32),
        key=k_train,
        critic_stats=critic_stats,
    )


def population_map(member: Callable) -> Callable:
    """``member`` (one member's arrays in, a pytree out) applied to each member of stacked
    ``[P, ...]`` arguments, outputs stacked ``[P, ...]``.

    ``jax.lax.map``, a loop over P inside the compiled function, rather than ``jax.vmap``: the
    loop body is compiled for ONE member's shapes, so a member's numbers are bit for bit the same
    whatever P and wherever it sits (``tests/ppo/test_train.py``,
    ``tests/search/test_candidate_seed.py``). Under ``vmap`` XLA compiles each population size
    differently (batched matrix products, other reduction orders), and training amplifies such
    last-bit differences into another policy. BENCHMARKS.md ("A seed fixes a candidate")
    measures both and what each costs.
    """

    def mapped(*args):
        return jax.lax.map(lambda a: member(*a), args)

    return mapped


def _norm_obs(config: PPOConfig, stats: RunningStats, obs: jax.Array) -> jax.Array:
    obs = obs.astype(jnp.float32)
    return normalize(stats, obs, config.obs_clip) if config.normalize_obs else obs


def cap_log_std(states: MemberState, ceiling: float) -> MemberState:
    """``states`` with every policy log-std lowered to at most ``ceiling``
    (``PPOConfig.final_log_std``)."""
    actor = dict(states.params["actor"])
    actor["log_std"] = jnp.minimum(actor["log_std"], jnp.float32(ceiling))
    return states._replace(params={**states.params, "actor": actor})


class Exploration(NamedTuple):
    """A member's action-noise state: its PRNG key ``[2]`` and the current unit-variance noise
    ``[E, A]`` (carried between steps when ``PPOConfig.noise_correlation > 0``)."""

    key: jax.Array
    noise: jax.Array


def init_exploration(key: jax.Array, envs: int, act_dim: int) -> Exploration:
    """A member's first noise state: ``noise`` is drawn N(0, 1) from ``key``'s fold 1, so that
    correlated noise is stationary from the first step; ``key`` goes on to draw the steps."""
    z = jax.random.normal(jax.random.fold_in(key, 1), (envs, act_dim), jnp.float32)
    return Exploration(key, z)


def member_act(
    config: PPOConfig,
    params: networks.Params,
    stats: RunningStats,
    critic_stats: RunningStats,
    raw_obs: jax.Array,
    raw_critic_obs: jax.Array,
    explore: Exploration,
) -> tuple[jax.Array, ...]:
    """One member's policy step on its raw observations ``[E, D]`` and critic-only state
    ``[E, C]``: ``(clipped actions [E, A], actions [E, A], logp [E], values [E], normalised obs
    [E, D], normalised critic-only state [E, C], next explore)``. The actor sees the
    observation alone; the critic sees both (:func:`~evorew.ppo.networks.critic_input`).

    The action is ``mean + std * noise`` with the noise advanced by
    :func:`~evorew.ppo.networks.correlated_noise`; ``logp`` is the per-step Gaussian's
    (``PPOConfig.noise_correlation``).
    """
    key, sub = jax.random.split(explore.key)
    obs = _norm_obs(config, stats, raw_obs)
    mean, log_std = networks.actor(params, obs, config.activation)
    z = networks.correlated_noise(sub, explore.noise, config.noise_correlation)
    a = mean + jnp.exp(log_std) * z
    logp = networks.log_prob(a, mean, log_std)
    c_obs = _norm_obs(config, critic_stats, raw_critic_obs)
    v = networks.critic(params, networks.critic_input(obs, c_obs), config.activation)
    return jnp.clip(a, -1.0, 1.0), a, logp, v, obs, c_obs, Exploration(key, z)


@functools.lru_cache(maxsize=16)
def make_act(config: PPOConfig) -> Callable:
    """Jitted :func:`member_act` of ``config`` for the population: ``act(params, obs_stats,
    critic_stats, raw_obs [P, E, D], raw_critic_obs [P, E, C], explore)`` with ``explore`` the
    members' stacked :class:`Exploration` (keys [P, 2], noise [P, E, A]); every output gets a
    leading ``P``."""
    return jax.jit(population_map(functools.partial(member_act, config)))


@functools.lru_cache(maxsize=16)
def make_normalize(config: PPOConfig) -> Callable:
    """Jitted ``norm(stats, raw [P, E, D]) -> [P, E, D]`` (observations with ``obs_stats``, the
    critic-only state with ``critic_stats``)."""
    return jax.jit(population_map(lambda s, o: _norm_obs(config, s, o)))


def learning_batch(
    config: PPOConfig, state: MemberState, ro: Rollout, weights: jax.Array
) -> tuple[losses.Batch, jax.Array, dict, RunningStats, jax.Array]:
    """What one member's update learns from: its rollout's rewards under ``weights`` [3], scaled
    (``scale_rewards``), their GAE advantages and returns, flattened into a
    :class:`~evorew.ppo.losses.Batch` ``[E * T]``. Returns the batch, the raw rewards ``[T, E]``,
    their weighted parts (:func:`evorew.reward.reward_terms`) and the reward scaler's updated
    statistics and running returns."""
    acc, tim, eff = ro.terms[..., 0], ro.terms[..., 1], ro.terms[..., 2]
    rewards = reward_mod.reward(acc, tim, eff, weights, xp=jnp)
    parts = reward_mod.reward_terms(acc, tim, eff, weights, xp=jnp)
    ret_stats, ret_acc = state.ret_stats, state.ret_acc
    train_r = rewards
    if config.scale_rewards:
        ret_stats, ret_acc, train_r = scale_rewards(
            ret_stats,
            ret_acc,
            rewards,
            ro.dones,
            config.gamma,
            config.reward_clip,
            config.reward_std_floor,
        )
    last_value = networks.critic(
        state.params, networks.critic_input(ro.last_obs, ro.last_critic_obs), config.activation
    )
    adv, returns = losses.gae(
        train_r, ro.values, ro.dones, last_value, config.gamma, config.gae_lambda
    )
    n, c = config.batch_size, ro.critic_obs.shape[-1]
    next_obs = jnp.concatenate([ro.obs[1:], ro.last_obs[None]], axis=0)
    flat = losses.Batch(
        obs=ro.obs.reshape(n, -1),
        critic_obs=ro.critic_obs.reshape(n, c),
        actions=ro.actions.reshape(n, -1),
        logp=ro.logp.reshape(n),
        values=ro.values.reshape(n),
        adv=adv.reshape(n),
        returns=returns.reshape(n),
        next_obs=next_obs.reshape(n, -1),
        next_same=1.0 - ro.dones.reshape(n).astype(jnp.float32),
    )
    return flat, rewards, parts, ret_stats, ret_acc


def member_update(
    config: PPOConfig, state: MemberState, ro: Rollout, weights: jax.Array
) -> tuple[MemberState, dict]:
    """One PPO update of one member from its rollout; ``weights`` [3] = (w_a, w_t, w_e).

    Returns the new state and metrics: scalar means of the losses plus the per-step reward and
    its weighted parts ``[T, E]`` (``reward``, ``r_accuracy``, ``r_time_discount``, ``r_effort``)
    for the caller's episode bookkeeping.
    """
    tx = make_optimizer(config)
    flat, rewards, parts, ret_stats, ret_acc = learning_batch(config, state, ro, weights)
    n, c = config.batch_size, ro.critic_obs.shape[-1]
    grad_fn = jax.value_and_grad(losses.ppo_loss, has_aux=True)

    def minibatch(carry, mb):
        params, opt_state = carry
        (_, m), g = grad_fn(params, mb, config)
        opt_state = adapt_lr(config, opt_state, m["approx_kl"])  # its KL before the step
        updates, opt_state = tx.update(g, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), m

    def epoch(carry, k):
        perm = jax.random.permutation(k, n)
        mbs = jax.tree.map(
            lambda x: x[perm].reshape(config.minibatches, config.minibatch_size, *x.shape[1:]),
            flat,
        )
        return jax.lax.scan(minibatch, carry, mbs)

    key, k_epochs = jax.random.split(state.key)
    if config.spatial_coef > 0:  # a key of its own: without the term the stream is unchanged
        e = jax.random.normal(jax.random.fold_in(k_epochs, 0x5A), flat.obs.shape, flat.obs.dtype)
        flat = flat._replace(near_obs=flat.obs + config.spatial_sigma * e)
    (params, opt_state), ms = jax.lax.scan(
        epoch, (state.params, state.opt_state), jax.random.split(k_epochs, config.epochs)
    )
    metrics = {k: jnp.mean(v) for k, v in ms.items()}
    var_ret = jnp.var(flat.returns)
    metrics["explained_variance"] = jnp.where(
        var_ret > 0, 1.0 - jnp.var(flat.returns - flat.values) / var_ret, jnp.nan
    )
    metrics["reward"] = rewards
    metrics["r_accuracy"] = parts["accuracy"]
    metrics["r_time_discount"] = parts["time_discount"]
    metrics["r_effort"] = parts["effort"]
    obs_stats, critic_stats = state.obs_stats, state.critic_stats
    if config.normalize_obs:
        obs_stats = stats_update(obs_stats, ro.raw_obs.reshape(n, -1).astype(jnp.float32))
        if c:
            raw_c = ro.raw_critic_obs.reshape(n, c).astype(jnp.float32)
            critic_stats = stats_update(critic_stats, raw_c)
    new = MemberState(params, opt_state, obs_stats, ret_stats, ret_acc, key, critic_stats)
    return new, metrics


@functools.lru_cache(maxsize=16)
def make_update(config: PPOConfig) -> Callable:
    """Jitted ``update(states [P], rollouts [P], weights [P, 3]) -> (states, metrics [P, ...])``."""
    return jax.jit(population_map(lambda s, r, w: member_update(config, s, r, w)))
