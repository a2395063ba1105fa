"""Does PPO's policy gradient still point somewhere once the exploration noise is annealed?

A checkpoint's policy is run at a chosen exploration std on ``--batches`` independent batches
of full episodes (``--envs`` simulations each, seeded apart), exactly as training collects them:
its own critic, reward scaler and weights give each batch's GAE advantages
(:func:`evorew.ppo.learner.learning_batch`). For each batch the gradient of PPO's policy loss
with respect to the actor's weights is taken at the checkpoint (the first minibatch step's
gradient, ratio 1). Per std it prints:

* ``cos``: the mean cosine between the gradients of two different batches. Two batches that
  measure the same direction agree (cos near 1); gradients that are mostly sampling noise are
  near orthogonal (cos near 0).
* ``snr``: ``|E g|^2 / E |g - E g|^2``, the common direction's squared length against a
  batch's spread about it (both estimated without bias from the batches, so it can come out
  below 0 where the direction is lost in the spread).
* ``corr``: the correlation between an action's (normalised) advantage and its noise, projected
  on the advantage-weighted noise direction: how much of the advantage the exploration explains.
  The direction is fitted to the same samples, so unrelated noise still gives about
  ``sqrt(A / B)`` (0.02 for 6 actions and 8000 samples).

The likelihood-ratio gradient is ``(1/sigma) E[A eps grad mu]``: its signal ``E[A eps]``
shrinks with sigma, its spread does not, so its direction should fade as the std is annealed.
Advantage normalisation and Adam then keep the step's size anyway. This benchmark measures how
fast the direction fades on the pour.

``--wait-from T`` also splits each gradient at T s into the pour and the wait after it
(:func:`phase_gradients`): how large and how repeatable each part is, and how each moves where
the glass waits, the lever of the effort term; then the effort term's own share of that push,
the same batches scored with and without it (:func:`effort_push`).

    python benchmarks/gradient_snr.py CKPT [CKPT ...] [--log-stds=-2,-3,-4.5] [--batches 4]
        [--envs 32] [--seed 0] [--wait-from 3.0]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.ppo import losses, networks
from evorew.ppo.acting import check_obs, collect_rollout, critic_dim, critic_obs, env_seeds
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.learner import MemberState, init_member, learning_batch, make_act, make_normalize
from evorew.ppo.train import exploration_init


def _batches(
    ck: Checkpoint,
    log_std: float,
    batches: int,
    envs: int,
    seed: int,
    task: TaskConfig,
    threads: int = 1,
):
    """``batches`` independent batches of ``envs`` full episodes of the checkpoint's policy at
    ``log_std``, as training collects them: (config, stacked member states, stacked rollouts,
    reward weights)."""
    t = task.episode_steps
    config = dataclasses.replace(ck.config, envs_per_member=envs, rollout_steps=t)
    params = jax.tree.map(jnp.asarray, ck.params)
    params["actor"]["log_std"] = jnp.full_like(params["actor"]["log_std"], log_std)
    c = ck.critic_dim
    one = init_member(
        jax.random.PRNGKey(seed),
        ck.obs_dim,
        ck.act_dim,
        config,
        params=params,
        obs_stats=ck.obs_stats,
        critic_dim=c,
        critic_stats=ck.critic_stats,
    )
    one = one._replace(ret_stats=jax.tree.map(jnp.asarray, ck.ret_stats))
    states = jax.tree.map(lambda x: jnp.stack([x] * batches), one)
    seeds = [seed * 1000 + b for b in range(batches)]
    sims = env_seeds(seeds, envs)
    env = BatchEnv(batches * envs, sims, task, threads=threads)
    if critic_dim(env, config.privileged_critic) != c:
        raise SystemExit("the checkpoint's critic does not match this task's critic-only state")
    obs = check_obs(env.reset(sims), batches * envs, ck.obs_dim)
    explore = exploration_init(seeds, envs, ck.act_dim)
    batch, obs, _ = collect_rollout(env, make_act(config), states, obs, explore, t)
    norm = make_normalize(config)
    last = norm(states.obs_stats, obs.reshape(batches, envs, -1))
    last_c = norm(states.critic_stats, critic_obs(env, c)[0].reshape(batches, envs, c))
    return config, states, batch.rollout(last, last_c), jnp.asarray(ck.weights)


def gradients(
    ck: Checkpoint,
    log_std: float,
    batches: int,
    envs: int,
    seed: int,
    task: TaskConfig,
    threads: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """[batches, G] gradients of the policy loss w.r.t. the actor's weights, one per independent
    batch of ``envs`` full episodes at ``log_std``, and [batches] correlations between each
    batch's normalised advantages and its noise's advantage-weighted projection."""
    config, states, ros, weights = _batches(ck, log_std, batches, envs, seed, task, threads)

    def actor_grad(state: MemberState, ro):
        flat = learning_batch(config, state, ro, weights)[0]
        g = jax.grad(lambda p: losses.ppo_loss(p, flat, config)[0])(state.params)
        vec = jnp.concatenate([x.ravel() for x in jax.tree.leaves(g["actor"]["mlp"])])
        mean, log_std = networks.actor(state.params, flat.obs, config.activation)
        eps = (flat.actions - mean) * jnp.exp(-log_std)  # the noise each action was drawn with
        adv = (flat.adv - flat.adv.mean()) / (flat.adv.std() + 1e-8)
        direction = jnp.mean(adv[:, None] * eps, axis=0)
        proj = eps @ (direction / (jnp.linalg.norm(direction) + 1e-12))
        return vec, jnp.corrcoef(adv, proj)[0, 1]

    out = [actor_grad(_member(states, b), _member(ros, b)) for b in range(batches)]
    return np.stack([np.asarray(g) for g, _ in out]), np.array([float(r) for _, r in out])


def phase_gradients(
    ck: Checkpoint,
    log_std: float,
    batches: int,
    envs: int,
    seed: int,
    task: TaskConfig,
    wait_from: float,
    threads: int = 1,
) -> dict:
    """The policy gradient split by where in the episode its samples lie: the pour (time <
    ``wait_from`` s) and the wait after it (time >= ``wait_from``).

    Both parts come from one batch's advantages, normalised over the whole batch as the loss
    normalises them, so the two parts sum to the batch's policy-gradient term (at the
    checkpoint the ratio is 1 and the clip does not bind). Returns, per batch: ``pour`` and
    ``wait`` [batches, G] (the actor's weights), ``adv_pour`` and ``adv_wait`` [batches] (mean
    |normalised advantage| of the phase's samples), and ``park_wait`` and ``park_pour``
    [batches]: how a plain gradient step down each part moves the policy's mean x command over
    the wait's samples (action units per unit of step size): what the wait's own samples ask of
    where the glass waits, against what the pour's samples do to it through the shared network
    (< 0 is back, toward the box's cheap end, where holding the glass costs least:
    ``benchmarks/reward_optimum.py``)."""
    config, states, ros, weights = _batches(ck, log_std, batches, envs, seed, task, threads)
    parts = [
        _phase_parts(config, _member(states, i), _member(ros, i), weights, envs, task, wait_from)
        for i in range(batches)
    ]
    return {k: np.array([p[k] for p in parts]) for k in parts[0]}


def effort_push(
    ck: Checkpoint,
    log_std: float,
    batches: int,
    envs: int,
    seed: int,
    task: TaskConfig,
    wait_from: float,
    threads: int = 1,
) -> dict:
    """The effort term's own push on where the glass waits: ``park_wait`` of
    :func:`phase_gradients` for the same checkpoint and the same batches (the same seeds, so
    identical rollouts), scored under the checkpoint's weights (``with``) and with w_e = 0
    (``without``); ``push`` = with - without [batches], the effort term's share, paired."""
    config, states, ros, weights = _batches(ck, log_std, batches, envs, seed, task, threads)
    without = weights.at[2].set(0.0)  # the same rollouts, collected once, scored twice
    out = {
        key: np.array(
            [
                _phase_parts(config, _member(states, i), _member(ros, i), w, envs, task, wait_from)[
                    "park_wait"
                ]
                for i in range(batches)
            ]
        )
        for key, w in (("with", weights), ("without", without))
    }
    out["push"] = out["with"] - out["without"]
    return out


def _phase_parts(config, state, ro, weights, envs: int, task: TaskConfig, wait_from: float):
    """One batch's part of :func:`phase_gradients`."""
    flat = learning_batch(config, state, ro, weights)[0]
    adv = (flat.adv - flat.adv.mean()) / (flat.adv.std() + 1e-8)
    t = (jnp.arange(flat.adv.shape[0]) // envs) / task.control_hz  # [T * E], time-major
    wait = (t >= wait_from).astype(jnp.float32)
    log_std = state.params["actor"]["log_std"]
    mlp = state.params["actor"]["mlp"]

    def mean_of(m):
        return networks.actor(
            {"actor": {"mlp": m, "log_std": log_std}}, flat.obs, config.activation
        )[0]

    def surrogate(m, mask):
        logp = networks.log_prob(flat.actions, mean_of(m), log_std)
        return -jnp.mean(mask * adv * jnp.exp(logp - flat.logp))

    g_pour = jax.grad(surrogate)(mlp, 1.0 - wait)
    g_wait = jax.grad(surrogate)(mlp, wait)

    def parked_x(m):
        return jnp.sum(wait * mean_of(m)[:, 0]) / jnp.sum(wait)

    def moves(g):  # d(parked x) along -g: its change per unit of plain gradient step
        return float(jax.jvp(parked_x, (mlp,), (jax.tree.map(lambda x: -x, g),))[1])

    def vec(g):
        return np.concatenate([np.ravel(x) for x in jax.tree.leaves(g)])

    return {
        "pour": vec(g_pour),
        "wait": vec(g_wait),
        "adv_pour": float(jnp.sum((1 - wait) * jnp.abs(adv)) / jnp.sum(1 - wait)),
        "adv_wait": float(jnp.sum(wait * jnp.abs(adv)) / jnp.sum(wait)),
        "park_wait": moves(g_wait),
        "park_pour": moves(g_pour),
    }


def _member(stacked, b: int):
    """Member ``b`` of a population-stacked pytree (a state or a rollout)."""
    return jax.tree.map(lambda x: jnp.asarray(x[b]), stacked)


def agreement(g: np.ndarray) -> dict:
    """Mean pairwise cosine and the signal-to-noise ratio of [K, G] gradients."""
    unit = g / np.linalg.norm(g, axis=1, keepdims=True)
    cos = [float(unit[i] @ unit[j]) for i, j in itertools.combinations(range(len(g)), 2)]
    mean = g.mean(0)
    noise = float(np.sum(g.var(axis=0, ddof=1)))  # a batch's spread about the common direction
    signal = float(mean @ mean) - noise / len(g)  # unbiased |E g|^2
    return {"cos": float(np.mean(cos)), "snr": signal / noise}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--log-stds", default="-2.0,-3.0,-4.5")
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="physics threads (0: every CPU)")
    ap.add_argument(
        "--wait-from",
        type=float,
        default=None,
        help="also split each gradient at this time (s) into the pour and the wait after it",
    )
    args = ap.parse_args()
    task = TaskConfig()
    print(
        f"{args.batches} batches of {args.envs} full episodes per row (seed {args.seed}); "
        "cos: mean cosine between two batches' policy gradients"
    )
    print("checkpoint | log-std |   cos |    snr | adv-noise corr")
    for path in args.checkpoints:
        ck = Checkpoint.load(path)
        for ls in (float(x) for x in args.log_stds.split(",")):
            g, corr = gradients(ck, ls, args.batches, args.envs, args.seed, task, args.threads)
            a = agreement(g)
            print(
                f"{path} | {ls:7.2f} | {a['cos']:5.3f} | {a['snr']:6.3f} | {corr.mean():.3f}",
                flush=True,
            )
    if args.wait_from is not None:
        print_phases(args, task)


def print_phases(args, task: TaskConfig) -> None:
    """The table of :func:`phase_gradients` per checkpoint and std."""
    print(
        f"\nthe gradient split at {args.wait_from:g} s into the pour and the wait: |g| (the "
        "phase's part, summed over the batch as the loss sums it), cos between two batches' "
        "parts, mean |advantage| (normalised over the batch), and d x: how a unit gradient step "
        "down each part moves the mean x command of the wait (< 0: back, cheaper to hold)"
    )
    print(
        "checkpoint | log-std | |g| pour | |g| wait | cos pour | cos wait | |adv| pour | "
        "|adv| wait | d x by wait | d x by pour"
    )
    for path in args.checkpoints:
        ck = Checkpoint.load(path)
        for ls in (float(x) for x in args.log_stds.split(",")):
            r = phase_gradients(
                ck, ls, args.batches, args.envs, args.seed, task, args.wait_from, args.threads
            )
            gp, gw = (np.linalg.norm(r[k], axis=1).mean() for k in ("pour", "wait"))
            cp, cw = (agreement(r[k])["cos"] for k in ("pour", "wait"))
            print(
                f"{path} | {ls:7.2f} | {gp:8.4f} | {gw:8.4f} | {cp:8.3f} | {cw:8.3f} | "
                f"{r['adv_pour'].mean():10.3f} | {r['adv_wait'].mean():10.3f} | "
                f"{r['park_wait'].mean():+11.5f} | {r['park_pour'].mean():+11.5f}",
                flush=True,
            )
    print(
        "\nthe effort term's own push on the wait's x (the same batches scored under the "
        "checkpoint's w_e and under w_e = 0; paired), against the spread of one batch's "
        "other pushes"
    )
    print("checkpoint | log-std |  w_e | push mean +- se | other pushes: mean, sd")
    for path in args.checkpoints:
        ck = Checkpoint.load(path)
        for ls in (float(x) for x in args.log_stds.split(",")):
            r = effort_push(
                ck, ls, args.batches, args.envs, args.seed, task, args.wait_from, args.threads
            )
            se = r["push"].std(ddof=1) / np.sqrt(len(r["push"]))
            print(
                f"{path} | {ls:7.2f} | {ck.weights[2]:4.2f} | {r['push'].mean():+.4f} +- "
                f"{se:.4f} | {r['without'].mean():+.3f}, {r['without'].std(ddof=1):.3f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
