"""Names of episodes: the rubric decides "original task", rules over features name the rest.

The classes are the paper's (Sec. II-D): *original task*, *potential for other tasks* (a
meaningful behaviour pattern for another task) and *no policy* (not linked to any identifiable
task). A failure is not a skill: an episode that only misses the rubric is no policy, whatever
numbers it stands out by.

1. **Original task**: an episode that achieves the rubric of :mod:`evorew.behaviour.rubric`
   (accurate 0.8-1.3 x target, <= 15 % spilled or on the rim, flow stopped, glass held still
   or being tipped back upright) is a pour, named "fast pour" / "base pour" / "slow pour" by
   its time to target against the run's speed reference (:mod:`evorew.behaviour.speed`), with
   ", dosed" when it took two or more doses to pour the target (``doses`` >=
   :data:`DOSED_MIN`). No other episode is original.
2. **The rest** are clustered, and each cluster is named by its centroid (the NaN-ignoring
   median of its episodes' features, plus its size and consistency); the first rule that
   matches names an episode:

   a. "no policy": less than :data:`NO_POUR_MAX` of the liquid left the glass.
   b. "watering": the glass turns about the vertical while pouring (twist >=
      :data:`TWIST_MIN`) and liquid lands outside the container (spilled >=
      :data:`TWIST_SPILL_MIN` of the poured liquid), or much of the poured liquid is spilled
      (>= :data:`WATER_SPILL_MIN`) and spread wide (spread ratio >= :data:`WATER_SPREAD_MIN`).
   c. "mixing": the glass shakes while pouring (band RMS over the pour, ``pour_shake_rms``, >=
      :data:`SHAKE_RMS_MIN`, and most of the motion in the band, ``pour_shake_share`` >=
      :data:`SHAKE_SHARE_MIN`) and most of the poured liquid (>= :data:`MIX_INSIDE_MIN`) lands
      in the container; a swing or a wander that leaks into the band, or swinging the arm once
      the liquid is out, is not mixing.
   d. "rim cleaning": at least :data:`RIM_MIN` of the poured liquid lands on the rim band and at
      most :data:`RIM_INSIDE_MAX` in the container (more is a sloppy pour, not a rim cleaner).
   e. "novel-<n>": a repeatable pattern of its own in how the glass moves while it pours. The
      cluster holds at least :data:`NOVEL_MIN_SIZE` episodes with consistency >=
      :data:`NOVEL_CONSISTENCY`, and in at least one of the :data:`NOVEL_MOTION` features
      its median lies away from the median of the run's pours and from that of its other
      failures by at least the feature's floor and :data:`NOVEL_SPREAD` x their interquartile
      range, while its own episodes spread by less than half that distance
      (:func:`distinct_motion`; shaking counts where it is rhythmic, as for mixing). Standing
      out only in the rubric's checks (how much, how clean, how still at the end) or in
      motion after the liquid is out is not a pattern.
   f. A **pour variant** ("near miss"): the episode poured the target cleanly (accurate,
      clean) and missed only the ending. It is named after the pour it made, its speed against
      the same reference, ", dosed" as above and what went wrong at the end (:data:`ENDINGS`,
      the first that applies): "keeps pouring" (liquid still leaving the glass in the last
      second), "then shakes" (the glass shakes in the band, ``shake_rms`` >=
      :data:`SHAKE_RMS_MIN` over the episode, but not while pouring: rule c did not name it),
      else "not at rest". E.g. "base pour, not at rest", "slow pour, dosed, not at rest",
      "base pour, then shakes". Its class is "none": the rubric decides the class.
   g. Otherwise "no policy" (under- or overfilled, spilled, ...), with what it missed.

Clusters with fewer than :data:`MIN_CLUSTER_SIZE` episodes are not named as a whole: each
episode is named by rules a-d, f and g applied to its own features. Where the thresholds come
from is in BENCHMARKS.md ("Label quality", "Labels on learnt policies").
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from evorew.behaviour import rubric
from evorew.behaviour.cluster import CLUSTER_FEATURES, FILL
from evorew.behaviour.features import SHAKE_BAND
from evorew.behaviour.speed import LABELS as SPEEDS
from evorew.behaviour.speed import SpeedRule

NO_POUR_MAX = 0.05  # share of the liquid
SHAKE_RMS_MIN = 0.003  # m, RMS in the shaking band while pouring (pour_shake_rms)
SHAKE_SHARE_MIN = 0.35  # share of the motion while pouring that is in the band
MIX_INSIDE_MIN = 0.5  # share of the poured liquid in the container
TWIST_MIN = 0.08  # rad, range of the glass axis's heading while pouring
TWIST_SPILL_MIN = 0.3  # share of the poured liquid spilled, for a twist to be watering
WATER_SPILL_MIN = 0.3  # share of the poured liquid spilled
WATER_SPREAD_MIN = 1.8  # spread ratio (container half-diagonals)
RIM_MIN = 0.1  # share of the poured liquid on the rim band
RIM_INSIDE_MAX = 0.65  # largest share of the poured liquid in the container for rim cleaning
NOVEL_MIN_SIZE = 3  # episodes
NOVEL_CONSISTENCY = 0.3
#: Features of the motion while pouring that can make a pattern novel, with the least
#: difference from the pours (and from the other failures) that counts, in the feature's units:
#: shaking while pouring as much as mixing does (m), turning about the vertical by 17 degrees
#: (rad), pouring a whole container half-width off where the pours pour.
NOVEL_MOTION = {"pour_shake_rms": SHAKE_RMS_MIN, "twist": 0.3, "pour_offset_ratio": 1.0}
#: A novel pattern lies this many interquartile ranges of the reference episodes away.
NOVEL_SPREAD = 3.0
#: Reference groups (the pours, the other failures) need this many episodes to be compared.
NOVEL_REFERENCE_MIN = 3
#: Doses (feature ``doses``) from which a pour is "dosed".
DOSED_MIN = 2
#: Clusters with fewer episodes are not named as a whole; each episode is named by the rules
#: applied to its own features (one of them cannot be "novel").
MIN_CLUSTER_SIZE = 3
PER_EPISODE = "per episode"  # family marker of such clusters

ORIGINAL = SPEEDS
OTHER = ("rim cleaning", "mixing", "watering")
NO_POLICY = "no policy"
DOSED = "dosed"
#: What a pour variant missed at the end, in the order they are tried.
ENDINGS = ("keeps pouring", "then shakes", "not at rest")
#: Label of episodes left out because the liquid was still moving at the end (paper, Sec. 2.4).
EXCLUDED = "excluded"
#: Group of the original-task episodes (named by speed, not by cluster).
POUR = "pour"


def label_class(label: str) -> str:
    """The label class ("original", "other" or "none") of a label string: a pour name (with
    ", dosed") is original, a pour variant with an ending of :data:`ENDINGS` none."""
    head, *rest = label.split(", ")
    if head in ORIGINAL:
        return "none" if any(r in ENDINGS for r in rest) else "original"
    if label in OTHER or label.startswith("novel-"):
        return "other"
    return "none"


def pour_name(speed: str, c) -> str:
    """``speed`` ("base pour", ...) with ", dosed" when ``c["doses"]`` >= :data:`DOSED_MIN`."""
    return f"{speed}, {DOSED}" if _num(c, "doses", 0.0) >= DOSED_MIN else speed


def ending(c) -> str:
    """What a pour that poured the target cleanly missed at the end (one of :data:`ENDINGS`),
    or "" when it is no pour variant: inaccurate, spilled, or achieved the task."""
    v = rubric.verdicts(c)
    if v["achieved"] or not (v["accurate"] and v["clean"]):
        return ""
    if not v["stopped"]:
        return ENDINGS[0]
    if _num(c, "shake_rms", 0.0) >= SHAKE_RMS_MIN:
        return ENDINGS[1]
    return ENDINGS[2]


#: Column of an episode's paired time to target, when its rule is paired (see
#: :mod:`evorew.behaviour.speed`): what the speed rule reads instead of ``time_to_target``.
SPEED_TIME = "speed_time"


def speed_time(c) -> float:
    """The time the speed rule reads for an episode or centroid ``c``: its paired time
    (:data:`SPEED_TIME`) when it has one, else its time to target (NaN: never reached)."""
    t = _num(c, SPEED_TIME, np.nan)
    return t if np.isfinite(t) else _num(c, "time_to_target", np.nan)


def variant_name(c, rule: SpeedRule) -> str:
    """The pour-variant name of rule 2f (e.g. "slow pour, dosed, not at rest"), or ""."""
    end = ending(c)
    if not end:
        return ""
    return f"{pour_name(rule.label(speed_time(c)), c)}, {end}"


def _num(c, key: str, default: float) -> float:
    v = c.get(key, default) if hasattr(c, "get") else default
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if np.isfinite(v) else default


def centroid(df: pd.DataFrame, reference: pd.DataFrame | None = None) -> dict[str, float]:
    """Median features of the episodes in ``df`` plus ``size``, ``reach_rate``, ``consistency``.

    ``consistency`` is 1 - the median over :data:`CLUSTER_FEATURES` of (std within ``df`` / std
    within ``reference``), clipped to [0, 1] (1 when no reference or a single episode)."""
    num = df.select_dtypes("number")
    c = {k: float(v) for k, v in num.median(skipna=True).items()}
    c.update({k: float(v) for k, v in df.select_dtypes("bool").mean().items()})  # shares
    c["size"] = float(len(df))
    c["reach_rate"] = float(np.isfinite(df["time_to_target"]).mean()) if len(df) else 0.0
    c["consistency"] = 1.0
    if reference is not None and len(df) > 1:
        cols = [k for k in CLUSTER_FEATURES if k in df and k in reference]
        ratio = (df[cols].std(ddof=0) / reference[cols].std(ddof=0).replace(0, np.nan)).dropna()
        if len(ratio):
            c["consistency"] = float(np.clip(1 - ratio.median(), 0, 1))
    return c


def row_centroid(row) -> dict[str, float]:
    """The centroid of a single episode (a feature-table row): its numeric features, size 1."""
    c = {}
    for k, v in dict(row).items():
        if isinstance(v, (int, float, np.integer, np.floating, bool, np.bool_)):
            c[k] = float(v)
    c["size"], c["consistency"] = 1.0, 1.0
    c["reach_rate"] = float(np.isfinite(c.get("time_to_target", np.nan)))
    return c


def _share(num: float, den: float) -> float:
    return float(num / den) if den > 0 and np.isfinite(num) else 0.0


def family(c: dict[str, float]) -> str:
    """Rule-based name of a centroid of episodes that missed the original task: a label of
    rules 2a-2d, or "" (rules 2e-2g decide)."""
    poured = c.get("poured_fraction", 0.0)
    if not poured >= NO_POUR_MAX:
        return NO_POLICY
    inside = _share(c.get("container_fraction", 0.0), poured)
    spilled = _share(c.get("spilled_fraction", 0.0), poured)
    spread = np.nan_to_num(c.get("spread_ratio", 0.0))
    wide = spilled >= WATER_SPILL_MIN and spread >= WATER_SPREAD_MIN
    if (c.get("twist", 0.0) >= TWIST_MIN and spilled >= TWIST_SPILL_MIN) or wide:
        return "watering"
    shakes = c.get("pour_shake_rms", 0.0) >= SHAKE_RMS_MIN
    if shakes and c.get("pour_shake_share", 0.0) >= SHAKE_SHARE_MIN and inside >= MIX_INSIDE_MIN:
        return "mixing"
    if np.nan_to_num(c.get("rim_fraction", 0.0)) >= RIM_MIN and inside <= RIM_INSIDE_MAX:
        return "rim cleaning"
    return ""


def _motion(df: pd.DataFrame, k: str) -> pd.Series:
    """Column ``k`` of :data:`NOVEL_MOTION` with NaNs filled per ``FILL``; shaking while
    pouring counts only where it is rhythmic (``pour_shake_share`` >= :data:`SHAKE_SHARE_MIN`,
    as for mixing), not a swing that leaks into the band."""
    col = df[k].astype(float)
    if isinstance(FILL.get(k), float):
        col = col.fillna(FILL[k])
    if k == "pour_shake_rms" and "pour_shake_share" in df:
        col = col.where(df["pour_shake_share"].astype(float) >= SHAKE_SHARE_MIN, 0.0)
    return col


def distinct_motion(
    group: pd.DataFrame, references: list[pd.DataFrame]
) -> list[tuple[str, float, float]]:
    """The :data:`NOVEL_MOTION` features in which the episodes of ``group`` stand apart from
    every reference group (the pours, the other failures) of at least
    :data:`NOVEL_REFERENCE_MIN` episodes, as (feature, group median, median of the nearest
    reference): the median differs by at least the feature's floor and :data:`NOVEL_SPREAD` x
    the reference's interquartile range, and the group's own interquartile range is below half
    that difference. Empty when no reference group is large enough."""
    refs = [r for r in references if len(r) >= NOVEL_REFERENCE_MIN]
    if not refs or len(group) == 0:
        return []
    out = []
    for k, floor in NOVEL_MOTION.items():
        if k not in group or any(k not in r for r in refs):
            continue
        g = _motion(group, k).dropna()
        if not len(g):
            continue
        v, own = float(g.median()), float(g.quantile(0.75) - g.quantile(0.25))
        gaps = []
        for r in refs:
            x = _motion(r, k).dropna()
            if not len(x):
                break
            med, iqr = float(x.median()), float(x.quantile(0.75) - x.quantile(0.25))
            gap = abs(v - med)
            if gap < max(floor, NOVEL_SPREAD * iqr) or own >= gap / 2:
                break
            gaps.append((gap, med))
        else:
            out.append((k, v, min(gaps)[1]))
    return out


def _pct(x: float) -> str:
    return f"{100 * max(0.0, float(np.nan_to_num(x))):.0f}%"  # tare noise can go below 0


def explain_pour(label: str, c: dict[str, float], rule: SpeedRule) -> str:
    """One line saying why an original-task episode (or centroid) ``c`` is ``label``."""
    put_back = rubric.tipped_back(c) and not rubric.held_still(c)
    rest = "glass being tipped back upright" if put_back else "glass at rest"
    return (
        f"{label}: original task (fills {c.get('container_x', np.nan):.2f}x the target, "
        f"{_pct(c.get('spill_rim_fraction'))} spilled or on the rim, flow stopped, {rest}); "
        f"{_speed(c, rule)}"
    )


def _speed(c, rule: SpeedRule) -> str:
    t, ref = c.get("time_to_target", np.nan), rule.reference
    base = f"base {ref.time_s:.1f} s from {ref.source}"
    if rule.defined:
        base += f"; fast < {rule.fast_below:.1f} s, slow > {rule.slow_above:.1f} s"
    doses = _num(c, "doses", 0.0)
    dosed = f" in {doses:.0f} doses" if doses >= DOSED_MIN else ""
    paired = ""
    t_paired = _num(c, SPEED_TIME, np.nan)
    if rule.paired and np.isfinite(t_paired):
        paired = f", {t_paired:.1f} s paired with the baseline's pour of this episode"
    return f"target in the container at {t:.1f} s{dosed}{paired} ({base})"


def explain_variant(label: str, c, rule: SpeedRule) -> str:
    """One line saying why an episode ``c`` is the pour variant ``label`` (rule 2f)."""
    end = label.rsplit(", ", 1)[-1]
    what = {
        "keeps pouring": "and keeps pouring to the end",
        "then shakes": f"then shakes the glass ({1000 * _num(c, 'shake_rms', 0.0):.1f} mm RMS at "
        f"{SHAKE_BAND[0]:g}-{SHAKE_BAND[1]:g} Hz over the episode, not while pouring)",
        "not at rest": "then keeps moving the glass",
    }[end]
    return (
        f"{label}: pours the target cleanly (fills {_num(c, 'container_x', np.nan):.2f}x, "
        f"{_pct(c.get('spill_rim_fraction'))} spilled or on the rim; "
        f"{_speed(c, rule)}) {what}; misses the original task: {rubric.shortfall(c)}"
    )


def explain(label: str, c: dict[str, float], pattern: str = "") -> str:
    """One line saying why a centroid ``c`` of episodes that missed the original task got
    ``label`` (a name of rules 2a-2e or 2g), ending with what they missed of the task."""
    dry = not c.get("poured_fraction", 0.0) >= NO_POUR_MAX  # nothing to judge
    missed = "" if dry or any(k not in c for k in rubric.NEEDED) else rubric.shortfall(c)
    tail = f"; misses the original task: {missed}" if missed else ""
    return _explain(label, c, pattern) + tail


def _explain(label: str, c: dict[str, float], pattern: str) -> str:
    head = f"{label}: "
    poured = c.get("poured_fraction", 0.0)
    if label == "mixing":
        return head + (
            f"shakes {1000 * c['pour_shake_rms']:.1f} mm RMS at "
            f"{SHAKE_BAND[0]:g}-{SHAKE_BAND[1]:g} Hz while pouring "
            f"(flow CV {np.nan_to_num(c.get('flow_cv')):.2f}), "
            f"{_pct(c.get('mass_fraction'))} of target, spill {_pct(c.get('spilled_fraction'))}"
        )
    if label == "watering":
        return head + (
            f"turns {np.degrees(c.get('twist', 0.0)):.0f} deg about the vertical while pouring, "
            f"spill "
            f"{_pct(c.get('spilled_fraction'))} spread to "
            f"{np.nan_to_num(c.get('spread_ratio')):.1f}x the container, "
            f"{_pct(c.get('mass_fraction'))} of target"
        )
    if label == "rim cleaning":
        return head + (
            f"{_pct(c.get('rim_fraction'))} of the poured liquid on the rim, "
            f"{_pct(c.get('mass_fraction'))} of target, spill {_pct(c.get('spilled_fraction'))}"
        )
    if label.startswith("novel-"):
        return head + (
            f"a pattern its {c.get('size', 1):.0f} episodes repeat while pouring: {pattern}; "
            f"pours {_pct(poured)}, {_pct(c.get('mass_fraction'))} of target, spill "
            f"{_pct(c.get('spilled_fraction'))}"
        )
    if not poured >= NO_POUR_MAX:
        return head + f"only {_pct(poured)} of the liquid left the glass"
    return head + (
        f"pours {_pct(poured)} of the liquid ({_num(c, 'container_x', np.nan):.2f}x the target "
        f"in the container, {_pct(c.get('spilled_fraction'))} spilled): a failed pour with no "
        "pattern of its own"
    )


#: Units of :data:`NOVEL_MOTION` in explanations.
_MOTION_WORDS = {
    "pour_shake_rms": ("shakes", 1000.0, "mm RMS"),
    "twist": ("turns about the vertical", np.degrees(1.0), "deg"),
    "pour_offset_ratio": ("pours off the container's middle by", 1.0, "half-widths"),
}


def describe_motion(distinct: list[tuple[str, float, float]]) -> str:
    """Words for :func:`distinct_motion`'s result, e.g. "turns about the vertical 29 deg
    (pours and other failures: 2 deg)"."""
    parts = []
    for k, v, med in distinct:
        words, scale, unit = _MOTION_WORDS[k]
        parts.append(f"{words} {scale * v:.1f} {unit} (the others: {scale * med:.1f})")
    return ", ".join(parts)
