"""Training the atlas: one conditioned policy and value over episodes of every weight.

The loop reuses the learner of :mod:`evorew.ppo` as it is (its acting function, its update,
its rollout collection); only the reward weights differ: instead of one ``[3]`` weight per
member it hands the update the ``[T, E, 3]`` weights of every step's own episode (the reward
formula broadcasts them, :func:`evorew.reward.reward`), scaled by the episode's return scale
(:mod:`evorew.atlas.scale`). The atlas is one member (P = 1) with ``ppo.envs_per_member``
simulations. It hands back its last policy whatever ``ppo.keep`` says: returns earned under
different weights do not rank one policy against another.

Resumable: training runs in segments of ``atlas.checkpoint_every`` updates. A segment starts
from fresh episodes (its simulations and its weight draws seeded by (seed, segment)), and the
whole learner state (parameters, optimiser, normalisers, noise, return scale, metrics) is
written atomically after each one (:func:`save_state`), so a killed run continues from its last
segment and ends exactly as an uninterrupted one would.
"""

from __future__ import annotations

import io
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from evorew.atlas import scale as scale_lib
from evorew.atlas.config import AtlasConfig
from evorew.atlas.env import ConditionedEnv
from evorew.atlas.weights import grid_box, sample
from evorew.io import check_header, load_npz, save_npz
from evorew.ppo.acting import collect_rollout
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.learner import (
    cap_log_std,
    current_lr,
    init_member,
    make_act,
    make_normalize,
    make_update,
)
from evorew.ppo.train import LOSS_KEYS, exploration_init
from evorew.reward import reward

STATE_KIND, STATE_VERSION = "evorew.atlas.TrainState", 1


class AtlasStateError(RuntimeError):
    """The atlas's training state file is corrupt or does not fit the run's config."""


def segment_seeds(seed: int, segment: int, envs: int) -> np.ndarray:
    """[E] simulation seeds of a segment: ``SeedSequence([seed, segment, j])``'s first word."""
    return np.array(
        [np.random.SeedSequence([seed, segment, j]).generate_state(1)[0] for j in range(envs)],
        np.int64,
    )


def _fresh(config: AtlasConfig, d: int, a: int) -> dict[str, Any]:
    ppo, seed = config.search.ppo, config.atlas.seed
    member = init_member(jax.random.PRNGKey(seed), d, a, ppo)
    return {
        "states": jax.tree.map(lambda x: jnp.stack([x]), member),
        "explore": exploration_init([seed], ppo.envs_per_member, a),
        "scale": scale_lib.init(config.atlas.scale_bins),
        "update": 0,
        "rows": [],
    }


def save_state(path: Path, st: dict[str, Any]) -> None:
    """Write the training state atomically (one ``.npz``: learner, noise, scale, metrics)."""
    arrays = {}
    for name in ("states", "explore"):
        for k, leaf in enumerate(jax.tree.leaves(st[name])):
            arrays[f"{name}/{k}"] = np.asarray(leaf)
    arrays.update(scale_lib.to_arrays(st["scale"]))
    buf = io.BytesIO()
    pd.DataFrame(st["rows"]).to_parquet(buf, index=False)
    arrays["metrics"] = np.frombuffer(buf.getvalue(), np.uint8)
    header = {"kind": STATE_KIND, "version": STATE_VERSION, "update": int(st["update"])}
    save_npz(path, header, arrays)


def load_state(path: Path, config: AtlasConfig, d: int, a: int) -> dict[str, Any]:
    """The state :func:`save_state` wrote, checked against a fresh one of ``config``."""
    header, arrays = load_npz(
        path, AtlasStateError, "atlas training state", "delete it to train the atlas again"
    )
    check_header(header, STATE_KIND, STATE_VERSION, path, AtlasStateError, "train it again")
    st = _fresh(config, d, a)
    for name in ("states", "explore"):
        leaves, treedef = jax.tree.flatten(st[name])
        got = []
        for k, t in enumerate(leaves):
            x = arrays.get(f"{name}/{k}")
            if x is None or x.shape != np.shape(t):
                raise AtlasStateError(f"{path}: {name} does not fit the run's config")
            got.append(jnp.asarray(x, np.asarray(t).dtype))
        st[name] = jax.tree.unflatten(treedef, got)
    try:
        st["scale"] = scale_lib.from_arrays(arrays, config.atlas.scale_bins)
    except (KeyError, ValueError) as e:
        raise AtlasStateError(f"{path}: {e}") from e
    st["rows"] = pd.read_parquet(io.BytesIO(arrays["metrics"].tobytes())).to_dict("records")
    st["update"] = int(header["update"])
    return st


class _Episodes:
    """Raw (unscaled) and scaled return sums of the running episodes, per simulation."""

    def __init__(self, n: int):
        self.raw, self.scaled = np.zeros(n), np.zeros(n)

    def process(self, raw, scaled, dones, u, info) -> list[dict]:
        """Finished episodes of a rollout: ``raw``/``scaled`` [T, N] rewards, ``dones`` [T, N],
        ``u`` [T, N, 2] normalised weights, ``info`` the batch's [T, N] arrays."""
        out = []
        for t in range(len(dones)):
            self.raw += raw[t]
            self.scaled += scaled[t]
            for j in np.flatnonzero(dones[t]):
                out.append(
                    {
                        "u": u[t, j],
                        "return": self.raw[j],
                        "return_scaled": self.scaled[j],
                        "poured_fraction": info["poured_fraction"][t, j],
                        "spilled_fraction": info["spilled_fraction"][t, j],
                    }
                )
            self.raw[dones[t]] = 0.0
            self.scaled[dones[t]] = 0.0
        return out


