"""Env steps/s while training vs pure rollout of the same VecEnv batch, per population size.

    python benchmarks/train_throughput.py                       # dm_control cartpole balance
    python benchmarks/train_throughput.py --env pour            # evorew.pour.batch.BatchEnv
    python benchmarks/train_throughput.py --env mypkg.envs:make --sizes 1 5 25

``--env`` is ``cartpole``, ``pour`` or ``module:factory`` where ``factory(num_envs, seed)``
returns a VecEnv. For each population size P the env holds P * E envs. Columns:
``rollout_sps`` (random actions, env.step only), ``train_sps`` (median over updates after the
first, which compiles: rollout with the policy + the PPO update), ``train/rollout``, ``act_us``
(one jitted policy call for the whole population) and ``update_ms`` (one jitted population update).

``--batching`` times instead three ways to run the population's act step and update, called
in turn so that the machine's load falls on all alike: ``map``, the learner's (``jax.lax.map``
over the members inside one jitted call, :func:`evorew.ppo.learner.population_map`), ``vmap``
(``jax.vmap`` inside one jitted call) and ``loop`` (one jitted one-member call per member, all
dispatched before any result is read). For each it prints the median wall and CPU time (the
process's, all threads) of the act step (us per control step of the population, with the
copies to the host a rollout makes) and of the update (ms), the seconds the first act + update
took (compilation) and ``dev``, the largest difference of member 0's parameters after one
update from the same way's result at P = 1 (0: the member does not depend on P).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from evorew.ppo import PPOConfig, train_population
from evorew.ppo.learner import (
    Rollout,
    init_member,
    make_act,
    make_update,
    member_act,
    member_update,
)
from evorew.ppo.train import exploration_init


def env_factory(name: str) -> Callable:
    """``cartpole`` | ``pour`` | ``module:factory`` -> ``make_env(num_envs, seed)``."""
    if name == "cartpole":
        from evorew.ppo.dmc import make_dmc

        return make_dmc("cartpole", "balance")
    if name == "pour":
        from evorew.pour.batch import BatchEnv

        return lambda n, s: BatchEnv(n, s)
    if ":" not in name:
        raise SystemExit(f"--env must be cartpole, pour or module:factory, got {name!r}")
    mod, attr = name.split(":", 1)
    return getattr(importlib.import_module(mod), attr)


def random_rollout_sps(env, steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    env.reset(seed)
    acts = rng.uniform(-1, 1, (steps, env.num_envs, env.act_dim)).astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        env.step(a)
    return env.num_envs * steps / (time.perf_counter() - t0)


def core_timings(cfg: PPOConfig, p: int, d: int, a: int, reps: int = 20) -> tuple[float, float]:
    """(act call us, update ms) of the jitted population functions on dummy data."""
    e, t = cfg.envs_per_member, cfg.rollout_steps
    states = jax.tree.map(
        lambda *x: jnp.stack(x), *[init_member(jax.random.PRNGKey(i), d, a, cfg) for i in range(p)]
    )
    act, update = make_act(cfg), make_update(cfg)
    obs = np.random.default_rng(0).normal(size=(p, e, d)).astype(np.float32)
    keys = exploration_init(range(p), e, a)
    c_obs = np.zeros((p, e, 0), np.float32)
    jax.block_until_ready(
        act(states.params, states.obs_stats, states.critic_stats, obs, c_obs, keys)
    )
    t0 = time.perf_counter()
    for _ in range(reps):
        out = act(states.params, states.obs_stats, states.critic_stats, obs, c_obs, keys)
        np.asarray(out[0])
    act_us = (time.perf_counter() - t0) / reps * 1e6
    z = np.zeros
    ro = Rollout(
        z((p, t, e, d), np.float32),
        z((p, t, e, d), np.float32),
        z((p, t, e, a), np.float32),
        z((p, t, e), np.float32),
        z((p, t, e), np.float32),
        z((p, t, e, 3), np.float32),
        z((p, t, e), bool),
        z((p, e, d), np.float32),
        z((p, t, e, 0), np.float32),
        z((p, t, e, 0), np.float32),
        z((p, e, 0), np.float32),
    )
    w = jnp.tile(jnp.array([1.0, 4.0, 0.5]), (p, 1))
    jax.block_until_ready(update(states, ro, w))
    t0 = time.perf_counter()
    for _ in range(3):
        jax.block_until_ready(update(states, ro, w))
    return act_us, (time.perf_counter() - t0) / 3 * 1e3


WAYS = ("map", "vmap", "loop")


def _members(cfg: PPOConfig, p: int, d: int, a: int) -> tuple:
    """(states, raw obs [P, E, D], exploration states, rollouts, weights [P, 3]) of P fresh
    members, one list entry per member; member i's data are random from seed i alone (so member
    0's are the same at every P)."""
    e, t = cfg.envs_per_member, cfg.rollout_steps
    states = [init_member(jax.random.PRNGKey(i), d, a, cfg) for i in range(p)]
    stacked = exploration_init(range(p), e, a)
    explore = [jax.tree.map(lambda x, i=i: x[i], stacked) for i in range(p)]
    obs, ros = [], []
    for i in range(p):
        r = np.random.default_rng(i)
        f32 = np.float32
        obs.append(r.normal(size=(e, d)).astype(f32))
        ros.append(
            Rollout(
                r.normal(size=(t, e, d)).astype(f32),
                r.normal(size=(t, e, d)).astype(f32),
                r.normal(size=(t, e, a)).astype(f32),
                r.normal(size=(t, e)).astype(f32) - 2.0,
                r.normal(size=(t, e)).astype(f32),
                np.abs(r.normal(size=(t, e, 3))).astype(f32),
                r.random((t, e)) < 0.02,
                r.normal(size=(e, d)).astype(f32),
                np.zeros((t, e, 0), f32),
                np.zeros((t, e, 0), f32),
                np.zeros((e, 0), f32),
            )
        )
    w = np.tile(np.array([1.0, 4.0, 0.5], np.float32), (p, 1))
    return states, np.stack(obs), explore, ros, w


