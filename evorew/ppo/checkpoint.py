"""A trained member's policy: parameters, normaliser, optimiser state and metadata in one .npz.

File format (``FORMAT_KIND``, ``FORMAT_VERSION``): a numpy ``.npz`` whose ``__header__`` entry is
UTF-8 JSON (kind, version, config, weights, obs_dim, act_dim, versions, meta) and whose other
entries are the arrays, named by their pytree path (``params/['actor']['mlp'][0]['w']``,
``obs_stats/0``, ``opt_state/3``). Loading rebuilds the pytrees from the config, so a file whose
arrays do not fit its own header is rejected.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from evorew.io import check_header, load_npz, save_npz
from evorew.ppo import networks
from evorew.ppo.config import PPOConfig
from evorew.ppo.learner import make_optimizer
from evorew.ppo.normalize import RunningStats, normalize, stats_init
from evorew.versions import library_versions

FORMAT_KIND = "evorew.ppo.Checkpoint"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt, foreign, of another version or does not fit."""


@dataclasses.dataclass(frozen=True, eq=False)
class Checkpoint:
    """One member's trained policy.

    Attributes:
      params: actor/critic pytree (see :mod:`evorew.ppo.networks`) of numpy float32 arrays.
      obs_stats: observation normaliser, :class:`RunningStats` with ``[obs_dim]`` arrays.
      ret_stats: reward-scaler return statistics, ``[1]`` arrays.
      opt_state: optax state of ``make_optimizer(config)`` (numpy leaves).
      config: the :class:`PPOConfig` it was trained with.
      weights: [3] float32 reward weights (w_a, w_t, w_e) it was trained with.
      obs_dim, act_dim: observation and action sizes.
      versions: ``evorew.versions.library_versions()`` at training time.
      meta: JSON-serialisable extras (seed, env_steps, updates, ...).
      critic_dim: size C of the critic-only state the critic was trained on
        (``PPOConfig.privileged_critic``; 0: none, and files without it in their header).
      critic_stats: its normaliser, ``[C]`` arrays (saved only when C > 0). The policy never
        reads it: it only lets training go on from this checkpoint.
    """

    params: Any
    obs_stats: RunningStats
    ret_stats: RunningStats
    opt_state: Any
    config: PPOConfig
    weights: np.ndarray
    obs_dim: int
    act_dim: int
    versions: dict[str, str] = dataclasses.field(default_factory=dict)
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    critic_dim: int = 0
    critic_stats: RunningStats | None = None

    def __post_init__(self) -> None:
        if self.critic_stats is None:
            object.__setattr__(
                self, "critic_stats", RunningStats(*map(np.asarray, stats_init(self.critic_dim)))
            )

    @classmethod
    def from_member(
        cls,
        state: Any,
        config: PPOConfig,
        weights: np.ndarray,
        obs_dim: int,
        act_dim: int,
        meta: dict[str, Any] | None = None,
    ) -> Checkpoint:
        """From one member's :class:`~evorew.ppo.learner.MemberState` (unstacked)."""
        s = jax.tree.map(np.asarray, state)
        c_stats = RunningStats(*s.critic_stats)
        return cls(
            params=s.params,
            obs_stats=RunningStats(*s.obs_stats),
            ret_stats=RunningStats(*s.ret_stats),
            opt_state=s.opt_state,
            config=config,
            weights=np.asarray(weights, np.float32).reshape(3).copy(),
            obs_dim=int(obs_dim),
            act_dim=int(act_dim),
            versions=library_versions(),
            meta=dict(meta or {}),
            critic_dim=int(c_stats.mean.shape[-1]),
            critic_stats=c_stats,
        )

    def _trees(self) -> dict[str, Any]:
        trees = {
            "params": self.params,
            "obs_stats": self.obs_stats,
            "ret_stats": self.ret_stats,
            "opt_state": self.opt_state,
        }
        if self.critic_dim:
            trees["critic_stats"] = self.critic_stats
        return trees

    # -- persistence ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temp file in the same folder, then rename) to ``path``."""
        path = Path(path)
        arrays = {}
        for name, tree in self._trees().items():
            for key, leaf in _named_leaves(tree):
                arrays[f"{name}/{key}"] = np.asarray(leaf)
        header = {
            "kind": FORMAT_KIND,
            "version": FORMAT_VERSION,
            "config": self.config.to_dict(),
            "weights": [float(w) for w in np.asarray(self.weights).reshape(3)],
            "obs_dim": int(self.obs_dim),
            "act_dim": int(self.act_dim),
            "critic_dim": int(self.critic_dim),
            "versions": self.versions,
            "meta": self.meta,
        }
        return save_npz(path, header, arrays)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        *,
        obs_dim: int | None = None,
        act_dim: int | None = None,
        config: PPOConfig | None = None,
        strict: bool = False,
    ) -> Checkpoint:
        """Read a checkpoint written by :meth:`save`.

        ``obs_dim``/``act_dim``/``config``, when given, must match the file (for ``config`` the
        architecture fields, or every field with ``strict``). Raises :class:`CheckpointError`.
        """
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f"no checkpoint at {path}")
        header, arrays = load_npz(
            path, CheckpointError, "checkpoint", "retrain or restore it from a copy"
        )
        check_header(
            header, FORMAT_KIND, FORMAT_VERSION, path, CheckpointError, "retrain with this version"
        )
        try:
            cfg = PPOConfig.from_dict(header["config"])
            o_dim, a_dim = int(header["obs_dim"]), int(header["act_dim"])
            c_dim = int(header.get("critic_dim", 0))
            if c_dim < 0 or c_dim and not cfg.privileged_critic:
                raise ValueError(f"critic_dim {c_dim} does not fit its config")
            weights = np.asarray(header["weights"], np.float32).reshape(3)
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{path} has an invalid header ({e})") from e
        for name, want, got in (("obs_dim", obs_dim, o_dim), ("act_dim", act_dim, a_dim)):
            if want is not None and want != got:
                raise CheckpointError(f"{path} has {name} = {got}, but {want} is needed")
        if config is not None:
            _check_config(path, cfg, config, strict)
        params = networks.init_params(jax.random.PRNGKey(0), o_dim, a_dim, cfg, c_dim)
        templates = {
            "params": params,
            "obs_stats": stats_init(o_dim),
            "ret_stats": stats_init(1),
            "opt_state": make_optimizer(cfg).init(params),
        }
        if c_dim:
            templates["critic_stats"] = stats_init(c_dim)
        trees = {n: _fill(path, n, t, arrays) for n, t in templates.items()}
        extra = {k.split("/")[0] for k in arrays} - set(templates)
        if extra:
            raise CheckpointError(f"{path} has arrays its header does not explain: {sorted(extra)}")
        return cls(
            params=trees["params"],
            obs_stats=RunningStats(*trees["obs_stats"]),
            ret_stats=RunningStats(*trees["ret_stats"]),
            opt_state=trees["opt_state"],
            config=cfg,
            weights=weights,
            obs_dim=o_dim,
            act_dim=a_dim,
            versions=dict(header.get("versions", {})),
            meta=dict(header.get("meta", {})),
            critic_dim=c_dim,
            critic_stats=RunningStats(*trees["critic_stats"]) if c_dim else None,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Checkpoint):
            return NotImplemented
        if (
            self.config,
            self.obs_dim,
            self.act_dim,
            self.versions,
            self.meta,
            self.critic_dim,
        ) != (
            other.config,
            other.obs_dim,
            other.act_dim,
            other.versions,
            other.meta,
            other.critic_dim,
        ) or not np.array_equal(self.weights, other.weights):
            return False
        for name, tree in self._trees().items():
            a, b = _named_leaves(tree), _named_leaves(other._trees()[name])
            if [k for k, _ in a] != [k for k, _ in b]:
                return False
            for (_, x), (_, y) in zip(a, b, strict=True):
                x, y = np.asarray(x), np.asarray(y)
                if x.dtype != y.dtype or not np.array_equal(x, y):
                    return False
        return True

    # -- evaluation -------------------------------------------------------------------------
    def policy(
        self, deterministic: bool = True, seed: int = 0
    ) -> Callable[[np.ndarray], np.ndarray]:
        """A function ``obs [N, obs_dim] -> actions [N, act_dim]`` in [-1, 1] (float32).

        Deterministic: the clipped Gaussian mean. Otherwise a clipped sample with the noise the
        policy was trained with (``PPOConfig.noise_correlation``: per-row noise carried from call
        to call); the noise comes from a key seeded by ``seed`` and advanced on every call (so
        repeated runs repeat).
        """
        cfg = self.config
        params = jax.tree.map(jnp.asarray, self.params)
        stats = RunningStats(*(jnp.asarray(x) for x in self.obs_stats))

        @jax.jit
        def act(obs, key, z):
            if cfg.normalize_obs:
                obs = normalize(stats, obs, cfg.obs_clip)
            mean, log_std = networks.actor(params, obs, cfg.activation)
            if not deterministic:
                z = networks.correlated_noise(key, z, cfg.noise_correlation)
                mean = mean + jnp.exp(log_std) * z
            return jnp.clip(mean, -1.0, 1.0), z

        state: dict[str, Any] = {"key": jax.random.PRNGKey(seed), "z": None}

        def fn(obs: np.ndarray) -> np.ndarray:
            obs = np.asarray(obs, np.float32)
            if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
                raise ValueError(
                    f"policy expects observations [N, {self.obs_dim}], got shape {obs.shape}"
                )
            state["key"], sub, first = jax.random.split(state["key"], 3)
            z = state["z"]
            if z is None or z.shape != (obs.shape[0], self.act_dim):
                z = jax.random.normal(first, (obs.shape[0], self.act_dim), jnp.float32)
            a, state["z"] = act(obs, sub, z)
            return np.asarray(a)

        return fn


