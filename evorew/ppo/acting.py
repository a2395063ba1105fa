"""Acting in a :class:`VecEnv`: the env protocol, per-simulation seeds, rollout collection and
episode bookkeeping (the impure edge of the learner, in numpy on the host).

``collect_rollout`` steps the env ``T`` times with ONE jitted acting call for the whole
population per control step; :class:`EpisodeTracker` turns the per-step rewards into the
statistics of the episodes that finished, per member. Env ``i`` belongs to member ``i // E``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import jax
import numpy as np

from evorew.ppo.learner import Rollout


class VecEnv(Protocol):
    """The batched environment protocol (:class:`evorew.pour.batch.BatchEnv` implements it).

    Env ``i`` belongs to member ``i // E``. ``reset(seed)`` takes an int or [N] per-simulation
    seeds (:func:`per_sim_seeds`) and returns [N, obs_dim] observations; simulation ``i``'s
    episodes must depend only on ``seed[i]`` and how many episodes it has run. ``step(action
    [N, act_dim])`` returns ``(obs [N, obs_dim], terms [N, 3], done [N], info)`` and resets
    finished simulations itself; ``info`` may hold ``poured_fraction``, ``spilled_fraction`` and
    ``diverged`` [N].

    An env may also offer a critic-only state for an asymmetric critic
    (``PPOConfig.privileged_critic``): ``critic_dim`` (C) and ``critic_state()``, the [N, C]
    state of the simulations as they stand (after ``reset``, or after ``step`` and its
    resets), which only the learner's value function sees.
    """

    num_envs: int
    obs_dim: int
    act_dim: int
    control_dt: float

    def reset(self, seed: int | np.ndarray) -> np.ndarray: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]: ...


def critic_dim(env: Any, privileged: bool) -> int:
    """The size C of ``env``'s critic-only state the learner uses: 0 unless ``privileged``
    (``PPOConfig.privileged_critic``), which needs an env that offers one."""
    if not privileged:
        return 0
    if not hasattr(env, "critic_state") or not hasattr(env, "critic_dim"):
        raise ValueError(
            f"PPOConfig.privileged_critic is set, but {type(env).__name__} offers no critic-only "
            "state (critic_dim, critic_state()); set privileged_critic = false or use an env "
            "that has one (evorew.pour.batch.BatchEnv)"
        )
    return int(env.critic_dim)


def critic_obs(env: Any, c: int) -> tuple[np.ndarray, np.ndarray]:
    """``env``'s [N, C] float32 critic-only state (an empty [N, 0] when ``c`` is 0) and an [N]
    mask of the simulations whose state was not finite. Those rows are zeroed so that they
    cannot poison the critic; the caller counts them (``Batch.nonfinite``), as it counts
    non-finite observations."""
    if c == 0:
        return np.zeros((env.num_envs, 0), np.float32), np.zeros(env.num_envs, bool)
    x = np.asarray(env.critic_state(), np.float32)
    if x.shape != (env.num_envs, c):
        raise ValueError(
            f"env returned a critic state of shape {x.shape}, expected {(env.num_envs, c)}"
        )
    bad = ~np.isfinite(x).all(-1)
    if bad.any():
        x = np.where(bad[:, None], np.float32(0.0), x)
    return x, bad


def env_seeds(seeds: Sequence[int], envs_per_member: int) -> np.ndarray:
    """[P * E] per-simulation seeds: env ``j`` of member ``i`` (simulation ``i * E + j``) gets
    ``SeedSequence([seeds[i], j])``'s first word, so it depends on that member's seed and its
    own index only."""
    return np.array(
        [
            np.random.SeedSequence([int(s), j]).generate_state(1)[0]
            for s in seeds
            for j in range(envs_per_member)
        ],
        np.int64,
    )


def per_sim_seeds(seed: int | np.ndarray, num_envs: int) -> np.ndarray:
    """A VecEnv's ``seed`` argument as [N] per-simulation seeds: an int ``s`` stands for
    ``s, s + 1, ..., s + N - 1``; an array must be [N] ints."""
    if np.ndim(seed) == 0:
        return int(seed) + np.arange(num_envs, dtype=np.int64)
    arr = np.asarray(seed)
    if arr.shape != (num_envs,) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(
            f"seed must be an int or an int array of shape ({num_envs},) (one per simulation), "
            f"got {arr.dtype} {arr.shape}"
        )
    return arr.astype(np.int64)


class Batch(NamedTuple):
    """One rollout of the population as collected on the host.

    ``fields`` holds the :class:`Rollout` arrays ``[T, P, E, ...]`` (all but ``last_obs``);
    ``dones`` is ``[T, N]``, ``info`` the env's ``poured_fraction`` / ``spilled_fraction`` at
    every step ``[T, N]`` (NaN where the env gave none), ``diverged`` / ``nonfinite`` the per-env
    counts of steps the env reported diverged / returned non-finite observations, terms or
    critic-only state.
    """

    fields: dict[str, np.ndarray]
    dones: np.ndarray
    info: dict[str, np.ndarray]
    diverged: np.ndarray
    nonfinite: np.ndarray

    def rollout(self, last_obs: jax.Array, last_critic_obs: jax.Array) -> Rollout:
        """The learner's per-member view, ``[P, T, E, ...]``, with the normalised observation
        ``[P, E, D]`` and critic-only state ``[P, E, C]`` after the last step."""
        return Rollout(
            **{k: np.swapaxes(v, 0, 1) for k, v in self.fields.items()},
            last_obs=last_obs,
            last_critic_obs=last_critic_obs,
        )


#: Env ``info`` entries kept per step for the episode statistics.
INFO_KEYS = ("poured_fraction", "spilled_fraction")


def collect_rollout(
    env: VecEnv, act: Callable, states: Any, obs: np.ndarray, explore: Any, t_steps: int
) -> tuple[Batch, np.ndarray, Any]:
    """Step ``env`` ``t_steps`` times with the population's policy (one ``act`` call per step).

    ``obs`` is the current [N, D] observation and ``explore`` the population's action-noise
    state (:class:`~evorew.ppo.learner.Exploration`, keys [P, 2]); returns the
    :class:`Batch`, the observation after the last step and the advanced noise state. Non-finite
    observations, terms or critic-only state (a diverged simulation) are counted and zeroed so
    that they cannot poison the learner. The critic-only state is read from the env when the
    members' critic uses one (``states.critic_stats`` of size C > 0, :func:`critic_obs`).
    """
    n, d, a = obs.shape[0], obs.shape[1], int(env.act_dim)
    p = explore.key.shape[0]
    e = n // p
    c = int(states.critic_stats.mean.shape[-1])
    z = np.zeros
    f = {
        "obs": z((t_steps, p, e, d), np.float32),
        "raw_obs": z((t_steps, p, e, d), np.float32),
        "critic_obs": z((t_steps, p, e, c), np.float32),
        "raw_critic_obs": z((t_steps, p, e, c), np.float32),
        "actions": z((t_steps, p, e, a), np.float32),
        "logp": z((t_steps, p, e), np.float32),
        "values": z((t_steps, p, e), np.float32),
        "terms": z((t_steps, p, e, 3), np.float32),
        "dones": z((t_steps, p, e), bool),
    }
    info_buf = {k: np.full((t_steps, n), np.nan) for k in INFO_KEYS}
    diverged, nonfinite = z(n, np.int64), z(n, np.int64)
    for t in range(t_steps):
        f["raw_obs"][t] = obs.reshape(p, e, d)
        c_raw, c_bad = critic_obs(env, c)
        nonfinite += c_bad
        f["raw_critic_obs"][t] = c_raw.reshape(p, e, c)
        a_clip, a_raw, logp, v, o_norm, c_norm, explore = act(
            states.params,
            states.obs_stats,
            states.critic_stats,
            f["raw_obs"][t],
            f["raw_critic_obs"][t],
            explore,
        )
        f["obs"][t], f["actions"][t], f["logp"][t], f["values"][t] = o_norm, a_raw, logp, v
        f["critic_obs"][t] = c_norm
        obs, terms, done, info = env.step(np.asarray(a_clip).reshape(n, a))
        obs = check_obs(obs, n, d)
        terms = np.asarray(terms, np.float32).reshape(n, 3)
        bad = ~(np.isfinite(obs).all(-1) & np.isfinite(terms).all(-1))
        if bad.any():
            nonfinite += bad
            obs, terms = np.nan_to_num(obs, posinf=0, neginf=0), np.nan_to_num(terms)
        f["terms"][t] = terms.reshape(p, e, 3)
        f["dones"][t] = np.asarray(done, bool).reshape(p, e)
        for k, arr in info_buf.items():
            if k in info:
                arr[t] = np.asarray(info[k], np.float64)
        if "diverged" in info:
            diverged += np.asarray(info["diverged"], bool).reshape(n)
    batch = Batch(f, f["dones"].reshape(t_steps, n), info_buf, diverged, nonfinite)
    return batch, obs, explore


def check_obs(obs: Any, n: int, d: int) -> np.ndarray:
    obs = np.asarray(obs, np.float32)
    if obs.shape != (n, d):
        raise ValueError(f"env returned observations of shape {obs.shape}, expected {(n, d)}")
    return obs


#: Per-episode statistics of :class:`EpisodeTracker`, in its row order.
EPISODE_STATS = ("return", "accuracy", "effort", "poured_fraction", "spilled_fraction")


class EpisodeTracker:
    """Accumulates per-env episode sums across rollouts (episodes span updates)."""

    def __init__(self, n: int, e: int):
        self.e = e
        self.sums = np.zeros((3, n))  # return, accuracy, effort of the running episodes

    def process(self, m: dict, dones: np.ndarray, info: dict) -> list[dict]:
        """Episode statistics per member of one rollout: ``m`` holds the update's [P, T, E]
        per-step rewards, ``dones`` is [T, N] and ``info`` [T, N] arrays (:data:`INFO_KEYS`).
        Each member's dict has the means of :data:`EPISODE_STATS` over the episodes that
        finished in this rollout (NaN if none) and their number (``episodes``)."""
        t_steps, n = dones.shape
        per_step = np.stack(
            [
                np.swapaxes(m[k], 0, 1).reshape(t_steps, n)
                for k in ("reward", "r_accuracy", "r_effort")
            ]
        )  # [3, T, N]
        finished: list[list[np.ndarray]] = [[] for _ in range(n // self.e)]
        for t in range(t_steps):
            self.sums += per_step[:, t]
            for j in np.flatnonzero(dones[t]):
                extra = [info[k][t, j] for k in INFO_KEYS]
                finished[j // self.e].append(np.array([*self.sums[:, j], *extra]))
            self.sums[:, dones[t]] = 0.0
        return [_episode_means(f) for f in finished]


def _episode_means(finished: list[np.ndarray]) -> dict:
    arr = np.array(finished, np.float64).reshape(-1, len(EPISODE_STATS))
    means = [float(np.mean(c)) if len(c) else float("nan") for c in arr.T]
    return {**dict(zip(EPISODE_STATS, means, strict=True)), "episodes": len(finished)}
