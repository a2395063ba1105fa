"""Seeds against weights and the paper's findings, exact on hand-built candidates tables, and
where a run's time went."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from evorew.record import paper, timing


def _table(rows: list[tuple]) -> pd.DataFrame:
    """(w_t, w_e, seed, label, class, time to target) rows as a done candidates table."""
    df = pd.DataFrame(rows, columns=["w_t", "w_e", "seed", "label", "label_class", "ttt"])
    return df.assign(
        candidate=[f"c{i}" for i in range(len(df))],
        status="done",
        time_to_target_mean=df["ttt"],
    ).drop(columns="ttt")


#: Two configurations x 3 seeds and one x 2: (1, 0) agrees, (4, 0) splits 2 / 1, (7, 1) ties.
ROWS = [
    (1.0, 0.0, 0, "fast pour", "original", 2.0),
    (1.0, 0.0, 1, "fast pour", "original", 2.2),
    (1.0, 0.0, 2, "fast pour", "original", 2.4),
    (4.0, 0.0, 0, "base pour", "original", 4.0),
    (4.0, 0.0, 1, "mixing", "other", math.nan),
    (4.0, 0.0, 2, "base pour", "original", 4.4),
    (7.0, 1.0, 0, "no policy", "none", math.nan),
    (7.0, 1.0, 1, "slow pour", "original", 8.0),
]


def test_configurations_majority_agreement_and_ties():
    conf = paper.configurations(_table(ROWS)).set_index(["w_t", "w_e"])
    assert list(conf["seeds"]) == [3, 3, 2]
    assert conf.loc[(1.0, 0.0), "label"] == "fast pour" and conf.loc[(1.0, 0.0), "all_agree"]
    mid = conf.loc[(4.0, 0.0)]
    assert (mid["label"], mid["label_votes"], mid["agreement"]) == ("base pour", 2, 2 / 3)
    assert mid["labels"] == "base pour; mixing; base pour" and not mid["all_agree"]
    # a tie of classes goes to the original task (as a policy's tie of episodes does)
    tie = conf.loc[(7.0, 1.0)]
    assert (tie["label"], tie["label_class"], tie["class_agreement"]) == (
        "slow pour",
        "original",
        0.5,
    )


def test_seeds_against_weights_counts_and_shares():
    s = paper.seeds_against_weights(_table(ROWS))
    assert s["configurations"] == 3 and s["seeds_per_configuration"] == [2, 3]
    assert s["class_counts_by_configuration"] == {"original": 3, "other": 0, "none": 0}
    assert s["class_counts_by_policy"] == {"original": 6, "other": 1, "none": 1}
    assert s["share_configurations_all_agree"] == pytest.approx(1 / 3)
    assert s["share_configurations_class_agree"] == pytest.approx(1 / 3)
    assert s["mean_label_agreement"] == pytest.approx((1 + 2 / 3 + 1 / 2) / 3)
    md = "\n".join(paper.seeds_markdown(s))
    assert "| original | 3 | 6 | 16 |" in md and "Seeds agree on the label in 33 %" in md
    assert "| 4 | 0 | base pour | original | 2/3 | base pour; mixing; base pour |" in md
    one = paper.seeds_against_weights(_table(ROWS[:1] + ROWS[3:4]))
    assert one["configurations_with_several_seeds"] == 0
    assert "cannot say whether a label comes from the weights" in "\n".join(
        paper.seeds_markdown(one)
    )


def test_paper_findings_exact():
    df = _table(ROWS)
    effort = {"c0": 3.0, "c1": 2.0, "c2": 1.0, "c3": 0.5, "c6": 0.1, "c7": 0.2}
    f = paper.paper_findings(df, effort)
    assert f["class_counts"]["by_configuration"] == {"original": 3, "other": 0, "none": 0}
    fast, slow = f["pour_times"]["fast"], f["pour_times"]["slow"]
    assert (fast["policies"], fast["median_s"], fast["paper_s"]) == (3, 2.2, 5.5)
    assert (slow["policies"], slow["median_s"]) == (1, 8.0)
    assert f["other_skills"]["mixing"] == {
        "appears": True,
        "policies": [{"candidate": "c4", "w_t": 4.0, "w_e": 0.0, "seed": 1}],
    }
    assert not f["other_skills"]["watering"]["appears"]
    r = f["spearman_w_t_time_to_target"]  # original policies: times rise with w_t
    assert r["policies"] == 6 and r["pooled"] == pytest.approx(
        pd.Series([1, 1, 1, 4, 4, 7.0]).corr(pd.Series([2, 2.2, 2.4, 4, 4.4, 8]), "spearman")
    )
    # two original policies per seed: too few for a rank correlation
    assert [v["policies"] for v in r["per_seed"].values()] == [2, 2, 2]
    assert all(math.isnan(v["rho"]) for v in r["per_seed"].values())
    e = f["spearman_w_e_effort"]
    assert e["policies"] == 6  # c4 and c5 have no effort
    assert e["pooled"] == pytest.approx(
        pd.Series([0, 0, 0, 0, 1, 1.0]).corr(pd.Series([3, 2, 1, 0.5, 0.1, 0.2]), "spearman")
    )
    md = "\n".join(paper.findings_markdown(f))
    assert "| fast pour: median time to target | 2.20 s (3 policies) | ~5.5 s |" in md
    assert "| mixing | w_t 4 / w_e 0 (seed 1) | appears |" in md
    assert "| watering | does not appear | appears |" in md
    assert math.isnan(paper.paper_findings(df)["spearman_w_e_effort"]["pooled"])


def test_spearman_needs_three_varied_pairs():
    assert math.isnan(paper.spearman([1, 2], [3, 4]))
    assert math.isnan(paper.spearman([1, 1, 1], [3, 4, 5]))
    assert paper.spearman([1, 2, 3, np.nan], [3, 2, 1, 0]) == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="mean_effort"):
        paper.policy_effort(pd.DataFrame({"candidate": ["a"]}))


def _curve(updates: int, wall_end: float, rollout: float, physics: float, learn: float):
    u = np.arange(updates)
    return pd.DataFrame(
        {
            "update": u,
            "wall_s": np.linspace(wall_end / updates, wall_end, updates),
            "rollout_s": rollout,
            "physics_s": physics,
            "learn_s": learn,
        }
    )


def test_time_breakdown_counts_each_chunk_once():
    # chunk A: c0, c1 (lockstep: identical curves), 4 updates of 3 s rollout (2 s physics) +
    # 1 s learning = 16 s, the chunk's training 20 s (10 s each): 4 s of setup;
    # chunk B: c2 alone, curve without the split (an old run); c3 failed without a curve
    cands = pd.DataFrame(
        {
            "candidate": ["c0", "c1", "c2", "c3", "c4"],
            "status": ["done", "done", "done", "failed", "pending"],
            "train_seconds": [10.0, 10.0, 7.0, 1.0, np.nan],
            "eval_seconds": [2.0, 2.0, 1.0, np.nan, np.nan],
        }
    )
    a = _curve(4, 16.0, 3.0, 2.0, 1.0)
    metrics = {"c0": a, "c1": a.copy(), "c2": a.drop(columns=["physics_s"]), "c3": pd.DataFrame()}
    split = timing.split_training(cands, metrics)
    assert split.loc["c0"].tolist() == [4.0, 2.0, 2.0, 2.0]  # the chunk's 8, 4, 4, 4 halved
    assert split.loc[["c2", "c3"]].isna().all().all() and "c4" not in split.index
    phases = timing.time_breakdown(cands.join(split, on="candidate"))
    assert phases == {
        "physics": 8.0,
        "policy inference": 4.0,
        "learner": 4.0,
        "training setup": 4.0,
        "training (not split)": 8.0,
        "evaluation": 5.0,
    }
    plain = timing.time_breakdown(cands)
    assert plain["training (not split)"] == 28.0 and plain["physics"] == 0.0
    rows = timing.breakdown_rows(phases, {"report": 3.0})
    assert rows["seconds"].sum() == 36.0 and rows["share %"].sum() == pytest.approx(100)
    assert list(rows["phase"])[-1] == "report"
