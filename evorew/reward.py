"""The reward weights and the paper's reward formula.

    R(t) = exp(-t / w_t) * w_a * A(t) - w_e * E(t)

* ``A(t)`` (accuracy) is the step increment of the *credited* transferred mass, in units of the
  target mass: with ``f = scale mass / target mass`` and
  ``g(f) = min(f, 1) - overfill * max(f - 1, 0)``, ``A(t) = g(f_t) - g(f_{t-1})``.
  Its sum over an episode telescopes to ``g(f_T)``: 1 for an exact
  pour, less for an under- or overfill, so that the time discount ``exp(-t / w_t)`` rewards reaching
  the target early. Computed by :func:`evorew.pour.measure.measure`.
* ``t`` is the time since the episode start, seconds.
* ``E(t)`` (effort) is the squared joint torque of the control step, integrated over it:
  ``E = dt * mean_j (tau_j / tau_ref_j)^2`` with ``tau_ref`` a share of each joint's torque limit
  (:attr:`~evorew.pour.config.TaskConfig.effort_reference`), in seconds. Integrating makes
  an episode's total effort independent of the control rate. ``tau`` is what the motors apply,
  the arm's and the glass's weight included (:attr:`~evorew.pour.config.TaskConfig.effort_gravity`):
  holding still costs about 3 per episode, where the glass is held sets most of it, and the
  motion's inertial torques add to it (``benchmarks/reward_optimum.py``).

The formula works on numpy and jax arrays alike (weights broadcast against the terms), so the
batched trainer, the evaluator and tests share this one definition.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

#: Names of the reward terms, in the order they are stacked in term arrays.
TERMS = ("accuracy", "time", "effort")
#: Names of the reward weights, in the order of :meth:`RewardWeights.as_array` (also the
#: weight columns of a run's candidates table and the keys of a skill card's weights).
WEIGHT_NAMES = ("w_a", "w_t", "w_e")


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms.

    Attributes:
      w_a: accuracy weight (> 0), reward per target mass poured. Fixed by the mutation loop.
      w_t: time constant of the exponential time discount in seconds (> 0); small is impatient.
        The baseline, 10 s, is set by this task's trade-off, not by the paper (which gives no
        numbers): pouring slower buys accuracy as ``credit ~ 1 - k / T`` with ``k = 0.054 s``
        over a stream of ``T`` seconds, so by ``T* ~ sqrt(k w_t)`` a pour slower than the
        arm's fastest useful one (0.68 s) pays from ``w_t ~ T^2 / k = 8.6 s`` on
        (``benchmarks/reward_optimum.py``, BENCHMARKS.md "Session 9"). At 10 s the baseline sits
        where the optimum starts to move, and the log-scale grid around it
        (:class:`evorew.search.config.SearchConfig`) spans a decade either way.
      w_e: effort weight (>= 0); large penalises joint torques.
    """

    w_a: float = 10.0
    w_t: float = 10.0
    w_e: float = 0.5

    def __post_init__(self) -> None:
        for name, lo, strict in (("w_a", 0.0, True), ("w_t", 0.0, True), ("w_e", 0.0, False)):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
                raise ValueError(f"RewardWeights.{name} must be a finite number, got {v!r}")
            if (v <= lo) if strict else (v < lo):
                op = ">" if strict else ">="
                raise ValueError(f"RewardWeights.{name} must be {op} {lo}, got {v}")
            object.__setattr__(self, name, float(v))

    def as_array(self) -> np.ndarray:
        """[3] float32 array (w_a, w_t, w_e), the form the batched trainer traces."""
        return np.array([self.w_a, self.w_t, self.w_e], dtype=np.float32)

    @classmethod
    def from_array(cls, a: Any) -> RewardWeights:
        a = np.asarray(a, dtype=np.float64).reshape(3)
        return cls(float(a[0]), float(a[1]), float(a[2]))

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> RewardWeights:
        """The weights of a table row or dict that has the :data:`WEIGHT_NAMES` keys."""
        missing = [k for k in WEIGHT_NAMES if k not in row]
        if missing:
            raise KeyError(f"reward weights need {list(WEIGHT_NAMES)}; missing {missing}")
        return cls(*(float(row[k]) for k in WEIGHT_NAMES))

    def as_tuple(self) -> tuple[float, float, float]:
        """(w_a, w_t, w_e) as Python floats."""
        return (self.w_a, self.w_t, self.w_e)

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def reward(accuracy: Any, time: Any, effort: Any, weights: Any, xp: Any = np) -> Any:
    """The paper's reward for arrays of terms.

    Args:
      accuracy, time, effort: arrays of any common shape ``S`` (e.g. ``[T, B]``).
      weights: a :class:`RewardWeights`, or an array ``[..., 3]`` of (w_a, w_t, w_e) that
        broadcasts against ``S`` once its last axis is split off (e.g. ``[B, 3]`` for ``[T, B]``).
      xp: the array module, ``numpy`` or ``jax.numpy``.

    Returns:
      Array of shape ``S``.
    """
    if isinstance(weights, RewardWeights):
        w_a, w_t, w_e = weights.w_a, weights.w_t, weights.w_e
    else:
        w_a, w_t, w_e = weights[..., 0], weights[..., 1], weights[..., 2]
    return xp.exp(-time / w_t) * w_a * accuracy - w_e * effort


def reward_terms(accuracy: Any, time: Any, effort: Any, weights: Any, xp: Any = np) -> dict:
    """The three weighted parts of the reward separately (they sum to :func:`reward`).

    Returned keys: ``accuracy`` (time-discounted accuracy part), ``time_discount`` (the factor
    ``exp(-t / w_t)``), ``effort`` (the penalty, negative). Used for per-term logging.
    """
    if isinstance(weights, RewardWeights):
        w_a, w_t, w_e = weights.w_a, weights.w_t, weights.w_e
    else:
        w_a, w_t, w_e = weights[..., 0], weights[..., 1], weights[..., 2]
    disc = xp.exp(-time / w_t)
    return {"accuracy": disc * w_a * accuracy, "time_discount": disc, "effort": -w_e * effort}


def credited_fraction(fraction: Any, overfill: float = 1.0, xp: Any = np) -> Any:
    """``g(f) = min(f, 1) - overfill * max(f - 1, 0)``: the credited share of the target."""
    return xp.minimum(fraction, 1.0) - overfill * xp.maximum(fraction - 1.0, 0.0)
