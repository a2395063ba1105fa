"""The weight box of the atlas, its normalisation, the per-episode weight draws and the lattice.

The box is the grid's: per mutated weight, from its smallest to its largest grid value
(:func:`evorew.search.mutation.make_grid`, bound rule applied), so the atlas maps exactly the
region the grid samples. A weight enters the networks normalised, ``u = 2 (w - lo) / (hi - lo)
- 1`` (the box is [-1, 1]; a Gaussian draw beyond the box lies beyond it), and an axis of zero
width (sigma 0) normalises to 0. Where the grid spreads w_t on a log scale (``t_scale =
"log"``), the w_t axis is logarithmic throughout: it is normalised in ``log w_t``, the lattice's
w_t are geometric and the box draws are log-uniform, so that each decade gets as many points
and draws as the grid gives it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evorew.reward import RewardWeights
from evorew.search.config import SearchConfig
from evorew.search.mutation import mutate


@dataclasses.dataclass(frozen=True)
class Box:
    """The weight box: ``w_t`` in [t_lo, t_hi] s, ``w_e`` in [e_lo, e_hi]; ``w_a`` fixed."""

    w_a: float
    t_lo: float
    t_hi: float
    e_lo: float
    e_hi: float
    t_log: bool = False
    """The w_t axis is logarithmic (the grid's ``t_scale = "log"``)."""

    def normalise(self, w_t, w_e) -> np.ndarray:
        """[..., 2] normalised (u_t, u_e) of weights ``w_t``, ``w_e`` (broadcast together)."""
        if self.t_log:
            u_t = _unit(np.log(w_t), np.log(self.t_lo), np.log(self.t_hi))
        else:
            u_t = _unit(w_t, self.t_lo, self.t_hi)
        t, e = np.broadcast_arrays(u_t, _unit(w_e, self.e_lo, self.e_hi))
        return np.stack([t, e], axis=-1).astype(np.float32)

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def _unit(w, lo: float, hi: float) -> np.ndarray:
    w = np.asarray(w, np.float64)
    if hi <= lo:
        return np.zeros_like(w)
    return 2.0 * (w - lo) / (hi - lo) - 1.0


def grid_box(config: SearchConfig) -> Box:
    """The box spanned by the grid of ``config`` (its 25 points for the default z-scores)."""
    g = config.grid()
    return Box(
        config.baseline.w_a,
        min(g.w_t),
        max(g.w_t),
        min(g.w_e),
        max(g.w_e),
        t_log=config.t_scale == "log",
    )


def grid_points(config: SearchConfig) -> list[tuple[int, int, RewardWeights]]:
    """The grid's cells ``(i, j, weights)`` (the points the atlas is compared with)."""
    g = config.grid()
    return list(g.cells)


def sample(
    config: SearchConfig, box: Box, sampling: str, rng: np.random.Generator, n: int
) -> np.ndarray:
    """[n, 3] weights (w_a, w_t, w_e), one per episode, drawn from ``rng``.

    ``gaussian``: the paper's mutation of the baseline (:func:`~evorew.search.mutation.mutate`:
    ``w = baseline + N(0, sigma^2)`` per weight, w_t log-normal with ``t_scale = "log"``, the
    bound rule moving a value back into ``w_t >= min_w_t``, ``w_e >= 0``); ``box``: uniform
    over ``box`` (log-uniform in w_t on a log axis).
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    out = np.empty((n, 3), np.float64)
    if sampling == "gaussian":
        for k in range(n):
            w, _ = mutate(
                config.baseline,
                config.sigma_t,
                config.sigma_e,
                rng,
                config.bound_rule,
                config.min_w_t,
                t_scale=config.t_scale,
            )
            out[k] = w.as_array()
    elif sampling == "box":
        u = rng.random((n, 2))
        out[:, 0] = box.w_a
        if box.t_log:
            out[:, 1] = box.t_lo * (box.t_hi / box.t_lo) ** u[:, 0]
        else:
            out[:, 1] = box.t_lo + u[:, 0] * (box.t_hi - box.t_lo)
        out[:, 2] = box.e_lo + u[:, 1] * (box.e_hi - box.e_lo)
    else:
        raise ValueError(f"sampling must be 'gaussian' or 'box', got {sampling!r}")
    return out


@dataclasses.dataclass(frozen=True)
class LatticePoint:
    """One lattice point: indices ``i`` (w_t) and ``j`` (w_e), its weights and its id."""

    i: int
    j: int
    weights: RewardWeights

    @property
    def candidate(self) -> str:
        return f"atlas_t{self.i:02d}_e{self.j:02d}"


def lattice(box: Box, n: int) -> list[LatticePoint]:
    """``n x n`` points evenly over ``box`` (both ends included; w_t geometric on a log axis),
    w_t-major."""
    if n < 2:
        raise ValueError(f"a lattice needs at least 2 points per axis, got {n}")
    ts = np.geomspace(box.t_lo, box.t_hi, n) if box.t_log else np.linspace(box.t_lo, box.t_hi, n)
    es = np.linspace(box.e_lo, box.e_hi, n)
    return [
        LatticePoint(i, j, RewardWeights(box.w_a, float(t), float(e)))
        for i, t in enumerate(ts)
        for j, e in enumerate(es)
    ]
