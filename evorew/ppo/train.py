"""Train a population of PPO policies in lockstep against one numpy :class:`VecEnv`.

The loop is the impure edge around the pure core of :mod:`evorew.ppo.learner`: each update
collects a rollout (:func:`evorew.ppo.acting.collect_rollout`: one jitted acting call for the
whole population per control step, the physics in numpy/MuJoCo on the CPU), runs ONE jitted
population update, does the episode bookkeeping (:class:`evorew.ppo.acting.EpisodeTracker`),
assembles the metrics rows (:func:`metric_rows`) and feeds the callback and the progress bar.

A member's result depends on its own seed, weights, init and the config only: its simulations
are seeded one by one from (member seed, env index) (:func:`evorew.ppo.acting.env_seeds`), its
keys come from its own seed, and the learner maps the member functions over the population (see
:mod:`evorew.ppo.learner`), so a candidate trains the same alone or in any population.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from evorew.ppo import train_state
from evorew.ppo.acting import (
    Batch,
    EpisodeTracker,
    VecEnv,
    check_obs,
    collect_rollout,
    critic_dim,
    critic_obs,
    env_seeds,
)
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.config import PPOConfig
from evorew.ppo.learner import (
    Exploration,
    cap_log_std,
    current_lr,
    init_exploration,
    init_member,
    make_act,
    make_normalize,
    make_update,
)

#: Loss diagnostics copied from the update into every metrics row.
LOSS_KEYS = (
    "loss",
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_frac",
    "action_change",
    "action_sensitivity",
    "explained_variance",
)
#: The loss diagnostics that a diverged policy makes non-finite (the others may be NaN by
#: design: ``action_sensitivity`` without ``spatial_coef``).
DIVERGENCE_KEYS = tuple(k for k in LOSS_KEYS if k != "action_sensitivity")


@dataclasses.dataclass(frozen=True, eq=False)
class TrainResult:
    """Outcome of :func:`train_population`.

    Attributes:
      checkpoints: one :class:`Checkpoint` per member, in member order: the policy
        ``config.keep`` chose (its ``meta`` says which update: ``kept_update``, -1 for the last,
        and the windowed training return it was chosen by, ``kept_return``).
      metrics: one row per (member, update). Columns: member, update, env_steps (per member,
        cumulative), return (mean undiscounted return of the episodes that finished in this
        update, NaN if none), accuracy / effort (mean per-episode sums of the weighted accuracy
        part and the (negative) effort part, so return = accuracy + effort), time_discount (mean
        ``exp(-t / w_t)`` over the rollout's steps), episodes (finished in this update),
        poured_fraction / spilled_fraction (mean over finished episodes of the env's info at the
        done step, NaN if absent), reward_mean (per step), steps_per_s (population env steps per
        second of this update, rollout + update), wall_s (since the start), rollout_s / physics_s /
        learn_s (this update's seconds collecting the rollout, of them stepping the env, and
        updating the networks; shared by the population), diverged (env steps that
        reported ``info["diverged"]``), nonfinite (env steps whose obs, terms or critic state
        were NaN/inf; zeroed before learning), lr, the
        :data:`LOSS_KEYS`, and w_a, w_t, w_e.
      wall_s: total seconds.
    """

    checkpoints: list[Checkpoint]
    metrics: pd.DataFrame
    wall_s: float


def train_population(
    make_env: Callable[[int, np.ndarray], VecEnv],
    weights: np.ndarray,
    seeds: Sequence[int],
    config: PPOConfig,
    init: Sequence[Checkpoint | None] | None = None,
    callback: Callable[[list[dict]], None] | None = None,
    progress: bool = True,
    snapshot_every: int = 0,
    snapshot: Callable[[int, list[Checkpoint]], None] | None = None,
    state_file: str | Path | None = None,
) -> TrainResult:
    """Train P members, member ``i`` under reward weights ``weights[i]`` with seed ``seeds[i]``.

    Args:
      make_env: ``make_env(num_envs, sim_seeds)`` builds the VecEnv for all P * E envs from
        their per-simulation seeds (:func:`env_seeds`); it is called once, and the env is reset
        with the same seeds.
      weights: [P, 3] reward weights (w_a, w_t, w_e) per member.
      seeds: P ints; member i's envs, network init, action noise and shuffling derive from
        seeds[i] alone.
      config: shared hyperparameters; ``config.total_env_steps`` is per member.
      init: optional per-member checkpoints to start from (inheritance): the parameters and the
        observation normaliser are copied (the log-std reset to ``init_log_std`` when
        ``config.final_log_std`` anneals it); the optimiser (Adam moments, lr schedule) and reward
        scaler start fresh, because the new run's weights and budget differ from the parent's.
      callback: called after every update with that update's P metrics rows (dicts).
      progress: show a tqdm bar with mean return, poured fraction and steps/s.
      snapshot_every, snapshot: with both set, ``snapshot(u, checkpoints)`` is called after every
        ``snapshot_every``-th update ``u`` (0-based: updates ``snapshot_every - 1``,
        ``2 snapshot_every - 1``, ...) with every member's policy as that update left it (log-std
        capped), so that a policy's path through training can be evaluated afterwards
        (``benchmarks/policy_path.py``). The snapshots change nothing in the training.
      state_file: where to keep the run's state between updates (:mod:`evorew.ppo.train_state`):
        it is written after every update at which every simulation starts a new episode and
        after the last one, and a call that finds a state written by the same run goes on from
        the update after it, to the same result as a run never stopped. The env must be able to
        restart its simulations at given episode counts (``episode_start()`` and
        ``restart(counts)``, as :class:`evorew.pour.batch.BatchEnv`). The caller deletes the
        file once it has stored the result.

    Returns:
      :class:`TrainResult`. A member's checkpoint and metrics (timing columns aside) depend
      only on its weights, seed, init and ``config``, not on the other members, P or its place
      (on one machine, with an env whose simulations follow their own seeds, such as
      :class:`evorew.pour.batch.BatchEnv`).
    """
    weights = _check_args(weights, seeds, init)
    if not isinstance(snapshot_every, int) or snapshot_every < 0:
        raise ValueError(f"snapshot_every must be an int >= 0 (0: none), got {snapshot_every!r}")
    if (snapshot_every > 0) != (snapshot is not None):
        raise ValueError("snapshot_every and snapshot go together: give both or neither")
    p, e, t_steps = len(seeds), config.envs_per_member, config.rollout_steps
    n = p * e
    sim_seeds = env_seeds(seeds, e)
    env = _StepClock(make_env(n, sim_seeds))
    if env.num_envs != n:
        raise ValueError(f"make_env({n}, ...) built an env with {env.num_envs} envs; need P * E")
    d, a = int(env.obs_dim), int(env.act_dim)
    c = critic_dim(env, config.privileged_critic)
    states = _init_states(seeds, d, a, config, init, c)
    act, norm, update = make_act(config), make_normalize(config), make_update(config)
    explore = exploration_init(seeds, e, a)
    w_dev = jnp.asarray(weights)
    obs = check_obs(env.reset(sim_seeds), n, d)
    tracker, keeper = EpisodeTracker(n, e), _Keeper(p, config)
    rows: list[dict] = []
    first, wall0, fp = 0, 0.0, ""
    if state_file is not None:
        if not (hasattr(env, "restart") and hasattr(env, "episode_start")):
            raise ValueError(
                "state_file needs an env that restarts its simulations at given episode counts "
                "(episode_start() and restart(counts), as evorew.pour.batch.BatchEnv)"
            )
        sizes = (n, d, a, c)
        task = getattr(env, "config", None)  # the env's task config, if it has one
        fp = train_state.fingerprint(config, weights, seeds, init, sizes, task)
        saved = _resume(state_file, fp, states, explore, env, sim_seeds, d, config.num_updates)
        if saved is not None:
            states = jax.tree.map(jnp.asarray, saved.states)
            explore = jax.tree.map(jnp.asarray, saved.explore)
            if saved.obs is not None:
                obs = saved.obs
            tracker.sums = np.array(saved.tracker_sums)
            keeper.restore(saved.keeper)
            rows = list(saved.rows)
            first, wall0 = saved.update + 1, saved.wall_s
    bar = _Bar(config.num_updates, first) if progress else None
    start = time.perf_counter() - wall0
    for u in range(first, config.num_updates):
        t0, physics0 = time.perf_counter(), env.seconds
        batch, obs, explore = collect_rollout(env, act, states, obs, explore, t_steps)
        t1 = time.perf_counter()
        last = norm(states.obs_stats, obs.reshape(p, e, d))
        # a non-finite row here is counted as the next rollout's first step
        last_c = norm(states.critic_stats, critic_obs(env, c)[0].reshape(p, e, c))
        acted = states  # the policy that collected this rollout (arrays are immutable)
        states, m = update(states, batch.rollout(last, last_c), w_dev)
        if (ceiling := config.log_std_ceiling(u)) is not None:
            states = cap_log_std(states, ceiling)
        if snapshot is not None and (u + 1) % snapshot_every == 0:
            meta = {"update": u, "env_steps": (u + 1) * config.batch_size}
            snapshot(
                u, [_snapshot(states, i, config, weights, seeds, d, a, meta) for i in range(p)]
            )
        m = jax.tree.map(np.asarray, m)
        now = time.perf_counter()
        episodes = tracker.process(m, batch.dones, batch.info)
        keeper.observe(u, acted, [ep["return"] for ep in episodes])
        timing = {
            "steps_per_s": n * t_steps / (now - t0),
            "wall_s": now - start,
            **{"rollout_s": t1 - t0, "physics_s": env.seconds - physics0, "learn_s": now - t1},
        }
        lr = current_lr(config, states, p, u * config.epochs * config.minibatches)
        new_rows = metric_rows(u, config, weights, episodes, m, batch, timing, lr)
        rows.extend(new_rows)
        if state_file is not None:
            _save(state_file, fp, u, config, env, states, explore, obs, tracker, keeper, rows)
        if callback is not None:
            callback(new_rows)
        if bar is not None:
            bar.show(new_rows, timing["steps_per_s"])
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - start
    ckpts = [_checkpoint(i, keeper, states, config, weights, seeds, init, d, a) for i in range(p)]
    return TrainResult(ckpts, pd.DataFrame(rows), wall)


class _StepClock:
    """The env, with the seconds spent in its ``step`` (the physics) counted in ``seconds``."""

    def __init__(self, env: VecEnv) -> None:
        self.env, self.seconds = env, 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def step(self, actions: np.ndarray) -> Any:
        t0 = time.perf_counter()
        try:
            return self.env.step(actions)
        finally:
            self.seconds += time.perf_counter() - t0


def _resume(path, fp, states, explore, env, sim_seeds, d, updates) -> train_state.TrainState | None:
    """The saved state to go on from, with ``env`` restarted where it stopped; None (after a
    warning for an unusable file) to train from the first update."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        saved = train_state.load(path, fp, states, explore)
    except train_state.TrainStateError as err:
        train_state.set_aside(path, str(err))
        return None
    if saved.update + 1 >= updates:
        return saved  # trained to the end: the env is not needed again
    obs = check_obs(env.restart(saved.episode_count), len(sim_seeds), d)
    if saved.obs is None or not np.array_equal(obs, saved.obs):
        train_state.set_aside(
            path,
            f"{path}: the env restarted at the saved episodes does not give the saved "
            "observations (the task's code or config changed since it was written)",
        )
        env.reset(sim_seeds)  # as the run's first reset left it
        return None
    return saved


