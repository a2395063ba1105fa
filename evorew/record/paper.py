"""The paper's findings measured on a labelled candidates table: seeds against weights, and the
numbers the paper reports (class counts, fast vs slow pour, the other skills and where they
appear, rank correlations of the weights with what they weigh).

Every function reads a candidates table (``RUN/candidates.parquet`` or an export's
``candidates.csv``: columns ``candidate``, ``w_t``, ``w_e``, ``seed``, ``status``, ``label``,
``label_class``, ``time_to_target_mean``) and, for the effort, one mean effort per policy; the
report (:mod:`evorew.record.report`) and ``paper_repro/export.py`` both print from these, so
the report, findings.json and ``tests/test_paper_repro.py`` cannot disagree.

A *configuration* is one (w_t, w_e) pair of the grid; its seeds are the policies trained under
it. Its class is the majority class of its seeds (ties: original, other, none, as a policy's
class is the majority of its episodes), its label the majority label among the seeds of that
class (ties: alphabetical).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from evorew.behaviour.model import CLASS_ORDER
from evorew.behaviour.naming import OTHER

#: The paper's label counts out of 25 trained configurations.
PAPER_COUNTS = {"original": 16, "other": 4, "none": 5}
#: The paper's times to reach the target mass, seconds (fast and slow pouring).
PAPER_TIME_TO_TARGET = {"fast": 5.5, "slow": 7.5}
#: Weights are rounded to this many decimals to group policies into configurations.
_DECIMALS = 6


def done_policies(cands: pd.DataFrame) -> pd.DataFrame:
    """The finished, labelled policies of a candidates table (label and class as strings; a
    missing class reads as ``none``)."""
    done = cands[cands["status"] == "done"].copy()
    done["label"] = done["label"].fillna("").astype(str)
    done["label_class"] = done["label_class"].fillna("none").astype(str).replace("", "none")
    return done


def _majority(classes: pd.Series, labels: pd.Series) -> tuple[str, str]:
    """(majority class, majority label within it) with the module's tie rules."""
    per = classes.value_counts()
    rank = {k: i for i, k in enumerate(CLASS_ORDER)}
    cls = sorted(per.index, key=lambda k: (-per[k], rank.get(k, len(rank)), k))[0]
    counts = labels[classes == cls].value_counts()
    return cls, sorted(counts.index, key=lambda s: (-counts[s], s))[0]


def configurations(cands: pd.DataFrame) -> pd.DataFrame:
    """One row per (w_t, w_e) configuration of the done policies, sorted by w_t then w_e:
    ``seeds`` (how many policies), ``labels`` ("; "-joined, in seed order), ``label`` and
    ``label_class`` (the majority, see the module docstring), ``label_votes`` (seeds with that
    label), ``agreement`` (label_votes / seeds), ``class_agreement`` (share of seeds in the
    majority class), ``all_agree`` (every seed has the same label)."""
    done = done_policies(cands)
    done = done.assign(
        _t=done["w_t"].astype(float).round(_DECIMALS), _e=done["w_e"].astype(float).round(_DECIMALS)
    )
    rows = []
    for (wt, we), g in done.sort_values(["_t", "_e", "seed"]).groupby(["_t", "_e"], sort=True):
        cls, lab = _majority(g["label_class"], g["label"])
        votes = int((g["label"] == lab).sum())
        rows.append(
            {
                "w_t": float(wt),
                "w_e": float(we),
                "seeds": len(g),
                "labels": "; ".join(g["label"]),
                "label": lab,
                "label_class": cls,
                "label_votes": votes,
                "agreement": votes / len(g),
                "class_agreement": float((g["label_class"] == cls).mean()),
                "all_agree": bool(g["label"].nunique() == 1),
            }
        )
    cols = ["w_t", "w_e", "seeds", "labels", "label", "label_class", "label_votes"]
    return pd.DataFrame(rows, columns=cols + ["agreement", "class_agreement", "all_agree"])


def _counts(classes: pd.Series) -> dict[str, int]:
    return {k: int((classes == k).sum()) for k in PAPER_COUNTS}