def _stacked(members: list) -> object:
    return jax.tree.map(lambda *x: jnp.stack(x), *members)


def population_ways(cfg: PPOConfig) -> dict[str, tuple[Callable, Callable]]:
    """(act, update) of a whole population for each of :data:`WAYS`: ``act(states, obs,
    explore)`` returns the five arrays a rollout keeps on the host, ``update(states, ros, w)``
    the members' new states once computed; ``states``, ``explore`` and ``ros`` are as
    :func:`_inputs` gives them."""
    act_one = functools.partial(member_act, cfg)
    upd_one = functools.partial(member_update, cfg)

    def batched(act_p, upd_p):
        def act(states, obs, explore):
            c = np.zeros((*obs.shape[:-1], 0), np.float32)
            out = act_p(states.params, states.obs_stats, states.critic_stats, obs, c, explore)
            return [np.asarray(x) for x in out[:5]]

        def update(states, ros, w):
            return jax.block_until_ready(upd_p(states, ros, w)[0])

        return act, update

    act1, upd1 = jax.jit(act_one), jax.jit(upd_one)

    def loop_act(states, obs, explore):
        c = np.zeros((obs.shape[1], 0), np.float32)
        outs = [
            act1(s.params, s.obs_stats, s.critic_stats, o, c, x)
            for s, o, x in zip(states, obs, explore)
        ]
        return [[np.asarray(x) for x in out[:5]] for out in outs]

    def loop_update(states, ros, w):
        outs = [upd1(s, r, w[i]) for i, (s, r) in enumerate(zip(states, ros, strict=True))]
        return jax.block_until_ready([o[0] for o in outs])

    vmapped = (jax.jit(jax.vmap(act_one)), jax.jit(jax.vmap(upd_one)))
    return {
        "map": batched(make_act(cfg), make_update(cfg)),
        "vmap": batched(*vmapped),
        "loop": (loop_act, loop_update),
    }


def _inputs(way: str, states: list, explore: list, ros: list) -> tuple:
    """The members' states, noise states and rollouts as ``way`` takes them (a list for the
    loop, stacked ``[P, ...]`` once for map and vmap, as the training loop keeps them)."""
    if way == "loop":
        return states, explore, ros
    return _stacked(states), _stacked(explore), _stacked(ros)


def _member0_params(way: str, new_states) -> list[np.ndarray]:
    first = new_states[0] if way == "loop" else jax.tree.map(lambda x: x[0], new_states)
    return [np.asarray(x) for x in jax.tree.leaves(first.params)]


def _timed(fn: Callable, *args) -> tuple[float, float]:
    """(wall, CPU) seconds of ``fn(*args)``; CPU is this process's (all its threads)."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - w0, time.process_time() - c0


def batching_timings(cfg: PPOConfig, p: int, d: int, a: int, reps: int = 30) -> dict:
    """Per way of :func:`population_ways` (called in turn): the median wall and CPU time of
    act (us) and update (ms), the wall seconds of the first act + update (compilation) and
    member 0's parameters after the first update (``params``)."""
    states, obs, explore, ros, w = _members(cfg, p, d, a)
    ways = population_ways(cfg)
    inputs = {k: _inputs(k, states, explore, ros) for k in ways}
    times: dict[str, dict[str, list]] = {k: {"act": [], "update": []} for k in ways}
    out: dict[str, dict] = {k: {} for k in ways}
    for k, (act, update) in ways.items():
        s, x, r = inputs[k]
        t0 = time.perf_counter()
        act(s, obs, x)
        new = update(s, r, w)
        out[k]["compile_s"] = time.perf_counter() - t0
        out[k]["params"] = _member0_params(k, new)
    for i in range(reps):
        for k, (act, update) in ways.items():
            s, x, r = inputs[k]
            times[k]["act"].append(_timed(act, s, obs, x))
            if i % 5 == 0:
                times[k]["update"].append(_timed(update, s, r, w))
    for k, parts in times.items():
        for part, scale in (("act", 1e6), ("update", 1e3)):
            wall, cpu = np.median(np.array(parts[part]), axis=0) * scale
            out[k][part] = float(wall)
            out[k][f"{part}_cpu"] = float(cpu)
    return out


