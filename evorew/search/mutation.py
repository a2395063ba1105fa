"""Gaussian mutation of reward weights: the paper's structured grid and random mutation.

A mutated weight is ``w_i' = w_i + eps_i`` with ``eps_i ~ N(0, sigma_i^2)``, applied to the
time constant ``w_t`` and the effort weight ``w_e``; the accuracy weight ``w_a`` stays fixed.

The structured grid places, per mutated weight, values at chosen z-scores of that Gaussian
(``w = baseline + z * sigma``; default z = (-2, -1, 0, 1, 2): the baseline plus two values below
and two above), and takes the Cartesian product: 5 x 5 = 25 configurations.

The time constant may instead be mutated on a log scale (``t_scale = "log"``):
``w_t' = w_t * exp(eps_t)``, Gaussian noise on ``log w_t`` with ``sigma_t`` in natural-log
units, and grid values ``baseline * exp(z * sigma_t)``. ``w_t`` is a time scale, and what it
does to the reward's optimum depends on its ratio to the task's durations, not its
difference: on the pouring task the return-optimal pour moves between w_t of about 1 s and
15-100 s (BENCHMARKS.md, "Session 6"), a range an additive Gaussian around a few seconds does
not reach without crossing zero. The log-normal is the usual mutation of a scale parameter
(Schwefel's log-normal step-size rule in evolution strategies). ``w_e`` stays additive.

Validity: ``w_t >= min_w_t > 0`` and ``w_e >= 0``. A value below its bound ``lo`` is moved back
by a rule: ``reflect`` mirrors it at the bound (``2 * lo - w``, keeping the distance from the
bound, so the spread of the mutation is kept) and ``clip`` sets it to ``lo``. Every such move
is returned as an :class:`Adjustment` so it can be reported and logged in run.json.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

from evorew.reward import RewardWeights

RULES = ("reflect", "clip")
#: How w_t is mutated: ``additive`` (the paper's ``w + N(0, sigma^2)``) or ``log``
#: (``w * exp(N(0, sigma^2))``).
T_SCALES = ("additive", "log")


def _check_scale(t_scale: str) -> None:
    if t_scale not in T_SCALES:
        raise ValueError(f"t_scale must be one of {T_SCALES}, got {t_scale!r}")


@dataclasses.dataclass(frozen=True)
class Adjustment:
    """One mutated value moved back into the valid range.

    Attributes:
      weight: ``"w_t"`` or ``"w_e"``.
      raw: the value before the rule.
      adjusted: the value after the rule.
      rule: ``"reflect"`` or ``"clip"``.
      where: what was mutated (e.g. ``"grid z=-2.0"`` or a candidate id).
    """

    weight: str
    raw: float
    adjusted: float
    rule: str
    where: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Grid:
    """The structured grid.

    Attributes:
      w_t: [n_t] values of w_t (after the bound rule), in z order.
      w_e: [n_e] values of w_e (after the bound rule), in z order.
      cells: ``(i, j, weights)`` for every configuration, i indexing w_t and j w_e, row major.
      adjustments: every value the bound rule moved.
    """

    w_t: tuple[float, ...]
    w_e: tuple[float, ...]
    cells: tuple[tuple[int, int, RewardWeights], ...]
    adjustments: tuple[Adjustment, ...]


def z_from_quantiles(quantiles: Sequence[float]) -> tuple[float, ...]:
    """z-scores of the standard normal at the given quantiles in (0, 1) (0.5 -> 0)."""
    for q in quantiles:
        if not 0 < q < 1:
            raise ValueError(f"quantiles must be in (0, 1), got {q}")
    return tuple(NormalDist().inv_cdf(q) for q in quantiles)


def apply_bound(
    value: float, lo: float, rule: str, weight: str, where: str = ""
) -> tuple[float, Adjustment | None]:
    """Move ``value`` into ``[lo, inf)`` by ``rule``; returns the value and the adjustment
    (``None`` when the value was valid)."""
    if rule not in RULES:
        raise ValueError(f"bound rule must be one of {RULES}, got {rule!r}")
    value = float(value)
    if value >= lo:
        return value, None
    new = 2.0 * lo - value if rule == "reflect" else float(lo)
    return new, Adjustment(weight, value, new, rule, where)


def grid_values(
    baseline: float,
    sigma: float,
    z: Sequence[float],
    lo: float,
    rule: str,
    weight: str,
    log: bool = False,
) -> tuple[tuple[float, ...], tuple[Adjustment, ...]]:
    """``baseline + z_k * sigma`` (``log``: ``baseline * exp(z_k * sigma)``) for every z-score,
    with the bound rule applied."""
    values, adjustments = [], []
    for zk in z:
        # log: to 12 digits, so that 10 s * exp(-2 ln(10) / 2) is the 1 s it stands for
        raw = (
            float(f"{baseline * np.exp(float(zk) * sigma):.12g}")
            if log
            else baseline + float(zk) * sigma
        )
        v, adj = apply_bound(raw, lo, rule, weight, f"grid z={zk}")
        values.append(v)
        if adj is not None:
            adjustments.append(adj)
    return tuple(values), tuple(adjustments)


def make_grid(
    baseline: RewardWeights,
    sigma_t: float,
    sigma_e: float,
    z: Sequence[float],
    rule: str = "reflect",
    min_w_t: float = 0.1,
    t_scale: str = "additive",
) -> Grid:
    """The structured ``len(z) x len(z)`` grid around ``baseline`` (w_a fixed; ``t_scale``:
    how w_t is spread, see the module docstring)."""
    _check_scale(t_scale)
    wt, adj_t = grid_values(baseline.w_t, sigma_t, z, min_w_t, rule, "w_t", log=t_scale == "log")
    we, adj_e = grid_values(baseline.w_e, sigma_e, z, 0.0, rule, "w_e")
    cells = tuple(
        (i, j, RewardWeights(baseline.w_a, t, e))
        for (i, t), (j, e) in itertools.product(enumerate(wt), enumerate(we))
    )
    return Grid(wt, we, cells, adj_t + adj_e)


def mutate(
    weights: RewardWeights,
    sigma_t: float,
    sigma_e: float,
    rng: np.random.Generator,
    rule: str = "reflect",
    min_w_t: float = 0.1,
    where: str = "",
    t_scale: str = "additive",
) -> tuple[RewardWeights, tuple[Adjustment, ...]]:
    """Random Gaussian mutation of ``weights``: draws ``eps_t, eps_e`` (in that order) from
    ``rng`` and applies the bound rule; ``w_a`` is kept. ``t_scale = "log"`` multiplies w_t by
    ``exp(eps_t)`` instead of adding it."""
    _check_scale(t_scale)
    eps = rng.normal(0.0, 1.0, size=2) * np.array([sigma_t, sigma_e])
    raw_t = weights.w_t * np.exp(eps[0]) if t_scale == "log" else weights.w_t + eps[0]
    t, adj_t = apply_bound(raw_t, min_w_t, rule, "w_t", where)
    e, adj_e = apply_bound(weights.w_e + eps[1], 0.0, rule, "w_e", where)
    adjustments = tuple(a for a in (adj_t, adj_e) if a is not None)
    return RewardWeights(weights.w_a, t, e), adjustments