def _named_leaves(tree: Any) -> list[tuple[str, Any]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(p), leaf) for p, leaf in flat]


def _fill(path: Path, name: str, template: Any, arrays: dict[str, np.ndarray]) -> Any:
    flat, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for p, t in flat:
        key = f"{name}/{jax.tree_util.keystr(p)}"
        if key not in arrays:
            raise CheckpointError(f"{path} lacks array {key!r}; it does not fit its own header")
        a = arrays[key]
        t = np.asarray(t)
        if a.shape != t.shape or a.dtype != t.dtype:
            raise CheckpointError(
                f"{path}: array {key!r} is {a.dtype}{list(a.shape)}, the header's config needs "
                f"{t.dtype}{list(t.shape)}"
            )
        leaves.append(a)
    n_expected = sum(1 for k in arrays if k.startswith(name + "/"))
    if n_expected != len(leaves):
        raise CheckpointError(f"{path} has extra {name} arrays that its config does not explain")
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _check_config(path: Path, saved: PPOConfig, want: PPOConfig, strict: bool) -> None:
    a, b = saved.to_dict(), want.to_dict()
    keys = a if strict else saved.architecture()
    diff = [f"{k}: saved {a[k]!r} vs {b[k]!r}" for k in keys if a[k] != b[k]]
    if diff:
        raise CheckpointError(f"{path} was trained with a different config ({'; '.join(diff)})")


