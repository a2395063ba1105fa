"""Train a population of PPO policies in lockstep against one numpy :class:`VecEnv`.

The loop is the impure edge: per control step it calls ONE jitted acting function for the whole
population and steps the env (physics in numpy/MuJoCo on the CPU); per rollout it calls ONE jitted,
vmapped update. Episode bookkeeping, metrics, callbacks and the progress bar live here.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.config import PPOConfig
from evorew.ppo.learner import (
    Rollout,
    init_member,
    lr_schedule,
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
    "explained_variance",
)


class VecEnv(Protocol):
    """The batched environment protocol (see the project notes; ``evorew.pour.batch`` implements
    it). Env ``i`` belongs to member ``i // E``."""

    num_envs: int
    obs_dim: int
    act_dim: int
    control_dt: float

    def reset(self, seed: int) -> np.ndarray: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]: ...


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
        second of this update, rollout + update), wall_s (since the start), diverged (env steps that
        reported ``info["diverged"]``), nonfinite (env steps whose obs/terms were NaN/inf; zeroed
        before learning), lr, the
        :data:`LOSS_KEYS`, and w_a, w_t, w_e.
      wall_s: total seconds.
    """

    checkpoints: list[Checkpoint]
    metrics: pd.DataFrame
    wall_s: float


def train_population(
    make_env: Callable[[int, int], VecEnv],
    weights: np.ndarray,
    seeds: Sequence[int],
    config: PPOConfig,
    init: Sequence[Checkpoint | None] | None = None,
    callback: Callable[[list[dict]], None] | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train P members, member ``i`` under reward weights ``weights[i]`` with seed ``seeds[i]``.

    Args:
      make_env: ``make_env(num_envs, seed)`` builds the VecEnv for all P * E envs; it is called
        once, and the env is reset with a seed derived from all ``seeds``.
      weights: [P, 3] reward weights (w_a, w_t, w_e) per member.
      seeds: P ints; member i's network init, action noise and shuffling derive from seeds[i].
      config: shared hyperparameters; ``config.total_env_steps`` is per member.
      init: optional per-member checkpoints to start from (inheritance): the parameters and the
        observation normaliser are copied; the optimiser (Adam moments, lr schedule) and reward
        scaler start fresh, because the new run's weights and budget differ from the parent's.
      callback: called after every update with that update's P metrics rows (dicts).
      progress: show a tqdm bar with mean return, poured fraction and steps/s.

    Returns:
      :class:`TrainResult`. Same seeds, config, weights and env give the same result on the same
      machine.
    """
    weights = np.asarray(weights, np.float32)
    p = len(seeds)
    if weights.shape != (p, 3):
        raise ValueError(f"weights must be [P, 3] with P = len(seeds) = {p}, got {weights.shape}")
    if init is not None and len(init) != p:
        raise ValueError(f"init needs one Checkpoint or None per member, got {len(init)} entries")
    e, t_steps = config.envs_per_member, config.rollout_steps
    n = p * e
    env_seed = int(np.random.SeedSequence([int(s) for s in seeds]).generate_state(1)[0] >> 1)
    env = make_env(n, env_seed)
    if env.num_envs != n:
        raise ValueError(f"make_env({n}, ...) built an env with {env.num_envs} envs; need P * E")
    d, a = int(env.obs_dim), int(env.act_dim)
    states = _init_states(seeds, d, a, config, init)
    act, norm, update = make_act(config), make_normalize(config), make_update(config)
    act_keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(int(s)), 1) for s in seeds])
    w_dev = jnp.asarray(weights)
    schedule = lr_schedule(config)

    obs = _check_obs(env.reset(env_seed), n, d)
    buf = {
        "obs": np.zeros((t_steps, p, e, d), np.float32),
        "raw_obs": np.zeros((t_steps, p, e, d), np.float32),
        "actions": np.zeros((t_steps, p, e, a), np.float32),
        "logp": np.zeros((t_steps, p, e), np.float32),
        "values": np.zeros((t_steps, p, e), np.float32),
        "terms": np.zeros((t_steps, p, e, 3), np.float32),
        "dones": np.zeros((t_steps, p, e), bool),
    }
    info_buf = {k: np.full((t_steps, n), np.nan) for k in ("poured_fraction", "spilled_fraction")}
    tracker = _EpisodeTracker(n)
    rows: list[dict] = []
    bar = _progress(config.num_updates, progress)
    shown = {"return": {}, "poured_fraction": {}}  # last finite value per member, for the bar
    keeper = _Keeper(p, config)
    start = time.perf_counter()
    for u in range(config.num_updates):
        t0 = time.perf_counter()
        diverged, nonfinite = np.zeros(n, np.int64), np.zeros(n, np.int64)
        for t in range(t_steps):
            raw = obs.reshape(p, e, d)
            out = act(states.params, states.obs_stats, raw, act_keys)
            a_clip, a_raw, logp, v, o_norm, act_keys = out
            buf["raw_obs"][t] = raw
            buf["obs"][t], buf["actions"][t] = o_norm, a_raw
            buf["logp"][t], buf["values"][t] = logp, v
            obs, terms, done, info = env.step(np.asarray(a_clip).reshape(n, a))
            obs = _check_obs(obs, n, d)
            terms = np.asarray(terms, np.float32).reshape(p, e, 3)
            if not (np.isfinite(obs).all() and np.isfinite(terms).all()):
                # a diverged env must not poison the learner; it is counted in "nonfinite"
                nonfinite += ~np.isfinite(terms).all(-1).reshape(n) | ~np.isfinite(obs).all(-1)
                obs, terms = np.nan_to_num(obs, posinf=0, neginf=0), np.nan_to_num(terms)
            buf["terms"][t] = terms
            buf["dones"][t] = np.asarray(done, bool).reshape(p, e)
            for k, arr in info_buf.items():
                if k in info:
                    arr[t] = np.asarray(info[k], np.float64)
            if "diverged" in info:
                diverged += np.asarray(info["diverged"], bool).reshape(n)
        last = norm(states.obs_stats, obs.reshape(p, e, d))
        rollout = Rollout(**{k: np.swapaxes(v, 0, 1) for k, v in buf.items()}, last_obs=last)
        acted = states  # the policy that collected this rollout (arrays are immutable)
        states, m = update(states, rollout, w_dev)
        m = jax.tree.map(np.asarray, m)
        now = time.perf_counter()
        sps = n * t_steps / (now - t0)
        ep = tracker.process(m, buf["dones"].reshape(t_steps, n), info_buf, p, e)
        keeper.observe(u, acted, [ep[i]["return"] for i in range(p)])
        new_rows = []
        for i in range(p):
            row = {
                "member": i,
                "update": u,
                "env_steps": (u + 1) * e * t_steps,
                **ep[i],
                "reward_mean": float(m["reward"][i].mean()),
                "time_discount": float(m["r_time_discount"][i].mean()),
                "diverged": int(diverged[i * e : (i + 1) * e].sum()),
                "nonfinite": int(nonfinite[i * e : (i + 1) * e].sum()),
                "steps_per_s": sps,
                "wall_s": now - start,
                "lr": float(schedule(u * config.epochs * config.minibatches)),
            }
            row.update({k: float(m[k][i]) for k in LOSS_KEYS})
            row.update(w_a=float(weights[i, 0]), w_t=float(weights[i, 1]), w_e=float(weights[i, 2]))
            new_rows.append(row)
        rows.extend(new_rows)
        if callback is not None:
            callback(new_rows)
        if bar is not None:
            bar.update(1)
            for r in new_rows:
                for k in ("return", "poured_fraction"):
                    if np.isfinite(r[k]):
                        shown[k][r["member"]] = r[k]
            bar.set_postfix(_postfix(shown, sps))
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - start
    ckpts = [
        Checkpoint.from_member(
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
        for i in range(p)
    ]
    return TrainResult(ckpts, pd.DataFrame(rows), wall)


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

    def member(self, i: int, final: Any) -> Any:
        """Member ``i``'s state to hand back: the kept one, else the final one."""
        if self.states[i] is not None:
            return self.states[i]
        return jax.tree.map(lambda x: x[i], final)


def _init_states(seeds, d, a, config, init):
    members = []
    for i, s in enumerate(seeds):
        ck = init[i] if init is not None else None
        key = jax.random.PRNGKey(int(s))
        if ck is None:
            members.append(init_member(key, d, a, config))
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
        members.append(init_member(key, d, a, config, ck.params, ck.obs_stats))
    return jax.tree.map(lambda *xs: jnp.stack(xs), *members)


def _check_obs(obs: Any, n: int, d: int) -> np.ndarray:
    obs = np.asarray(obs, np.float32)
    if obs.shape != (n, d):
        raise ValueError(f"env returned observations of shape {obs.shape}, expected {(n, d)}")
    return obs


class _EpisodeTracker:
    """Accumulates per-env episode sums across rollouts (episodes span updates)."""

    def __init__(self, n: int):
        self.ret = np.zeros(n)
        self.acc = np.zeros(n)
        self.eff = np.zeros(n)

    def process(self, m: dict, dones: np.ndarray, info: dict, p: int, e: int) -> list[dict]:
        """``m`` holds [P, T, E] per-step rewards; ``dones`` [T, N]. Per-member episode stats."""

        def tn(x):
            return np.swapaxes(x, 0, 1).reshape(dones.shape)

        r, ra, re = tn(m["reward"]), tn(m["r_accuracy"]), tn(m["r_effort"])
        fin: list[list[tuple]] = [[] for _ in range(p)]
        for t in range(dones.shape[0]):
            self.ret += r[t]
            self.acc += ra[t]
            self.eff += re[t]
            for j in np.flatnonzero(dones[t]):
                fin[j // e].append(
                    (
                        self.ret[j],
                        self.acc[j],
                        self.eff[j],
                        info["poured_fraction"][t, j],
                        info["spilled_fraction"][t, j],
                    )
                )
            self.ret[dones[t]] = self.acc[dones[t]] = self.eff[dones[t]] = 0.0
        out = []
        for f in fin:
            arr = np.array(f, np.float64).reshape(-1, 5)
            means = [float(np.mean(c)) if len(c) else float("nan") for c in arr.T]
            out.append(
                dict(
                    zip(
                        ("return", "accuracy", "effort", "poured_fraction", "spilled_fraction"),
                        means,
                        strict=True,
                    ),
                    episodes=len(f),
                )
            )
        return out


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="ppo", unit="upd")


def _postfix(shown: dict[str, dict[int, float]], sps: float) -> dict:
    def mean(k):
        return f"{np.mean(list(shown[k].values())):.3g}" if shown[k] else "-"

    return {"return": mean("return"), "poured": mean("poured_fraction"), "sps": f"{sps:.0f}"}