def _mean(eps: list[dict], key: str) -> float:
    v = np.array([e[key] for e in eps], float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def train_atlas(
    config: AtlasConfig,
    state_path: str | os.PathLike,
    make_env: Callable[[int, np.ndarray], Any],
    on_segment: Callable[[dict[str, Any]], None] | None = None,
    verbose: bool = True,
) -> tuple[Checkpoint, pd.DataFrame]:
    """Train (or go on training, from ``state_path``) the atlas of ``config``.

    ``make_env(num_envs, seeds)`` builds the task's VecEnv (called once). Returns the
    conditioned policy's :class:`Checkpoint` (``obs_dim`` = the task's + 2, ``weights`` = the
    baseline's, ``meta["atlas"]`` the box) and the metrics, one row per update (columns:
    update, env_steps, return (raw, mean over the episodes that finished), return_scaled,
    episodes, poured_fraction, spilled_fraction, scale_min, scale_max, w_t_mean, w_e_mean,
    diverged, nonfinite, lr, steps_per_s, wall_s and the learner's loss keys).
    """
    search, at = config.search, config.atlas
    ppo, seed = search.ppo, at.seed
    e, t_steps = ppo.envs_per_member, ppo.rollout_steps
    box = grid_box(search)
    inner = make_env(e, segment_seeds(seed, 0, e))
    d, a = int(inner.obs_dim) + 2, int(inner.act_dim)
    state_path = Path(state_path)
    st = load_state(state_path, config, d, a) if state_path.is_file() else _fresh(config, d, a)
    act, norm, update = make_act(ppo), make_normalize(ppo), make_update(ppo)
    total = ppo.num_updates
    start = time.perf_counter()
    while st["update"] < total:
        seg = st["update"] // at.checkpoint_every
        rng = np.random.default_rng([seed, seg])
        env = ConditionedEnv(
            inner, box, lambda n, rng=rng: sample(search, box, at.sampling, rng, n)
        )
        obs = env.reset(segment_seeds(seed, seg, e))
        states = st["states"]._replace(ret_acc=jnp.zeros_like(st["states"].ret_acc))
        explore, tracker = st["explore"], _Episodes(e)
        for u in range(st["update"], min((seg + 1) * at.checkpoint_every, total)):
            t0 = time.perf_counter()
            batch, obs, explore = collect_rollout(env, act, states, obs, explore, t_steps)
            w = env.take_step_weights()  # [T, E, 3]
            uw = box.normalise(w[..., 1], w[..., 2])
            if at.return_scale == "bins":
                s = scale_lib.scale(
                    st["scale"], uw, at.scale_bins, at.scale_min_episodes, at.scale_floor
                )
            else:
                s = np.ones(w.shape[:2])
            w_eff = scale_lib.scaled_weights(w, s)[None]
            last = norm(states.obs_stats, obs.reshape(1, e, d))
            no_critic_state = np.zeros((1, e, 0), np.float32)  # AtlasConfig refuses one
            states, m = update(states, batch.rollout(last, no_critic_state), jnp.asarray(w_eff))
            if (ceiling := ppo.log_std_ceiling(u)) is not None:
                states = cap_log_std(states, ceiling)
            m = jax.tree.map(np.asarray, m)
            terms = batch.fields["terms"][:, 0]  # [T, E, 3]
            raw = reward(terms[..., 0], terms[..., 1], terms[..., 2], w)
            eps = tracker.process(raw, m["reward"][0], batch.dones, uw, batch.info)
            if eps:
                st["scale"] = scale_lib.update(
                    st["scale"],
                    np.array([x["u"] for x in eps]),
                    np.array([x["return"] for x in eps]),
                    at.scale_bins,
                    at.scale_memory,
                )
            now = time.perf_counter()
            row = {
                "update": u,
                "env_steps": (u + 1) * ppo.batch_size,
                "return": _mean(eps, "return"),
                "return_scaled": _mean(eps, "return_scaled"),
                "episodes": len(eps),
                "poured_fraction": _mean(eps, "poured_fraction"),
                "spilled_fraction": _mean(eps, "spilled_fraction"),
                "scale_min": float(np.min(s)),
                "scale_max": float(np.max(s)),
                "w_t_mean": float(w[..., 1].mean()),
                "w_e_mean": float(w[..., 2].mean()),
                "diverged": int(batch.diverged.sum()),
                "nonfinite": int(batch.nonfinite.sum()),
                "lr": float(current_lr(ppo, states, 1, u * ppo.epochs * ppo.minibatches)[0]),
                "steps_per_s": e * t_steps / (now - t0),
                "wall_s": now - start,
                **{k: float(m[k][0]) for k in LOSS_KEYS},
            }
            st["rows"].append(row)
            st["update"] = u + 1
        st["states"], st["explore"] = states, explore
        save_state(state_path, st)
        if verbose:
            r = st["rows"][-1]
            print(
                f"atlas: update {st['update']}/{total}, return {r['return']:.3g}, poured "
                f"{r['poured_fraction']:.2f}, {r['steps_per_s']:.0f} steps/s",
                file=sys.stderr,
            )
        if on_segment is not None:
            on_segment(st)
    member = jax.tree.map(lambda x: np.asarray(x[0]), st["states"])
    meta = {
        "atlas": {"box": box.to_dict(), "sampling": at.sampling, "return_scale": at.return_scale},
        "seed": int(seed),
        "env_steps": int(st["update"] * ppo.batch_size),
        "updates": int(st["update"]),
        "inherited": False,
    }
    ck = Checkpoint.from_member(member, ppo, search.baseline.as_array(), d, a, meta=meta)
    return ck, pd.DataFrame(st["rows"])
