"""The search loop end to end on the fake backend: grid, explore, failures, budgets, resume."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from evorew.config import from_dict
from evorew.search.config import BudgetConfig, SearchConfig
from evorew.search.loop import resume, run_explore, run_grid
from evorew.search.novelty import task_score
from evorew.search.store import RunStore

from ._helpers import comparable, fast_config


def test_grid_trains_every_configuration_per_seed(tmp_path, small_grid):
    store = run_grid(small_grid, tmp_path / "run")
    df = store.candidates()
    assert len(df) == 18 and (df["status"] == "done").all()
    grid = store.meta["grid"]
    s = np.log(10) / 2  # the default log scale: 10 s * exp(z sigma_t), z = -1, 0, 1
    assert grid["w_t"] == [float(f"{10 * np.exp(-s):.12g}"), 10.0, float(f"{10 * np.exp(s):.12g}")]
    assert grid["w_e"] == [0.25, 0.5, 0.75]
    for _, r in df.iterrows():
        assert r["candidate"] == f"grid_t{r['grid_i']}_e{r['grid_j']}_s{[0, 1].index(r['seed'])}"
        assert (r["w_t"], r["w_e"], r["w_a"]) == (
            grid["w_t"][r["grid_i"]],
            grid["w_e"][r["grid_j"]],
            10.0,
        )
        d = store.candidate_dir(r["candidate"])
        assert (d / "checkpoint.npz").is_file() and (d / "metrics.parquet").is_file()
        assert len(store.load_episodes(r["candidate"])) == 2
    assert np.isfinite(df["poured_mean"]).all() and np.isfinite(df["novelty"]).all()
    assert from_dict(SearchConfig, RunStore.open(tmp_path / "run").meta["config"]) == small_grid
    assert store.meta["last_stop"] == "complete"


def test_failed_candidates_are_recorded_and_the_run_goes_on(tmp_path, small_grid):
    cfg = dataclasses.replace(
        small_grid,
        fake=dataclasses.replace(
            small_grid.fake, fail=("grid_t0_e1_s0",), diverge=("grid_t2_e2_s1",)
        ),
    )
    df = run_grid(cfg, tmp_path / "run").candidates().set_index("candidate")
    assert df.loc["grid_t0_e1_s0", "status"] == "failed"
    assert "fake training failure" in df.loc["grid_t0_e1_s0", "reason"]
    assert df.loc["grid_t2_e2_s1", "status"] == "failed"
    assert "diverged" in df.loc["grid_t2_e2_s1", "reason"]
    assert (df["status"] == "done").sum() == 16  # its chunk-mates were retrained alone


def test_budget_stops_cleanly_and_resume_finishes_the_same_table(tmp_path, small_grid):
    full = run_grid(small_grid, tmp_path / "full").candidates()
    cut = dataclasses.replace(small_grid, budget=BudgetConfig(max_trainings=6))
    store = run_grid(cut, tmp_path / "cut")
    df = store.candidates()
    assert (df["status"] == "done").sum() == 6 and (df["status"] == "pending").sum() == 12
    assert "training budget of 6" in store.meta["last_stop"]
    steps = dataclasses.replace(small_grid, budget=BudgetConfig(max_env_steps=2 * 1024))
    assert (run_grid(steps, tmp_path / "steps").candidates()["status"] == "done").sum() == 4
    wall = dataclasses.replace(small_grid, budget=BudgetConfig(max_wall_s=1e-9))
    store = run_grid(wall, tmp_path / "wall")
    assert "wall-time budget" in store.meta["last_stop"]
    assert (store.candidates()["status"] == "pending").all()
    resumed = resume(tmp_path / "cut", budget=BudgetConfig()).candidates()
    pd.testing.assert_frame_equal(comparable(resumed), comparable(full))


def test_explore_is_deterministic_inherits_and_respects_generations(tmp_path):
    cfg = fast_config("population=4", "budget.max_generations=3", "inherit_prob=0.5", "seed=3")
    a = run_explore(cfg, tmp_path / "a").candidates()
    b = run_explore(cfg, tmp_path / "b").candidates()
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    assert len(a) == 12 and list(a["generation"]) == [0] * 4 + [1] * 4 + [2] * 4
    g0 = a[a["generation"] == 0]
    assert (g0.iloc[0]["w_t"], g0.iloc[0]["w_e"]) == (10.0, 0.5) and (g0["parent"] == "").all()
    rows = a.set_index("candidate")
    later = a[a["generation"] > 0]
    assert (later["parent"] != "").all()
    for _, r in later.iterrows():
        assert rows.loc[r["parent"], "generation"] < r["generation"]
        assert rows.loc[r["parent"], "status"] == "done"
    inherited = later[later["init"] != ""]
    assert 0 < len(inherited) < len(later)  # a mix of fine-tuned and from-scratch children
    assert (inherited["train_env_steps"] == 256).all()  # finetune_fraction 0.25 of 1024
    assert (later.loc[later["init"] == "", "train_env_steps"] == 1024).all()
    assert a["archived"].any() and np.isinf(a.loc[0, "novelty"])  # first one founds the archive
    c = run_explore(dataclasses.replace(cfg, seed=4), tmp_path / "c").candidates()
    assert not np.allclose(c["w_t"], a["w_t"])  # the master seed matters


def test_elitist_selection_picks_the_best_of_earlier_generations(tmp_path):
    cfg = fast_config(
        "population=4", "budget.max_generations=2", "selection=elitist", "inherit_prob=0"
    )
    df = run_explore(cfg, tmp_path / "run").candidates()
    g0 = df[df["generation"] == 0]
    order = g0["candidate"].to_numpy()[
        np.argsort(-task_score(g0["poured_mean"], g0["spilled_mean"]), kind="stable")
    ]
    assert list(df[df["generation"] == 1]["parent"]) == list(order)


def test_resume_accepts_an_executor_name(tmp_path, small_grid):
    """``evorew resume RUN --executor local`` passes the name; it is a config change."""
    full = run_grid(small_grid, tmp_path / "full").candidates()
    cut = dataclasses.replace(small_grid, budget=BudgetConfig(max_trainings=6))
    run_grid(cut, tmp_path / "cut")
    store = resume(tmp_path / "cut", executor="local", budget=BudgetConfig())
    assert store.meta["config"]["executor"] == "local"
    pd.testing.assert_frame_equal(comparable(store.candidates()), comparable(full))
