"""``benchmarks/atlas_vs_grid.py`` at a tiny budget against a small labelled grid folder: it
trains, evaluates the grid's points, compares and writes its findings, map and README."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.scripts import load_script

from .test_atlas_run import TINY

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def _bench():
    return load_script("benchmarks/atlas_vs_grid.py")


def _grid(path: Path) -> Path:
    """A 2 x 2 grid result folder (grid_z = +-1: w_t 2.5, 5.5 and w_e 0.25, 0.75)."""
    rows = [
        {
            "candidate": f"grid_t{i}_e{j}_s0",
            "w_t": t,
            "w_e": e,
            "status": "done",
            "label": "no policy",
            "label_class": "none",
            "time_to_target_mean": np.nan,
            "train_env_steps": 2000,
        }
        for i, t in enumerate((2.5, 5.5))
        for j, e in enumerate((0.25, 0.75))
    ]
    rows[0].update(label="base pour", label_class="original", time_to_target_mean=1.5)
    path.mkdir()
    pd.DataFrame(rows).to_csv(path / "candidates.csv", index=False)
    (path / "README.md").write_text("- commit: `abc123`\n")
    return path


def test_the_benchmark_compares_the_atlas_with_the_grid(tmp_path):
    bench = _bench()
    grid, out = _grid(tmp_path / "grid"), tmp_path / "out"
    args = [
        "--grid",
        str(grid),
        "--config",
        str(ROOT / "paper_repro/profiles/quick.toml"),
        "--run",
        str(tmp_path / "run"),
        "--out",
        str(out),
        "--labeller",
        "own",
    ]
    for o in [*TINY, "grid_z=[-1.0, 1.0]"]:
        args += ["--set", o]
    with pytest.raises(SystemExit, match="not the atlas config's grid"):
        bench.main(args)  # the folder holds the first grid's weights, the config is log-scale
    for o in ("t_scale=additive", "baseline.w_t=4.0", "sigma_t=1.5"):
        args += ["--set", o]
    assert bench.main(args) == 0
    f = json.loads((out / "findings.json").read_text())
    assert f["points"] == 4 and f["grid"]["env_steps"] == 8000 and f["grid"]["commit"] == "abc123"
    assert f["atlas_env_steps"] == 1600 and f["env_step_fraction"] == pytest.approx(0.2)
    per = f["per_point"]
    assert [(p["w_t"], p["w_e"]) for p in per] == [
        (2.5, 0.25),
        (2.5, 0.75),
        (5.5, 0.25),
        (5.5, 0.75),
    ]
    want = np.mean([p["grid"] == p["atlas"] for p in per])
    assert f["label_agreement"] == pytest.approx(want) and f["meets"]["env_step_fraction"]
    assert len(f["disagreements"]) == sum(p["grid"] != p["atlas"] for p in per)
    # the lattice is 3 x 3 over the box of grid_z = +-1: the grid's corners are on it, so the
    # grid's points reuse them rather than being evaluated twice
    from evorew.search.store import RunStore

    t = RunStore.open(tmp_path / "run").candidates()
    assert len(t) == 9 and {p["atlas_candidate"] for p in per} <= set(t["candidate"])
    assert (out / "atlas_map.png").stat().st_size > 1000
    readme = (out / "README.md").read_text()
    assert "- command: `python benchmarks/atlas_vs_grid.py --grid" in readme
    assert "wall time" in readme and "label agreement" in readme
    assert f["atlas_train_s"] > 0 and f["atlas_eval_s"] > 0
    with pytest.raises(SystemExit, match="has no episodes"):
        bench.main([*args, "--labeller", "grid"])  # the grid folder holds no episodes.csv
    assert f["labeller"] == "own" and f["other_labeller"] is None  # no grid episodes to fit
    # the grid's episodes: here the atlas's own (any real feature table fits a model)
    from evorew.pipeline import run_features

    run_features(tmp_path / "run")[1].to_csv(grid / "episodes.csv", index=False)
    assert bench.main([*args, "--labeller", "grid"]) == 0  # given again: resumed, not retrained
    again = json.loads((out / "findings.json").read_text())
    assert again["atlas_train_s"] == f["atlas_train_s"]
    assert [p["ttt_atlas"] for p in again["per_point"]] == [p["ttt_atlas"] for p in per]
    assert (
        again["labeller"] == "grid"
        and again["speed"] == bench.grid_label_model(grid).speed.describe()
    )
    assert again["other_labeller"]["labeller"] == "own"
    assert "labelled by the grid's label model" in (out / "README.md").read_text()
    labelled = RunStore.open(tmp_path / "run").candidates()
    assert list(
        labelled.set_index("candidate").loc[
            [p["atlas_candidate"] for p in again["per_point"]], "label"
        ]
    ) == [p["atlas"] for p in again["per_point"]]


def test_the_grid_labeller_refitted_on_a_committed_result_gives_its_labels():
    """The atlas is labelled by the grid's label model refitted on the grid's exported episodes:
    on the committed quick result that model names every policy as the grid run named it."""
    from evorew.behaviour.model import policy_labels

    grid = ROOT / "paper_repro" / "results" / "quick"
    model = _bench().grid_label_model(grid)
    feats = pd.read_csv(grid / "episodes.csv").drop(columns=["label", "label_class"])
    pol = policy_labels(model.apply(feats)).set_index("candidate")["label"]
    cands = pd.read_csv(grid / "candidates.csv")
    cands = cands[cands["status"] == "done"]
    assert list(pol.loc[cands["candidate"]]) == list(cands["label"])
    assert model.speed.paired


COMMITTED = ROOT / "paper_repro" / "results" / "atlas"


@pytest.mark.skipif(not (COMMITTED / "findings.json").is_file(), reason="no committed atlas result")
def test_the_committed_atlas_findings_follow_from_its_points():
    """The committed atlas result (issue 19, item 3): its agreement, time-to-target difference
    and verdicts are what its per-point rows give, against the committed grid's labels."""
    f = json.loads((COMMITTED / "findings.json").read_text())
    per = f["per_point"]
    grid = pd.read_csv(ROOT / f["grid"]["path"] / "candidates.csv")
    grid = grid[grid["status"] == "done"]
    assert len(per) == f["points"] == len(grid)
    by_w = {(round(r.w_t, 3), round(r.w_e, 3)): r.label for r in grid.itertuples()}
    assert [p["grid"] for p in per] == [by_w[(round(p["w_t"], 3), round(p["w_e"], 3))] for p in per]
    same = np.mean([p["grid"] == p["atlas"] for p in per])
    assert f["label_agreement"] == pytest.approx(same)
    rels = [p["ttt_rel_diff"] for p in per if p["ttt_rel_diff"] is not None]
    assert f["ttt_median_rel_diff"] == pytest.approx(float(np.median(rels)))
    assert f["env_step_fraction"] == pytest.approx(f["atlas_env_steps"] / f["grid"]["env_steps"])
    bench = _bench()
    assert f["meets"]["label_agreement"] == (same >= bench.AIMS["label_agreement"])
    assert f["meets"]["env_step_fraction"] == (f["env_step_fraction"] <= 0.2 + 1e-9)
    readme = (COMMITTED / "README.md").read_text()
    assert "python benchmarks/atlas_vs_grid.py" in readme and f"{same:.0%}" in readme
