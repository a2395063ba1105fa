"""paper_repro/compare_explore.py: open-ended search against the grid at one env-step budget:
what it counts (exact, on a hand-built table), and end to end (fake and real backend), resumed."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _module():
    return load_script("paper_repro/compare_explore.py", "paper_repro_compare")


def _table(rows):
    cols = ["candidate", "status", "train_env_steps", "label", "label_class", "init"]
    return pd.DataFrame(rows, columns=cols)


def test_found_counts_labels_and_skills_within_the_budget():
    ce = _module()
    cands = _table(
        [
            ("a", "done", 100, "no policy", "none", ""),
            ("b", "done", 100, "base pour", "original", ""),
            ("c", "failed", 50, "", "", ""),
            ("d", "done", 25, "mixing", "other", "b"),
            ("e", "done", 25, "base pour", "original", "b"),
            ("f", "pending", 0, "", "", ""),
            ("g", "done", 100, "watering", "other", ""),  # past the budget of 300
        ]
    )
    first, s = ce.found(cands, budget=300)
    assert first.to_dict("records") == [
        dict(label="no policy", label_class="none", skill=False, env_steps=100, candidate="a",
             policies_trained=1),
        dict(label="base pour", label_class="original", skill=True, env_steps=200,
             candidate="b", policies_trained=2),
        dict(label="mixing", label_class="other", skill=True, env_steps=275, candidate="d",
             policies_trained=4),
    ]  # fmt: skip
    assert s["policies"] == 5 and s["failed"] == 1 and s["inherited"] == 2
    assert s["beyond_budget"] == 1 and s["env_steps"] == 300
    assert s["labels"] == ["base pour", "mixing", "no policy"] and s["distinct_labels"] == 3
    assert s["skills"] == ["base pour", "mixing"] and s["distinct_skills"] == 2
    assert s["skills_per_million_env_steps"] == pytest.approx(2 / 300e-6)
    assert s["no_policy_share"] == pytest.approx(1 / 4)


def test_budget_is_the_grids_and_explore_must_inherit():
    ce = _module()
    from evorew.config import ConfigError

    base = ce.paper_run.build_config("paper", [])
    per_policy = base.ppo.num_updates * base.ppo.batch_size  # whole updates
    assert ce.budget_steps(base) == 25 * per_policy <= 25 * base.ppo.total_env_steps
    plans = ce.method_configs(base, 1, 5)
    grid, explore = plans["grid"], plans["explore"]
    assert grid.seeds == (1,) and grid.budget.max_env_steps == 0
    assert explore.seed == 1 and explore.population == 5 and explore.selection == "novelty"
    assert explore.budget.max_env_steps == ce.budget_steps(base)
    assert explore.task == grid.task and explore.ppo == grid.ppo  # the same task and learner
    with pytest.raises(ConfigError, match="inherit_prob"):
        ce.method_configs(ce.paper_run.build_config("paper", ["inherit_prob=0"]), 0, 5)
    assert ce.finished("complete") and ce.finished("env-step budget of 9 reached")
    assert not ce.finished("wall-time budget of 5 s reached")


def _args(tmp_path, *extra):
    return [
        "--profile", "smoke", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
        "--explore-population", "2", *extra,
    ]  # fmt: skip


@pytest.mark.slow
def test_fake_backend_end_to_end_resumes_and_keeps_its_work(tmp_path, capsys):
    ce = _module()
    # 2 updates of the smoke profile's 8 x 64: the 1024 env steps the fake backend reports
    fake = ["--set", "backend=fake", "--set", "fake.steps=24", "--set", "ppo.total_env_steps=1024"]
    assert ce.main(_args(tmp_path, "--seeds", "0", "1", *fake)) == 0
    out = tmp_path / "out"
    table = pd.read_csv(out / "explore_vs_grid.csv")
    assert sorted(zip(table["method"], table["seed"], strict=True)) == [
        ("explore", 0), ("explore", 1), ("grid", 0), ("grid", 1)
    ]  # fmt: skip
    budget = 4 * 1024  # the smoke grid's 4 configurations
    assert (table["env_steps"] <= budget).all()
    result = json.loads((out / "explore_vs_grid.json").read_text())
    assert result["budget_env_steps"] == budget and result["aim_ratio"] == 1.5
    assert result["statement"] in (out / "README.md").read_text()
    assert (out / "skills_vs_env_steps.png").stat().st_size > 1000
    first = pd.read_csv(out / "first_found.csv")
    assert set(first["method"]) == {"grid", "explore"} and (first["env_steps"] <= budget).all()
    grid = pd.read_parquet(tmp_path / "runs" / "grid_s0" / "candidates.parquet")
    stamp = (tmp_path / "runs" / "grid_s0" / "candidates.parquet").stat().st_mtime_ns
    assert len(grid) == 4 and (grid["status"] == "done").all()
    capsys.readouterr()

    # the same command again: every run is complete, nothing is retrained
    assert ce.main(_args(tmp_path, "--seeds", "0", "1", *fake)) == 0
    assert capsys.readouterr().out.count("  complete") == 4
    assert (tmp_path / "runs" / "grid_s0" / "candidates.parquet").stat().st_mtime_ns == stamp
    again = json.loads((out / "explore_vs_grid.json").read_text())
    assert again["per_run"] == result["per_run"]
    assert len(again["slices"]) == 2 and again["slices"][1]["stop"] == "complete"

    # another config on the same runs is refused, naming the key
    assert ce.main(_args(tmp_path, "--seeds", "0", *fake, "--set", "eval_episodes=3")) == 2
    assert "eval_episodes" in capsys.readouterr().err


@pytest.mark.slow
def test_real_backend_end_to_end_at_a_tiny_budget(tmp_path, capsys):
    """One PPO update per policy, one evaluation episode: the grid and explore on the smoke
    profile's task, labelled, compared."""
    ce = _module()
    tiny = ["--set", "ppo.total_env_steps=512", "--set", "eval_episodes=1"]
    assert ce.main(_args(tmp_path, "--seeds", "0", *tiny)) == 0
    out = tmp_path / "out"
    table = pd.read_csv(out / "explore_vs_grid.csv").set_index("method")
    assert table.loc["grid", "policies"] == 4 and table.loc["grid", "env_steps"] == 2048
    assert table.loc["explore", "env_steps"] <= 2048 and table.loc["explore", "inherited"] >= 1
    for method in ("grid", "explore"):
        cands = pd.read_parquet(tmp_path / "runs" / f"{method}_s0" / "candidates.parquet")
        done = cands[cands["status"] == "done"]
        assert (done["label"] != "").all()  # labelled like any run
        labels = set(done["label"])
        assert table.loc[method, "distinct_labels"] == len(labels)
    result = json.loads((out / "explore_vs_grid.json").read_text())
    ratio = result["ratio_explore_over_grid"]
    assert result["reaches_aim"] == (ratio == ratio and not math.isnan(ratio) and ratio >= 1.5)
    assert "the aim" in result["statement"] or "Neither method" in result["statement"]


