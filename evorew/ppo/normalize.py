"""Running statistics for observation normalisation and return-based reward scaling.

Pure functions over one member's :class:`RunningStats` tuple (the learner maps them over the
population). The mean and variance are combined batch by batch with Chan et al.'s parallel form
of Welford's algorithm, so after any sequence of updates they equal ``np.mean`` / ``np.var``
(population variance) of all samples seen.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

#: Added to the variance before the square root.
EPS = 1e-8


class RunningStats(NamedTuple):
    """Mean and population variance of the samples seen so far.

    Attributes:
      count: [] float32 number of samples (0 before any update).
      mean: [D] float32 mean (0 before any update).
      var: [D] float32 population variance (1 before any update, so normalising is the identity).
    """

    count: jax.Array
    mean: jax.Array
    var: jax.Array


def stats_init(dim: int) -> RunningStats:
    return RunningStats(
        jnp.zeros((), jnp.float32), jnp.zeros(dim, jnp.float32), jnp.ones(dim, jnp.float32)
    )


def stats_update(stats: RunningStats, x: jax.Array) -> RunningStats:
    """Fold a batch ``x [B, D]`` into ``stats``."""
    n_b = jnp.asarray(x.shape[0], jnp.float32)
    b_mean = jnp.mean(x, axis=0)
    b_var = jnp.var(x, axis=0)
    total = stats.count + n_b
    delta = b_mean - stats.mean
    mean = stats.mean + delta * (n_b / total)
    m2 = stats.var * stats.count + b_var * n_b + delta**2 * (stats.count * n_b / total)
    return RunningStats(total, mean, m2 / total)


def normalize(stats: RunningStats, x: jax.Array, clip: float) -> jax.Array:
    """``clip((x - mean) / sqrt(var + EPS), -clip, clip)`` for ``x [..., D]``."""
    return jnp.clip((x - stats.mean) / jnp.sqrt(stats.var + EPS), -clip, clip)


def scale_rewards(
    stats: RunningStats,
    ret_acc: jax.Array,
    rewards: jax.Array,
    dones: jax.Array,
    gamma: float,
    clip: float,
    std_floor: float = 0.0,
) -> tuple[RunningStats, jax.Array, jax.Array]:
    """Return-based reward scaling (gym's ``NormalizeReward``, as in CleanRL).

    ``std_floor``: the divisor is at least this, so that a member whose returns are still all
    near zero (nothing poured yet, only a tiny effort penalty) does not get that noise amplified
    by orders of magnitude into the policy gradient.

    Each env keeps a discounted return ``ret = gamma * ret + r`` that is zeroed after a done; the
    running variance of those returns (``stats``, dim 1) scales the rewards. The stats are updated
    with the whole rollout first and then all of its rewards are divided by the one updated std
    (gym updates step by step; batch-wise keeps it a single pure function).

    Args:
      stats: return statistics, ``D = 1``.
      ret_acc: [E] discounted return of each env's running episode.
      rewards: [T, E] raw rewards.
      dones: [T, E] bool, episode ended at this step.

    Returns:
      (stats, ret_acc, scaled rewards [T, E] clipped to +- clip).
    """

    def step(ret, xs):
        r, d = xs
        ret = ret * gamma + r
        return jnp.where(d, 0.0, ret), ret

    ret_acc, rets = jax.lax.scan(step, ret_acc, (rewards, dones))
    stats = stats_update(stats, rets.reshape(-1, 1))
    scaled = rewards / jnp.maximum(jnp.sqrt(stats.var[0] + EPS), std_floor)
    return stats, ret_acc, jnp.clip(scaled, -clip, clip)