def seeds_against_weights(cands: pd.DataFrame) -> dict:
    """How much of the diversity the weights cause rather than the seed: the class counts by
    configuration (majority of its seeds: the paper's 16 / 4 / 5) and by policy, the share of
    configurations whose seeds all carry the same label (and the same class), the mean label
    agreement, and every configuration's majority label and votes. With one seed per
    configuration every configuration agrees with itself; the shares then say nothing and
    ``seeds_per_configuration`` shows it."""
    conf = configurations(cands)
    done = done_policies(cands)
    multi = conf[conf["seeds"] > 1]
    return {
        "configurations": int(len(conf)),
        "seeds_per_configuration": sorted({int(s) for s in conf["seeds"]}),
        "class_counts_by_configuration": _counts(conf["label_class"]),
        "class_counts_by_policy": _counts(done["label_class"]),
        "share_configurations_all_agree": float(conf["all_agree"].mean())
        if len(conf)
        else math.nan,
        "share_configurations_class_agree": (
            float((conf["class_agreement"] == 1).mean()) if len(conf) else math.nan
        ),
        "configurations_with_several_seeds": int(len(multi)),
        "mean_label_agreement": float(conf["agreement"].mean()) if len(conf) else math.nan,
        "by_configuration": [
            {
                "w_t": r.w_t,
                "w_e": r.w_e,
                "seeds": int(r.seeds),
                "label": r.label,
                "label_class": r.label_class,
                "votes": int(r.label_votes),
                "agreement": float(r.agreement),
                "labels": r.labels.split("; "),
            }
            for r in conf.itertuples()
        ],
    }


def spearman(x: pd.Series, y: pd.Series) -> float:
    """Spearman rank correlation of the finite pairs; NaN with fewer than 3 pairs or a
    constant side."""
    x, y = pd.Series(x, dtype=float).reset_index(drop=True), pd.Series(y, dtype=float)
    y = y.reset_index(drop=True)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or x[ok].nunique() < 2 or y[ok].nunique() < 2:
        return math.nan
    return float(x[ok].rank().corr(y[ok].rank()))


def _by_seed(df: pd.DataFrame, xcol: str, ycol: str) -> dict:
    """Spearman(xcol, ycol) per seed and pooled over the policies of ``df``, with their counts."""
    ok = np.isfinite(df[ycol].astype(float))
    per = {
        str(int(s)): {"rho": spearman(g[xcol], g[ycol]), "policies": int(ok[g.index].sum())}
        for s, g in df.groupby("seed", sort=True)
    }
    return {"pooled": spearman(df[xcol], df[ycol]), "policies": int(ok.sum()), "per_seed": per}


def policy_effort(episodes: pd.DataFrame) -> pd.Series:
    """candidate -> the mean over its evaluation episodes of ``mean_effort`` (the episode's mean
    effort term E, :mod:`evorew.behaviour.features`)."""
    if "mean_effort" not in episodes:
        raise ValueError(f"episodes need a 'mean_effort' column; got {list(episodes.columns)}")
    return episodes.groupby("candidate")["mean_effort"].mean()


def _where(df: pd.DataFrame) -> list[dict]:
    return [
        {"candidate": r.candidate, "w_t": float(r.w_t), "w_e": float(r.w_e), "seed": int(r.seed)}
        for r in df.itertuples()
    ]


def paper_findings(cands: pd.DataFrame, effort: Mapping[str, float] | None = None) -> dict:
    """The numbers the paper reports, measured on ``cands`` (``effort``: candidate -> mean
    effort, e.g. :func:`policy_effort`; without it the effort correlation is NaN):

    * ``class_counts``: by policy and by configuration, with the paper's 16 / 4 / 5;
    * ``pour_times``: fast and slow pours (original-task policies labelled ``fast pour...`` /
      ``slow pour...``): how many, their median and mean time to target, the paper's;
    * ``other_skills``: for each of rim cleaning, mixing and watering, whether it appears and
      the policies (candidate, weights, seed) that hold it;
    * ``spearman_w_t_time_to_target``: over original-task policies, per seed and pooled;
    * ``spearman_w_e_effort``: over done policies with an effort, per seed and pooled.
    """
    done = done_policies(cands)
    conf = configurations(cands)
    original = done[done["label_class"] == "original"]
    times = {}
    for kind, paper in PAPER_TIME_TO_TARGET.items():
        m = original[original["label"].str.startswith(kind)]
        t = m["time_to_target_mean"].astype(float)
        t = t[np.isfinite(t)]
        times[kind] = {
            "policies": int(len(m)),
            "median_s": float(t.median()) if len(t) else math.nan,
            "mean_s": float(t.mean()) if len(t) else math.nan,
            "paper_s": paper,
        }
    other = {}
    for skill in OTHER:
        held = done[done["label"].str.startswith(skill)]
        other[skill] = {"appears": bool(len(held)), "policies": _where(held)}
    effort = {} if effort is None else dict(effort)
    eff = done.assign(effort=[float(effort.get(c, math.nan)) for c in done["candidate"]])
    return {
        "class_counts": {
            "by_policy": _counts(done["label_class"]),
            "by_configuration": _counts(conf["label_class"]),
            "paper": PAPER_COUNTS,
        },
        "pour_times": times,
        "other_skills": other,
        "spearman_w_t_time_to_target": _by_seed(original, "w_t", "time_to_target_mean"),
        "spearman_w_e_effort": _by_seed(eff, "w_e", "effort"),
    }


