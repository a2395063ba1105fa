"""``benchmarks/atlas_steers.py`` (issue 19, item 4) on the fake backend: explore from the
atlas's boundaries against explore from mutations, at the same budget, counted both ways."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from evorew.search.store import RunStore
from tests.scripts import load_script

from .test_units import _atlas_run

pytestmark = pytest.mark.slow
FAKE = ["backend=fake", "eval_episodes=2", "fake.steps=250", "baseline.w_t=1"]  # pours end


def test_the_steered_and_the_plain_search_are_compared_at_the_same_budget(tmp_path, capsys):
    bench = load_script("benchmarks/atlas_steers.py")
    _atlas_run(tmp_path / "atlas", [["a", "b"], ["a", "a"]])
    runs, out = tmp_path / "runs", tmp_path / "out"
    args = ["--atlas", str(tmp_path / "atlas"), "--runs", str(runs), "--out", str(out)]
    args += ["--profile", "smoke", "--population", "3", "--grid", str(runs / "explore_plain")]
    for o in FAKE:
        args += ["--set", o]
    assert bench.main([*args, "--only", "plain"]) == 0
    assert not (runs / "explore_atlas").exists() and not out.exists()  # one run, no analysis
    assert bench.main([*args, "--analyse-only"]) == 2  # nothing to compare the plain run with
    assert "no run of atlas" in capsys.readouterr().err
    assert bench.main(args) == 0
    plain, steered = (RunStore.open(runs / f"explore_{m}").candidates() for m in ("plain", "atlas"))
    assert list(steered["w_t"])[:3] == [1.0, 1.0, 4.0]  # baseline, boundaries
    assert list(steered["w_e"])[1:3] == [0.5, 1.0]
    assert plain["train_env_steps"].sum() == steered["train_env_steps"].sum()
    assert (plain["label"] != "").all() and (steered["label"] != "").all()
    f = json.loads((out / "steered.json").read_text())
    assert [(r["method"], r["ruler"]) for r in f["per_run"]] == [
        ("plain", "own"),
        ("plain", "grid"),
        ("atlas", "own"),
        ("atlas", "grid"),
    ]
    by = {(r["method"], r["ruler"]): r for r in f["per_run"]}
    for ruler in ("own", "grid"):
        a, p = by[("atlas", ruler)], by[("plain", ruler)]
        got, a, p = f["ratio_atlas_over_plain"][ruler], a["distinct_skills"], p["distinct_skills"]
        if p:  # the same env steps: the ratio of skills per env step is that of the skills
            assert got == pytest.approx(a / p)
        else:  # the fake backend's pours are seldom skills
            assert (math.isinf(got) and a) or (math.isnan(got) and not a)
    assert by[("plain", "own")]["labels"] == sorted(set(plain["label"]))  # the run's own labels
    assert "python benchmarks/atlas_steers.py --atlas" in (out / "README.md").read_text()
    capsys.readouterr()
    assert bench.main(args) == 0  # given again: both runs are finished, nothing retrains
    assert capsys.readouterr().out.count("finished") == 2
    with pytest.raises(SystemExit):
        bench.main([*args, "--population", "1"])
    assert bench.main([*args, "--set", "sigma_e=0.1"]) == 2  # another config than the runs'


COMMITTED = Path(__file__).resolve().parents[2] / "paper_repro/results/atlas/steered"


@pytest.mark.skipif(not (COMMITTED / "steered.json").is_file(), reason="no committed result")
def test_the_committed_steered_search_result_follows_from_its_rows():
    """The committed item-4 result: its ratios and skills per env step are what its rows give."""
    import pandas as pd

    f = json.loads((COMMITTED / "steered.json").read_text())
    rows = pd.read_csv(COMMITTED / "steered.csv")
    assert len(rows) == 4 and set(rows["env_steps"]) == {f["budget_env_steps"]}
    for r in rows.itertuples():
        assert r.skills_per_million_env_steps == pytest.approx(
            r.distinct_skills / (r.env_steps / 1e6)
        )
    by = rows.set_index(["method", "ruler"])
    for ruler, ratio in f["ratio_atlas_over_plain"].items():
        a, p = (
            by.loc[("atlas", ruler), "distinct_skills"],
            by.loc[("plain", ruler), "distinct_skills"],
        )
        assert ratio == pytest.approx(a / p)
    steps = f["budget_env_steps"] + f["atlas_env_steps"]
    assert by.loc[("atlas", "grid"), "skills_per_million_env_steps_with_atlas"] == pytest.approx(
        by.loc[("atlas", "grid"), "distinct_skills"] / (steps / 1e6)
    )