def average_actor(checkpoints: list[Checkpoint]) -> Checkpoint:
    """The Polyak-Ruppert average of a run's policies: the last checkpoint with its actor's
    weights replaced by their mean over ``checkpoints`` (the snapshots of one member's run,
    oldest first; ``train_population(snapshot=...)``).

    Constant-step stochastic gradient steps that have lost their direction walk around the
    optimum instead of converging to it; the mean of the walk's iterates sits nearer the optimum
    than its last step (Polyak and Juditsky, SIAM J. Control Optim. 1992; the same average over
    the tail of a run is SWA, Izmailov et al., UAI 2018). Only the actor's ``mlp`` is averaged:
    the log-std, the critic, the normalisers and the optimiser state are the last checkpoint's,
    and ``meta["averaged"]`` records the updates averaged over.

    On the pour it did not help (``benchmarks/policy_path.py``, BENCHMARKS.md "Session 13"):
    after the noise anneal the rubric of the mean action holds within 1-2 episodes per 20
    updates, so there is little walk to cancel, and an average across the anneal mixes policies
    fitted to different noise.
    """
    if not checkpoints:
        raise ValueError("average_actor needs at least one checkpoint")
    last = checkpoints[-1]
    arch = last.config.architecture()
    for ck in checkpoints:
        if ck.config.architecture() != arch or (ck.obs_dim, ck.act_dim) != (
            last.obs_dim,
            last.act_dim,
        ):
            raise ValueError(
                "average_actor: the checkpoints' networks differ (architecture, obs_dim or "
                "act_dim); average the snapshots of one member's run only"
            )
    mlps = [ck.params["actor"]["mlp"] for ck in checkpoints]
    mean = jax.tree.map(lambda *xs: np.mean(np.stack(xs), axis=0).astype(np.float32), *mlps)
    params = {**last.params, "actor": {**last.params["actor"], "mlp": mean}}
    updates = [ck.meta.get("update") for ck in checkpoints]
    meta = {**last.meta, "averaged": updates}
    return dataclasses.replace(last, params=params, meta=meta)
