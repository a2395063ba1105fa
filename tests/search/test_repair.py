"""A damaged run table is rebuilt from the candidate folders; nothing finished is retrained."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from evorew.cli import main
from evorew.pipeline import label_run
from evorew.search.backends import FakeBackend
from evorew.search.executors import LocalExecutor
from evorew.search.loop import resume, run_explore, run_grid
from evorew.search.repair import repair, table_problem
from evorew.search.store import ROW_FILE, RunStore, StoreError

from ._helpers import fast_config


class CountingBackend(FakeBackend):
    """The fake backend, counting the candidates it trains."""

    def __init__(self) -> None:
        self.trained: list[str] = []

    def train(self, jobs, settings, **kw):
        self.trained += [j.candidate for j in jobs]
        return super().train(jobs, settings, **kw)


def _grid(tmp_path):
    config = fast_config("grid_z=[-1, 1]", "seeds=[0, 1]", "population=4")
    run = tmp_path / "run"
    run_grid(config, run)
    label_run(run)
    return run, RunStore.open(run).candidates()


def test_resume_recovers_every_finished_candidate_of_a_corrupt_table(tmp_path, capsys):
    run, before = _grid(tmp_path)
    assert (before["status"] == "done").all() and (before["label"] != "").all()
    table = run / "candidates.parquet"
    table.write_bytes(table.read_bytes()[:100])  # a torn write
    assert table_problem(run).startswith("corrupt")
    with pytest.raises(StoreError, match="evorew repair RUN"):
        RunStore.open(run)
    backend = CountingBackend()
    after = resume(run, executor=LocalExecutor(backend)).candidates()
    assert backend.trained == []  # nothing retrained
    cols = [c for c in before.columns if c not in ("novelty", "archived")]
    pd.testing.assert_frame_equal(after[cols], before[cols])  # labels and timings included
    err = capsys.readouterr().err
    assert "was corrupt" in err and "8 done" in err and "restored for 8 candidates" in err
    assert len(list(run.glob("candidates.parquet.damaged-*"))) == 1  # kept, not deleted


def test_missing_table_keeps_folders_and_retrains_only_incomplete_ones(tmp_path, capsys):
    run, before = _grid(tmp_path)
    ids = list(before["candidate"])
    (run / "candidates.parquet").unlink()
    (run / "labels.parquet").unlink()
    (run / "candidates" / ids[1] / ROW_FILE).unlink()  # an older run's folder: rebuilt from files
    (run / "candidates" / ids[2] / "episodes" / "episode_001.npz").unlink()  # incomplete
    import shutil

    shutil.rmtree(run / "candidates" / ids[3])  # never started: re-planned from the config
    assert main(["repair", str(run)]) == 0
    out = capsys.readouterr().out
    assert "was missing" in out and f"from their files: {ids[1]}" in out
    assert f"pending (files incomplete): {ids[2]}" in out and "1 never started" in out
    table = RunStore.open(run).candidates()
    assert list(table["candidate"]) == ids  # planning order
    assert (run / "candidates" / ids[2]).is_dir()  # repair deletes no folder
    row = table.set_index("candidate").loc[ids[1]]
    ref = before.set_index("candidate").loc[ids[1]]
    assert row["status"] == "done" and row["w_t"] == ref["w_t"] and row["seed"] == ref["seed"]
    assert row["poured_mean"] == pytest.approx(ref["poured_mean"])
    backend = CountingBackend()
    resume(run, executor=LocalExecutor(backend))
    assert sorted(backend.trained) == sorted([ids[2], ids[3]])
    assert (RunStore.open(run).candidates()["status"] == "done").all()


def test_explore_table_rebuilt_from_rows(tmp_path):
    config = fast_config("population=3", "budget.max_generations=2", "inherit_prob=1")
    run = tmp_path / "run"
    before = run_explore(config, run).candidates()
    (run / "candidates.parquet").write_bytes(b"not parquet")
    report = repair(run)
    assert report.counts["done"] == 6 and report.from_rows == 6 and report.backup.is_file()
    after = RunStore.open(run).candidates()
    cols = ["candidate", "parent", "init", "generation", "w_t", "w_e", "seed", "status"]
    pd.testing.assert_frame_equal(after[cols], before[cols])
    assert "intact" in repair(run).text()


def test_repair_refuses_a_run_without_run_json(tmp_path, capsys):
    (tmp_path / "candidates").mkdir()
    assert main(["repair", str(tmp_path)]) == 2
    assert "run.json missing" in capsys.readouterr().err
    (tmp_path / "run.json").write_text(json.dumps({"oops": 1}))
    with pytest.raises(StoreError, match="not an evorew run"):
        repair(tmp_path)