def run_batching(make_env: Callable, sizes: list[int], cfg: PPOConfig) -> list[dict]:
    env = make_env(1, 0)
    rows, alone = [], None
    for p in sorted(set(sizes) | {1}):
        per_way = batching_timings(cfg, p, env.obs_dim, env.act_dim)
        alone = alone or {k: v["params"] for k, v in per_way.items()}
        for k in WAYS:
            r = per_way[k]
            diffs = zip(r.pop("params"), alone[k], strict=True)
            r = {"P": p, "way": k, **r, "dev": max(float(np.max(np.abs(x - y))) for x, y in diffs)}
            rows.append(r)
            print(
                f"{p:>4d} {k:>5} {r['act']:>8.0f} {r['act_cpu']:>8.0f} {r['update']:>9.1f} "
                f"{r['update_cpu']:>10.1f} {r['compile_s']:>8.1f} {r['dev']:>8.1g}",
                flush=True,
            )
    return rows


def run(make_env: Callable, sizes: list[int], cfg: PPOConfig, rollout_steps: int) -> list[dict]:
    rows = []
    for p in sizes:
        env = make_env(p * cfg.envs_per_member, 0)
        r_sps = random_rollout_sps(env, rollout_steps)
        res = train_population(
            lambda n, s, env=env: env,
            np.tile([1.0, 4.0, 0.5], (p, 1)),
            list(range(p)),
            cfg,
            progress=False,
        )
        per_update = res.metrics.groupby("update")["steps_per_s"].first()
        t_sps = float(per_update.iloc[1:].median()) if len(per_update) > 1 else float("nan")
        act_us, upd_ms = core_timings(cfg, p, env.obs_dim, env.act_dim)
        rows.append(
            {
                "P": p,
                "envs": env.num_envs,
                "rollout_sps": r_sps,
                "train_sps": t_sps,
                "ratio": t_sps / r_sps,
                "act_us": act_us,
                "update_ms": upd_ms,
            }
        )
        print(_fmt(rows[-1]), flush=True)
    return rows


def _fmt(r: dict) -> str:
    return (
        f"{r['P']:>4d} {r['envs']:>6d} {r['rollout_sps']:>12.0f} {r['train_sps']:>10.0f} "
        f"{r['ratio']:>14.2f} {r['act_us']:>8.0f} {r['update_ms']:>10.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--env", default="cartpole")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 5, 25])
    ap.add_argument("--envs-per-member", type=int, default=16)
    ap.add_argument("--rollout-steps", type=int, default=64, help="T per update")
    ap.add_argument("--updates", type=int, default=3, help="training updates (first compiles)")
    ap.add_argument("--random-steps", type=int, default=200, help="steps of the random rollout")
    ap.add_argument(
        "--batching",
        action="store_true",
        help="instead: the population's act and update under lax.map, jax.vmap and a loop",
    )
    args = ap.parse_args()
    cfg = PPOConfig(
        envs_per_member=args.envs_per_member,
        rollout_steps=args.rollout_steps,
        total_env_steps=args.envs_per_member * args.rollout_steps * args.updates,
    )
    print(
        f"env={args.env} E={cfg.envs_per_member} T={cfg.rollout_steps} epochs={cfg.epochs} "
        f"minibatches={cfg.minibatches} devices={jax.devices()}"
    )
    if args.batching:
        print("act: us per control step of the population; update: ms; compile: s; dev: max|diff|")
        print(
            f"{'P':>4} {'way':>5} {'act':>8} {'act_cpu':>8} {'update':>9} {'update_cpu':>10} "
            f"{'compile':>8} {'dev':>8}"
        )
        run_batching(env_factory(args.env), args.sizes, cfg)
        return
    print(
        f"{'P':>4} {'envs':>6} {'rollout_sps':>12} {'train_sps':>10} {'train/rollout':>14} "
        f"{'act_us':>8} {'update_ms':>10}"
    )
    run(env_factory(args.env), args.sizes, cfg, args.random_steps)


if __name__ == "__main__":
    main()