def _num(x: float, unit: str = "") -> str:
    return f"{x:.2f}{unit}" if isinstance(x, (int, float)) and math.isfinite(x) else "n/a"


def _rho(r: dict) -> str:
    seeds = ", ".join(f"seed {s}: {_num(v['rho'])}" for s, v in r["per_seed"].items())
    return f"{_num(r['pooled'])} pooled over {r['policies']} policies ({seeds or 'no seed'})"


def seeds_markdown(s: dict) -> list[str]:
    """The report's section on seeds against weights (from :func:`seeds_against_weights`)."""
    bc, bp = s["class_counts_by_configuration"], s["class_counts_by_policy"]
    n_seeds = s["seeds_per_configuration"]
    md = [
        "## Seeds against weights",
        "",
        f"{s['configurations']} configurations (w_t, w_e), {'/'.join(map(str, n_seeds))} "
        "seed(s) each. A configuration's class is the majority class of its seeds, its label "
        "the majority label within that class.",
        "",
        "| class | configurations | policies | paper (configurations of 25) |",
        "|---|---|---|---|",
        *(f"| {k} | {bc[k]} | {bp[k]} | {PAPER_COUNTS[k]} |" for k in PAPER_COUNTS),
        "",
    ]
    if s["configurations_with_several_seeds"]:
        md.append(
            f"Seeds agree on the label in {100 * s['share_configurations_all_agree']:.0f} % of "
            f"the configurations (on the class in {100 * s['share_configurations_class_agree']:.0f}"
            f" %); mean agreement with the majority label {_num(s['mean_label_agreement'])}. "
            "This is the share of the diversity that the weights, not the seed, decide."
        )
    else:
        md.append(
            "One seed per configuration: the seeds cannot disagree, so this run cannot say "
            "whether a label comes from the weights or from the seed."
        )
    md += [
        "",
        "| w_t | w_e | majority label | class | votes | seeds' labels |",
        "|---|---|---|---|---|---|",
    ]
    md += [
        f"| {c['w_t']:g} | {c['w_e']:g} | {c['label']} | {c['label_class']} | "
        f"{c['votes']}/{c['seeds']} | {'; '.join(c['labels'])} |"
        for c in s["by_configuration"]
    ]
    return md + [""]


def findings_markdown(f: dict) -> list[str]:
    """The report's section of the findings next to the paper's (from :func:`paper_findings`)."""
    cc = f["class_counts"]
    md = [
        "## Findings next to the paper's",
        "",
        "| finding | this run | the paper |",
        "|---|---|---|",
        "| classes by configuration (original / other / none) | "
        + " / ".join(str(cc["by_configuration"][k]) for k in PAPER_COUNTS)
        + " | "
        + " / ".join(str(v) for v in PAPER_COUNTS.values())
        + " |",
        "| classes by policy (original / other / none) | "
        + " / ".join(str(cc["by_policy"][k]) for k in PAPER_COUNTS)
        + " | (one per configuration) |",
    ]
    for kind, t in f["pour_times"].items():
        md.append(
            f"| {kind} pour: median time to target | {_num(t['median_s'], ' s')} "
            f"({t['policies']} policies) | ~{t['paper_s']:g} s |"
        )
    for skill, o in f["other_skills"].items():
        where = (
            ", ".join(
                f"w_t {p['w_t']:g} / w_e {p['w_e']:g} (seed {p['seed']})" for p in o["policies"]
            )
            if o["appears"]
            else "does not appear"
        )
        md.append(f"| {skill} | {where} | appears |")
    md.append(
        f"| Spearman(w_t, time to target), original task | {_rho(f['spearman_w_t_time_to_target'])}"
        " | slower pours for larger w_t |"
    )
    md.append(
        f"| Spearman(w_e, effort) | {_rho(f['spearman_w_e_effort'])} | less effort for larger w_e |"
    )
    return md + [""]