@pytest.mark.slow
def test_grid_from_a_finished_grid_run_trains_only_explore(tmp_path, capsys):
    ce = _module()
    # 2 updates of the smoke profile's 8 x 64: the 1024 env steps the fake backend reports
    fake = ["--set", "backend=fake", "--set", "fake.steps=24", "--set", "ppo.total_env_steps=1024"]
    paper = tmp_path / "paper"
    grid = ["--profile", "smoke", "--out", str(paper), "--set", "seeds=[0, 1]", *fake]
    assert ce.paper_run.main([*grid, "--set", "budget.max_trainings=5"]) == 0
    capsys.readouterr()
    args = _args(tmp_path, "--seeds", "0", "1", "--grid-from", str(paper), *fake)
    assert ce.main(args) == 2  # seed 1's policies are not all trained yet
    assert "finish it first" in capsys.readouterr().err
    assert ce.paper_run.main(["--out", str(paper), "--set", "budget.max_trainings=0"]) == 0
    assert ce.main(args) == 0
    assert not (tmp_path / "runs" / "grid_s0").exists()  # taken from the run, not trained
    assert (tmp_path / "runs" / "explore_s1" / "candidates.parquet").is_file()
    table = pd.read_csv(tmp_path / "out" / "explore_vs_grid.csv").set_index(["method", "seed"])
    cands = pd.read_parquet(paper / "candidates.parquet")
    for s in (0, 1):
        mine = cands[cands["seed"] == s]
        assert table.loc[("grid", s), "policies"] == len(mine) == 4
        assert table.loc[("grid", s), "distinct_labels"] == mine["label"].nunique()
    other = _args(tmp_path, "--seeds", "0", "--grid-from", str(paper), *fake[:2])
    assert ce.main([*other, "--set", "eval_episodes=3"]) == 2
    assert "eval_episodes" in capsys.readouterr().err
