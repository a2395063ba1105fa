"""The atlas at fixed weights as an ordinary policy checkpoint (a skill).

The conditioned networks see ``[obs, u_t, u_e]``; at fixed weights the last two inputs are
constants, normalised by the observation normaliser to ``c``. Their contribution to each
network's first layer, ``c @ W[D:]``, is then a constant that folds into that layer's bias:
``x @ W + b = obs_n @ W[:D] + (b + c @ W[D:])``. The folded checkpoint takes the task's own
observations (``obs_dim`` = D), acts exactly as the atlas does at those weights, carries them
as its reward weights, and plays, evaluates, records and exports like any trained candidate.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from evorew.atlas.weights import Box
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.learner import make_optimizer
from evorew.ppo.normalize import RunningStats, normalize
from evorew.reward import RewardWeights


def weight_inputs(atlas: Checkpoint, box: Box, weights: RewardWeights) -> np.ndarray:
    """[2] the normalised weight inputs the atlas's first layers see at ``weights``."""
    u = box.normalise(weights.w_t, weights.w_e)
    cfg = atlas.config
    if not cfg.normalize_obs:
        return np.asarray(u, np.float32)
    full = np.zeros(atlas.obs_dim, np.float32)
    full[-2:] = u
    stats = RunningStats(*(jnp.asarray(x) for x in atlas.obs_stats))
    return np.asarray(normalize(stats, jnp.asarray(full), cfg.obs_clip))[-2:]


def _fold_mlp(layers: list[dict], c: np.ndarray) -> list[dict]:
    first = layers[0]
    w, b = np.asarray(first["w"], np.float32), np.asarray(first["b"], np.float32)
    folded = {"w": w[:-2].copy(), "b": (b + c @ w[-2:]).astype(np.float32)}
    return [folded, *[{k: np.asarray(v) for k, v in layer.items()} for layer in layers[1:]]]


def fold(atlas: Checkpoint, box: Box, weights: RewardWeights, meta: dict | None = None):
    """The atlas ``atlas`` (a conditioned checkpoint) at fixed ``weights``: a
    :class:`Checkpoint` over the task's observations (see the module docstring)."""
    if "atlas" not in atlas.meta:
        raise ValueError("fold needs the atlas's conditioned checkpoint (RUN/atlas/atlas.npz)")
    c = weight_inputs(atlas, box, weights)
    p = atlas.params
    params = {
        "actor": {
            "mlp": _fold_mlp(p["actor"]["mlp"], c),
            "log_std": np.asarray(p["actor"]["log_std"]),
        },
        "critic": {"mlp": _fold_mlp(p["critic"]["mlp"], c)},
    }
    s = atlas.obs_stats
    obs_stats = RunningStats(
        np.asarray(s.count), np.asarray(s.mean)[:-2].copy(), np.asarray(s.var)[:-2].copy()
    )
    opt = make_optimizer(atlas.config).init(params)
    return Checkpoint(
        params=params,
        obs_stats=obs_stats,
        ret_stats=atlas.ret_stats,
        opt_state=jax.tree.map(np.asarray, opt),
        config=atlas.config,
        weights=weights.as_array(),
        obs_dim=atlas.obs_dim - 2,
        act_dim=atlas.act_dim,
        versions=dict(atlas.versions),
        meta={
            **{k: v for k, v in atlas.meta.items() if k != "atlas"},
            "from_atlas": atlas.meta["atlas"],
            "folded_at": weights.to_dict(),
            **(meta or {}),
        },
    )