def _save(path, fp, u, config, env, states, explore, obs, tracker, keeper, rows) -> None:
    """Write the training state after update ``u`` where it can be restored: at the last update,
    or when every simulation has just started an episode."""
    last = u + 1 == config.num_updates
    counts = None if last else env.episode_start()
    if not last and counts is None:
        return
    ts = train_state.TrainState(
        update=u,
        updates=config.num_updates,
        states=jax.tree.map(np.asarray, states),
        explore=jax.tree.map(np.asarray, explore),
        tracker_sums=tracker.sums,
        keeper=keeper.dump(),
        rows=rows,
        wall_s=rows[-1]["wall_s"],
        obs=None if last else np.asarray(obs),
        episode_count=counts,
    )
    train_state.save(path, fp, ts)


def act_keys(seeds: Sequence[int]) -> jax.Array:
    """[P, 2] action-noise keys, member i's folded from ``PRNGKey(seeds[i])`` (its init and
    shuffling keys are split from the same key by :func:`~evorew.ppo.learner.init_member`)."""
    return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(int(s)), 1) for s in seeds])


def exploration_init(seeds: Sequence[int], envs: int, act_dim: int) -> Exploration:
    """The population's stacked :class:`~evorew.ppo.learner.Exploration`, member i's from its
    :func:`act_keys` key alone."""
    per = [init_exploration(k, envs, act_dim) for k in act_keys(seeds)]
    return Exploration(*(jnp.stack(x) for x in zip(*per, strict=True)))


