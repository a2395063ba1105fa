"""Fast, base or slow: the speed of an original-task pour, against a reference pour.

The paper labels its original-task policies "by the characteristic of execution (e.g., task
execution speed)": *slow*, *base* and *fast* pours, fast and slow relative to its baseline pour
(fast reaches the target at ~5.5 s, slow at ~7.5 s). Here the measure is the record's time to
target (:attr:`~evorew.pour.episode.EpisodeRecord.time_to_target`), and the reference is a
:class:`SpeedReference`: the baseline configuration's own pours when the run has them, else the
shipped baseline policy's measured time, else the run's median pour
(:mod:`evorew.behaviour.reference` picks it and says which).

**The boundary rule** (:func:`fit_speed_rule`). In log time, a pour within a factor
``ZONE[0]`` of the reference is base and one beyond a factor ``ZONE[1]`` is fast or slow. In
between, in each of the two zones, the boundary goes through the middle (geometric) of the
widest gap between consecutive pours (the reference counts as a pour) within the zone; the
empty stretch between the zone's outer end and the nearest pour, when no pour lies beyond
that end, counts half (:data:`OPEN_STRETCH_WEIGHT`): there may be no faster (slower) group at
all, and then no gap inside the base group may split it. So the boundary sits in a gap of the
run's times to target rather than at a fixed ratio: two pours 5 % apart fall on the same side
unless the zone holds no wider gap than theirs (a continuum of times), and with no pour in a
zone the boundary is its middle (a factor sqrt(ZONE[0] * ZONE[1]) ~ 1.41 from the reference).
A fitted rule keeps its boundaries in seconds, so a saved label model names another run's pours
with the same boundaries.

**Paired times** (:attr:`SpeedRule.paired`). Every policy of a run is evaluated on the same
randomised episodes, and the liquid drawn for an episode moves its time to target by up to 2x
(the committed quick result's baseline pours take 1.76-3.64 s over its 10 episodes), more than
the weights move a policy's pace. When the reference is the baseline configuration's pours, each
episode's time is therefore first paired with theirs on the same episode
(:func:`evorew.behaviour.reference.paired_times`: ``t x reference / t_baseline``, the time the
pour would take on the baseline's median episode), and the rule is fitted on the policies' median
paired times, one point per policy (the paper names policies, and 240 episodes of a continuum of
paces leave no gap for the boundary): BENCHMARKS.md, session 26.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Factors of the reference time that bound the two zones where the boundary is searched: a pour
#: within ``ZONE[0]`` of the reference is always base, one beyond ``ZONE[1]`` always fast / slow
#: (how they were chosen: BENCHMARKS.md, "Where the labeller's constants come from").
ZONE = (1.1, 1.8)
#: Weight of an empty stretch at a zone's outer end with no pour beyond it (see
#: :func:`boundary`): it has pours on one side only, so it beats a gap between two groups only
#: when it is twice as wide; with no faster (slower) group, a small gap inside the base group
#: must not split it.
OPEN_STRETCH_WEIGHT = 0.5
LABELS = ("fast pour", "base pour", "slow pour")
#: Where a reference comes from, in the order they are tried (``given``: passed by the caller).
SOURCES = ("given", "baseline configuration", "shipped baseline policy", "run median")


@dataclasses.dataclass(frozen=True)
class SpeedReference:
    """The time to target of a base pour and where it comes from.

    Attributes:
      time_s: seconds (NaN: no reference, nothing poured).
      source: one of :data:`SOURCES`.
      detail: human-readable provenance, e.g. "candidates c0004 (9/10 episodes)".
    """

    time_s: float
    source: str
    detail: str = ""

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"speed reference source must be one of {SOURCES}, got {self.source}")
        if not (np.isnan(self.time_s) or self.time_s > 0):
            raise ValueError(f"a reference time to target must be > 0 s, got {self.time_s}")

    def describe(self) -> str:
        """E.g. "3.40 s, the baseline configuration's pours (candidates c0004)"."""
        if not np.isfinite(self.time_s):
            return "none (no pour to refer to)"
        what = {
            "given": "given",
            "baseline configuration": "the baseline configuration's pours",
            "shipped baseline policy": "the shipped baseline policy",
            "run median": "the median pour of this run",
        }[self.source]
        return f"{self.time_s:.2f} s, {what}" + (f" ({self.detail})" if self.detail else "")


@dataclasses.dataclass(frozen=True)
class SpeedRule:
    """Fitted speed boundaries: fast below ``fast_below`` s, slow above ``slow_above`` s.

    ``paired``: the boundaries are in paired seconds (see the module docstring), and the times
    given to :meth:`label` must be paired the same way."""

    reference: SpeedReference
    fast_below: float
    slow_above: float
    paired: bool = False

    @property
    def defined(self) -> bool:
        return bool(np.isfinite(self.fast_below) and np.isfinite(self.slow_above))

    def label(self, time_to_target: float) -> str:
        """ "fast pour", "base pour" or "slow pour" for a time to target in s (NaN: slow)."""
        if not self.defined:
            raise ValueError("this speed rule has no reference: it was fitted without a pour")
        if not np.isfinite(time_to_target) or time_to_target > self.slow_above:
            return "slow pour"
        return "fast pour" if time_to_target < self.fast_below else "base pour"

    def describe(self) -> str:
        """E.g. "reference 3.40 s, the baseline ...; fast < 2.41 s, slow > 4.45 s"."""
        if not self.defined:
            return f"reference {self.reference.describe()}"
        return (
            f"reference {self.reference.describe()}; fast < {self.fast_below:.2f} s, "
            f"slow > {self.slow_above:.2f} s"
            + (", times paired with the baseline's on the same episodes" if self.paired else "")
        )

    def to_dict(self) -> dict:
        """JSON-ready form (NaN as None)."""

        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {
            "reference_s": num(self.reference.time_s),
            "source": self.reference.source,
            "detail": self.reference.detail,
            "fast_below_s": num(self.fast_below),
            "slow_above_s": num(self.slow_above),
            "zone": list(ZONE),
            "paired": self.paired,
        }


def boundary(points: np.ndarray, lo: float, hi: float, outer: str) -> float:
    """The boundary in the zone ``[lo, hi]`` (log seconds) among the sorted log ``points`` (the
    pours and the reference): the middle of the widest stretch of the zone between consecutive
    points; the empty stretch between the zone's ``outer`` end ("lo" or "hi") and the points
    counts :data:`OPEN_STRETCH_WEIGHT` of its width when no point lies beyond that end (there
    may be no faster or slower group at all). Ties go to the stretch found first."""
    pts = np.sort(points)
    best = (0.0, lo, hi)  # (weighted width, start, end); the zone itself when nothing else
    stretches = [(1.0, a, b) for a, b in zip(pts[:-1], pts[1:])]
    if outer == "lo" and pts[0] > lo:
        stretches.insert(0, (OPEN_STRETCH_WEIGHT, -np.inf, pts[0]))
    if outer == "hi" and pts[-1] < hi:
        stretches.append((OPEN_STRETCH_WEIGHT, pts[-1], np.inf))
    for weight, a, b in stretches:
        a, b = max(a, lo), min(b, hi)
        if b > a and weight * (b - a) > best[0]:
            best = (weight * (b - a), a, b)
    return float((best[1] + best[2]) / 2)


def fit_speed_rule(times: np.ndarray, reference: SpeedReference, paired: bool = False) -> SpeedRule:
    """The boundaries of the module's rule for the times to target (s) of a run's original-task
    pours (NaNs ignored) around ``reference``; an undefined rule when the reference is NaN.
    ``paired``: the times are paired ones (the policies' medians), and so is the rule."""
    ref = reference.time_s
    if not np.isfinite(ref):
        return SpeedRule(reference, float("nan"), float("nan"), paired)
    x = np.log(np.asarray(times, dtype=float))
    r, inner, outer = np.log(ref), np.log(ZONE[0]), np.log(ZONE[1])
    pts = np.append(x[np.isfinite(x)], r)
    fast = boundary(pts, r - outer, r - inner, "lo")
    slow = boundary(pts, r + inner, r + outer, "hi")
    return SpeedRule(reference, float(np.exp(fast)), float(np.exp(slow)), paired)
