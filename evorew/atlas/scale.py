"""The return scale per weight: why and how.

Under the paper's reward an episode's return is about ``w_a exp(-t* / w_t) - w_e E`` (t*: when
the target is reached, E: the episode's effort). Its size, and the size of its differences
between good and bad pours, shrinks with w_t: at w_t = 1 s a pour at 1.4 s earns a quarter of
w_a, at 7 s nine tenths of it. One policy trained on episodes of every weight, with one
reward scaler and advantages standardised over minibatches that mix weights, would learn
mostly from the large-return weights; the small-w_t end of the map would be drowned out.

So each episode's reward is divided by the spread of the returns in its weight bin: the
normalised weight box is cut into ``bins x bins`` cells, each keeps exponentially forgetting
statistics of the undiscounted returns of its finished episodes (memory ``memory`` episodes),
and its scale is their standard deviation, floored at ``floor``. A bin with fewer than
``min_episodes`` episodes uses the pooled spread of all bins (1 before any episode). The
spread, not the mean: advantages are differences of returns, and the effort term can make a
mean near zero. The scale lags one update (it is computed from the episodes that finished
before the rollout) and enters the learner as scaled weights ``(w_a / s, w_t, w_e / s)``, which
give exactly ``R / s`` under the paper's formula (:func:`scaled_weights`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ScaleStats(NamedTuple):
    """Per-bin running return statistics (``[bins * bins]`` arrays) and pooled ones (``[]``).

    ``count`` is the number of episodes seen (not forgotten), ``mean``/``var`` the
    exponentially weighted mean and variance."""

    count: np.ndarray
    mean: np.ndarray
    var: np.ndarray
    pooled: np.ndarray  # [3]: count, mean, var of all episodes


def init(bins: int) -> ScaleStats:
    b = bins * bins
    return ScaleStats(np.zeros(b), np.zeros(b), np.zeros(b), np.zeros(3))


def bin_index(u: np.ndarray, bins: int) -> np.ndarray:
    """[...] bin of normalised weights ``u [..., 2]`` (box [-1, 1]; beyond it: the edge bin)."""
    u = np.asarray(u, np.float64)
    k = np.clip(np.floor((u + 1.0) / 2.0 * bins), 0, bins - 1).astype(np.int64)
    return k[..., 0] * bins + k[..., 1]


def _fold(count, mean, var, x, memory):
    """One sample ``x`` into exponentially forgetting stats (Welford until ``memory``)."""
    count = count + 1
    a = max(1.0 / count, 1.0 / memory)
    d = x - mean
    mean = mean + a * d
    var = (1.0 - a) * (var + a * d * d)
    return count, mean, var


def update(
    stats: ScaleStats, u: np.ndarray, returns: np.ndarray, bins: int, memory: int
) -> ScaleStats:
    """``stats`` with the finished episodes' returns ``[K]`` at normalised weights ``u [K, 2]``
    folded in, in order."""
    count, mean, var = stats.count.copy(), stats.mean.copy(), stats.var.copy()
    pooled = stats.pooled.copy()
    for b, r in zip(bin_index(u, bins).reshape(-1), np.asarray(returns, float).reshape(-1)):
        if not np.isfinite(r):
            continue
        count[b], mean[b], var[b] = _fold(count[b], mean[b], var[b], r, memory)
        pooled[:] = _fold(pooled[0], pooled[1], pooled[2], r, memory)
    return ScaleStats(count, mean, var, pooled)


def scale(stats: ScaleStats, u: np.ndarray, bins: int, min_episodes: int, floor: float):
    """[...] return scale of normalised weights ``u [..., 2]`` (see the module docstring)."""
    b = bin_index(u, bins)
    pooled = np.sqrt(stats.pooled[2]) if stats.pooled[0] >= 2 else 1.0
    own = np.sqrt(stats.var[b])
    s = np.where(stats.count[b] >= min_episodes, own, pooled)
    return np.maximum(s, floor)


def scaled_weights(weights: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(w_a / s, w_t, w_e / s)`` of ``weights [..., 3]``: the reward under them is ``R / s``."""
    w = np.array(weights, np.float32, copy=True)
    s = np.asarray(s, np.float32)
    w[..., 0] /= s
    w[..., 2] /= s
    return w


def to_arrays(stats: ScaleStats) -> dict[str, np.ndarray]:
    return {f"scale/{k}": np.asarray(v) for k, v in stats._asdict().items()}


def from_arrays(arrays: dict[str, np.ndarray], bins: int) -> ScaleStats:
    s = ScaleStats(*(np.asarray(arrays[f"scale/{k}"], np.float64) for k in ScaleStats._fields))
    if s.count.shape != (bins * bins,):
        raise ValueError(f"return-scale state has {s.count.shape} bins, the config {bins}^2")
    return s
