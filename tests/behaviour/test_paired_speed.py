"""``benchmarks/paired_speed.py``: each policy's time to target against the baseline's on the
same episode, so that the liquid drawn for an episode does not pass for a policy's speed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]


def _episodes() -> pd.DataFrame:
    """Three episodes whose liquids take 1, 2 and 4 s at the baseline's pace; a policy twice as
    fast on each (one of its episodes underfills), and one as fast as the baseline's median."""
    base = [1.0, 2.0, 4.0]
    rows = []
    for cand, times, is_base in (
        ("base", base, True),
        ("fast", [0.5, 1.0, np.nan], False),
        ("median", [2.0, 2.0, 2.0], False),
    ):
        for i, t in enumerate(times):
            rows.append(
                {
                    "candidate": cand,
                    "seed": 12345,
                    "episode": i,
                    "time_to_target": t,
                    "original_task": bool(np.isfinite(t)),
                    "still_pouring": False,
                    "baseline_config": is_base,
                }
            )
    return pd.DataFrame(rows)


def test_a_policy_is_timed_against_the_baseline_on_the_same_episode():
    ps = load_script("benchmarks/paired_speed.py")
    df = ps.paired(_episodes()).set_index("candidate")
    assert df.loc["base", "ratio"] == 1.0 and df.loc["base", "pairs"] == 3
    # twice as fast on every liquid it poured, though its median time equals the base's fastest
    assert df.loc["fast", "ratio"] == pytest.approx(0.5) and df.loc["fast", "pairs"] == 2
    # the baseline's median time in every episode: slower on the quick liquid, faster on the slow
    assert df.loc["median", "ratio"] == pytest.approx(1.0)
    assert df.loc["median", "ratio_lo"] < 1.0 < df.loc["median", "ratio_hi"]


def test_a_table_without_a_baseline_pour_is_an_error(tmp_path, capsys):
    ps = load_script("benchmarks/paired_speed.py")
    e = _episodes()
    e["baseline_config"] = False
    with pytest.raises(ValueError, match="no episode of the baseline configuration"):
        ps.paired(e)
    with pytest.raises(ValueError, match=r"lacks \['seed'\]"):
        ps.paired(_episodes().drop(columns="seed"))
    with pytest.raises(SystemExit, match="no episodes.csv and candidates.csv"):
        ps.main([str(tmp_path)])


def test_it_reads_the_committed_quick_result(capsys):
    ps = load_script("benchmarks/paired_speed.py")
    assert ps.main([str(ROOT / "paper_repro/results/quick")]) == 0
    out = capsys.readouterr().out
    assert "Spearman(w_t, paired ratio)" in out and "w_t     3.16 s: 5 policies" in out