def metric_rows(
    u: int,
    config: PPOConfig,
    weights: np.ndarray,
    episodes: list[dict],
    m: dict,
    batch: Batch,
    timing: dict[str, float],
    lr: np.ndarray,
) -> list[dict]:
    """The P metrics rows of update ``u`` (columns: :class:`TrainResult`)."""
    e = config.envs_per_member
    rows = []
    for i, ep in enumerate(episodes):
        envs = slice(i * e, (i + 1) * e)
        row = {
            "member": i,
            "update": u,
            "env_steps": (u + 1) * config.batch_size,
            **ep,
            "reward_mean": float(m["reward"][i].mean()),
            "time_discount": float(m["r_time_discount"][i].mean()),
            "diverged": int(batch.diverged[envs].sum()),
            "nonfinite": int(batch.nonfinite[envs].sum()),
            **timing,
            "lr": float(lr[i]),
        }
        row.update({k: float(m[k][i]) for k in LOSS_KEYS})
        row.update(w_a=float(weights[i, 0]), w_t=float(weights[i, 1]), w_e=float(weights[i, 2]))
        rows.append(row)
    return rows


def _check_args(weights: np.ndarray, seeds: Sequence[int], init: Any) -> np.ndarray:
    weights = np.asarray(weights, np.float32)
    p = len(seeds)
    if weights.shape != (p, 3):
        raise ValueError(f"weights must be [P, 3] with P = len(seeds) = {p}, got {weights.shape}")
    if init is not None and len(init) != p:
        raise ValueError(f"init needs one Checkpoint or None per member, got {len(init)} entries")
    return weights


