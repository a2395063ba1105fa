"""Names of episodes: the rubric decides "original task", rules over features name the rest.

1. **Original task** (the paper: "policy immediately useful for the original pouring task,
   labelled by the characteristic of execution"): an episode that achieves the rubric of
   :mod:`evorew.behaviour.rubric` (accurate 0.8-1.3 x target, <= 15 % spilled or on the rim,
   flow stopped, glass at rest at the end) is a pour, named "fast pour" / "base pour" /
   "slow pour" by its time to target against the run's speed reference
   (:mod:`evorew.behaviour.speed`). No other episode is ever named a pour.
2. **The rest** ("potential for other tasks" or "no policy") are clustered, and each cluster is
   named by its centroid (the NaN-ignoring median of its episodes' features, plus its size and
   consistency); the first rule that matches names it:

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
   e. otherwise "novel-<n>" for a coherent cluster (at least :data:`NOVEL_MIN_SIZE` episodes
      and consistency >= :data:`NOVEL_CONSISTENCY`), explained by what it missed of the
      original task and its standout features; else "no policy" (the paper: "could not be
      linked to the use for any immediately identifiable tasks").

The thresholds were checked on the scripted skill zoo's development splits (seeds 100/101, in
the zoo's ranges and in ranges widened by half their width on each side; the reported test
splits are other seeds) and on random-action flailing (episodes seeded 7): while pouring,
pours shake <= 0.3 mm RMS, rim pours <= 2 mm and mixing 4.7-27 mm, with 76-100 % of the motion
in the band (flailing: <= 15 mm at <= 14 %); watering turns the glass axis >= 0.34 rad about the
vertical and spills >= 58 % of the poured liquid at >= 1.87 container half-diagonals, while
mixing spills <= 25 % and fresh-every-step random actions <= 19 % (turning the glass by up to
0.58 rad); rim pours put >= 29 % of the poured liquid on the rim band and <= 58 % in the
container, fresh-every-step random actions 69-91 % in the container (the last two measured
before 1d354f8's tilt-rate limit, under which such actions no longer pour; ranges widened by
1.0 included).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from evorew.behaviour import rubric
from evorew.behaviour.cluster import CLUSTER_FEATURES, FILL
from evorew.behaviour.features import SHAKE_BAND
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
#: Clusters with fewer episodes are not named as a whole; each episode is named by the rules
#: applied to its own features (one of them cannot be "novel").
MIN_CLUSTER_SIZE = 3
PER_EPISODE = "per episode"  # family marker of such clusters

ORIGINAL = ("slow pour", "base pour", "fast pour")
OTHER = ("rim cleaning", "mixing", "watering")
NO_POLICY = "no policy"
#: Label of episodes left out because the liquid was still moving at the end (paper, Sec. 2.4).
EXCLUDED = "excluded"
#: Group of the original-task episodes (named by speed, not by cluster).
POUR = "pour"


def label_class(label: str) -> str:
    """The label class ("original", "other" or "none") of a label string."""
    if label in ORIGINAL:
        return "original"
    if label in OTHER or label.startswith("novel-"):
        return "other"
    return "none"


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
    rules 2a-2d, or "" (rule 2e: novel or no policy, decided on the whole cluster)."""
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


def _pct(x: float) -> str:
    return f"{100 * max(0.0, float(np.nan_to_num(x))):.0f}%"  # tare noise can go below 0


def explain_pour(label: str, c: dict[str, float], rule: SpeedRule) -> str:
    """One line saying why an original-task episode (or centroid) ``c`` is ``label``."""
    t, ref = c.get("time_to_target", np.nan), rule.reference
    base = f"base {ref.time_s:.1f} s from {ref.source}"
    if rule.defined:
        base += f"; fast < {rule.fast_below:.1f} s, slow > {rule.slow_above:.1f} s"
    return (
        f"{label}: original task (fills {c.get('container_x', np.nan):.2f}x the target, "
        f"{_pct(c.get('spill_rim_fraction'))} spilled or on the rim, flow stopped, glass at "
        f"rest); target in the container at {t:.1f} s ({base})"
    )


def explain(label: str, c: dict[str, float], standout: str = "") -> str:
    """One line saying why a centroid ``c`` of episodes that missed the original task got
    ``label`` (a name of rules 2a-2e), ending with what they missed of the original task."""
    dry = not c.get("poured_fraction", 0.0) >= NO_POUR_MAX  # nothing to judge
    missed = "" if dry or any(k not in c for k in rubric.MEASURED) else rubric.shortfall(c)
    tail = f"; misses the original task: {missed}" if missed else ""
    return _explain(label, c, standout) + tail


def _explain(label: str, c: dict[str, float], standout: str) -> str:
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
        return head + f"matches no known skill; stands out by {standout}"
    if not poured >= NO_POUR_MAX:
        return head + f"only {_pct(poured)} of the liquid left the glass"
    return head + (
        f"poured {_pct(poured)}, {_pct(c.get('mass_fraction'))} of target, spill "
        f"{_pct(c.get('spilled_fraction'))}; matches no skill and is not coherent"
    )


#: Features :func:`standout` compares: the clustered ones and the rubric's measurements.
STANDOUT_FEATURES = tuple(
    dict.fromkeys(CLUSTER_FEATURES + tuple(k for k in rubric.MEASURED if k != "flow_stopped"))
)


def standout(c: dict[str, float], reference: pd.DataFrame, n: int = 3) -> str:
    """The ``n`` features of :data:`STANDOUT_FEATURES` where ``c`` differs most from the median
    episode of ``reference``, in robust z-scores (difference over the interquartile range), e.g.
    "high twist (0.5 vs 0.0)"."""
    rows = []
    for k in STANDOUT_FEATURES:
        if k not in reference:
            continue
        col = reference[k].astype(float)
        if FILL.get(k) == "duration":
            col = col.fillna(reference["duration"])
        elif k in FILL:
            col = col.fillna(FILL[k])
        med = float(col.median())
        iqr = float(col.quantile(0.75) - col.quantile(0.25)) or float(col.std(ddof=0)) or 1.0
        v = c.get(k, np.nan)
        if np.isfinite(v):
            rows.append((abs(v - med) / iqr, k, v, med))
    rows.sort(reverse=True)
    return ", ".join(
        f"{'high' if v > med else 'low'} {k} ({v:.3g} vs {med:.3g})" for _, k, v, med in rows[:n]
    )