def _snapshot(states, i, config, weights, seeds, d, a, meta) -> Checkpoint:
    """Member ``i``'s policy as it stands (for ``train_population(snapshot=...)``)."""
    state = jax.tree.map(lambda x: x[i], states)
    return Checkpoint.from_member(state, config, weights[i], d, a, {"seed": int(seeds[i]), **meta})


def _checkpoint(i, keeper, states, config, weights, seeds, init, d, a) -> Checkpoint:
    """Member ``i``'s :class:`Checkpoint`: the policy ``keeper`` kept, else the final one."""
    return Checkpoint.from_member(
        keeper.member(i, states),
        config,
        weights[i],
        d,
        a,
        meta={
            "seed": int(seeds[i]),
            "env_steps": config.num_updates * config.batch_size,
            "updates": config.num_updates,
            "inherited": bool(init is not None and init[i] is not None),
            "kept_update": keeper.update[i],
            "kept_return": keeper.best[i] if np.isfinite(keeper.best[i]) else None,
        },
    )


class _Keeper:
    """Keeps each member's best policy by its training return (``PPOConfig.keep == "best"``).

    After every update it sees the returns of the episodes that finished in it; once a member
    has ``keep_window`` finite returns in a row, their mean is the score of the policy that
    acted in the window's last update, and the best-scoring one is copied to the host. A window
    only scores when it beats the best by more than noise would (0.5 % of |best|), so that a
    long plateau keeps its later policy rather than its first.
    """

    def __init__(self, p: int, config: PPOConfig):
        self.enabled = config.keep == "best"
        self.window = config.keep_window
        self.recent: list[list[float]] = [[] for _ in range(p)]
        self.best = [float("-inf")] * p
        self.update = [-1] * p
        self.states: list[Any] = [None] * p

    def observe(self, u: int, acted: Any, returns: Sequence[float]) -> None:
        if not self.enabled:
            return
        for i, r in enumerate(returns):
            if not np.isfinite(r):
                continue  # no episode finished in this update: the window waits
            q = self.recent[i]
            q.append(float(r))
            del q[: -self.window]
            if len(q) < self.window:
                continue
            score = float(np.mean(q))
            b = self.best[i]
            if not np.isfinite(b) or score >= b + 0.005 * abs(b):
                self.best[i], self.update[i] = score, u
                self.states[i] = jax.tree.map(lambda x, i=i: np.asarray(x[i]), acted)

    def dump(self) -> dict:
        """What :mod:`evorew.ppo.train_state` saves of it."""
        return {
            "recent": self.recent,
            "best": self.best,
            "update": self.update,
            "states": self.states,
        }

    def restore(self, saved: dict) -> None:
        """Take the fields of a :meth:`dump` back."""
        self.recent = [list(q) for q in saved["recent"]]
        self.best, self.update = list(saved["best"]), list(saved["update"])
        self.states = list(saved["states"])

    def member(self, i: int, final: Any) -> Any:
        """Member ``i``'s state to hand back: the kept one, else the final one."""
        if self.states[i] is not None:
            return self.states[i]
        return jax.tree.map(lambda x: x[i], final)


def _init_states(seeds, d, a, config, init, c=0):
    members = []
    for i, s in enumerate(seeds):
        ck = init[i] if init is not None else None
        key = jax.random.PRNGKey(int(s))
        if ck is None:
            members.append(init_member(key, d, a, config, critic_dim=c))
            continue
        if (ck.obs_dim, ck.act_dim) != (d, a):
            raise ValueError(
                f"init[{i}] checkpoint is for obs_dim={ck.obs_dim}, act_dim={ck.act_dim}; the env "
                f"has obs_dim={d}, act_dim={a}"
            )
        diff = {
            k: (v, config.architecture()[k])
            for k, v in ck.config.architecture().items()
            if v != config.architecture()[k]
        }
        if diff:
            raise ValueError(f"init[{i}] checkpoint has another architecture (saved, now): {diff}")
        if ck.critic_dim != c:
            raise ValueError(
                f"init[{i}] checkpoint's critic sees {ck.critic_dim} critic-only values; the env "
                f"and config give {c}"
            )
        members.append(
            init_member(
                key, d, a, config, _reopened(ck.params, config), ck.obs_stats, c, ck.critic_stats
            )
        )
    return jax.tree.map(lambda *xs: jnp.stack(xs), *members)


def _reopened(params, config: PPOConfig):
    """An inherited policy's parameters, with its log-std set back to ``init_log_std`` when the
    config anneals it (``final_log_std``): a parent trained down to almost no noise would
    otherwise leave its child nothing to explore its new weights with."""
    if config.final_log_std is None:
        return params
    actor = dict(params["actor"])
    actor["log_std"] = np.full_like(np.asarray(actor["log_std"]), config.init_log_std)
    return {**params, "actor": actor}


class _Bar:
    """The tqdm bar: mean over members of each member's last finite return and poured
    fraction, and the population's steps/s."""

    def __init__(self, total: int, done: int = 0):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=done, desc="ppo", unit="upd")
        self.shown: dict[str, dict[int, float]] = {"return": {}, "poured_fraction": {}}

    def show(self, rows: list[dict], sps: float) -> None:
        self.bar.update(1)
        for r in rows:
            for k, last in self.shown.items():
                if np.isfinite(r[k]):
                    last[r["member"]] = r[k]

        def mean(k):
            return f"{np.mean(list(self.shown[k].values())):.3g}" if self.shown[k] else "-"

        self.bar.set_postfix(
            {"return": mean("return"), "poured": mean("poured_fraction"), "sps": f"{sps:.0f}"}
        )

    def close(self) -> None:
        self.bar.close()
