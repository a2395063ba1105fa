"""Faults survived: failed candidates retrained on demand, a full disk leaves a whole store.

(A Ray worker killed while it trains: tests/search/test_ray.py.)
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pandas as pd
import pytest

import evorew.io
from evorew.search.cli import main
from evorew.search.executors import LocalExecutor
from evorew.search.loop import resume, run_grid
from evorew.search.repair import table_problem
from evorew.search.store import RunStore

from ._faulty import FailsOnce, KeepsState, LosesChunkOnce
from ._helpers import FAST, comparable, fast_config

#: 3 x 3 grid, 2 seeds = 18 candidates, chunks of 4.
GRID = ("grid_z=[-1, 0, 1]", "seeds=[0, 1]", "population=4")
VICTIM = "grid_t1_e1_s0"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[pd.DataFrame, dict[str, int]]:
    """An uninterrupted run's table, and how often it writes each file name."""
    counts: dict[str, int] = {}
    real = evorew.io.atomic_write

    def counting(path, write, fsync=False):
        counts[Path(path).name] = counts.get(Path(path).name, 0) + 1
        return real(path, write, fsync)

    mp = pytest.MonkeyPatch()
    mp.setattr(evorew.io, "atomic_write", counting)
    try:
        table = run_grid(fast_config(*GRID), tmp_path_factory.mktemp("ref") / "run").candidates()
    finally:
        mp.undo()
    return table, counts


def test_resume_retry_failed_trains_the_failed_candidates_again(tmp_path, reference):
    marks = tmp_path / "marks"
    marks.mkdir()
    backend, run = FailsOnce(marks, VICTIM), tmp_path / "run"
    first = run_grid(fast_config(*GRID), run, LocalExecutor(backend)).candidates()
    failed = first[first["status"] == "failed"]
    assert list(failed["candidate"]) == [VICTIM]  # its chunk's other members trained alone
    assert "FloatingPointError: non-finite loss" in failed["reason"].iloc[0]
    (marks / "healed").touch()  # whatever made it fail is fixed
    kept = resume(run, LocalExecutor(backend)).candidates()
    assert kept.set_index("candidate").at[VICTIM, "status"] == "failed"  # not without asking
    again = resume(run, LocalExecutor(backend), retry_failed=True).candidates()
    assert (again["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(again), comparable(reference[0]))


def _victims_chunk(tmp_path) -> list[str]:
    """The victim's chunk in the plan (chunks of four, in table order)."""
    ids = list(run_grid(fast_config(*GRID), tmp_path / "plan").candidates()["candidate"])
    start = ids.index(VICTIM) // 4 * 4
    return ids[start : start + 4]


def test_a_lost_chunk_keeps_its_training_state_and_its_retry_goes_on_from_it(tmp_path, reference):
    """A chunk lost with its worker (after it saved its state) keeps the state; ``resume
    --retry-failed`` trains the chunk from it, not from the start, to the uninterrupted table,
    and every state is gone once every chunk is stored."""
    from evorew.search.backends import train_state_path

    chunk, marks, run = _victims_chunk(tmp_path), tmp_path / "marks", tmp_path / "run"
    marks.mkdir()
    backend = KeepsState(marks, ())
    first = run_grid(fast_config(*GRID), run, LosesChunkOnce(backend, marks, (VICTIM,)))
    table = first.candidates()
    assert list(table.loc[table["status"] == "failed", "candidate"]) == chunk
    kept = [p.name for p in (run / "train_state").iterdir()]
    assert kept == [train_state_path(run / "train_state", chunk).name]  # the others dropped
    (marks / "healed").touch()
    again = resume(run, LocalExecutor(backend), retry_failed=True).candidates()
    assert (again["status"] == "done").all()
    assert (marks / "found").read_text().split() == chunk  # the retry found its state
    assert not (run / "train_state").exists()
    pd.testing.assert_frame_equal(comparable(again), comparable(reference[0]))


def test_a_chunk_that_fails_for_its_own_reasons_keeps_no_training_state(tmp_path, reference):
    """A member whose training raises (a NaN) fails on its own: its retry, perhaps after a fix,
    trains from the start, so no state of it is kept."""
    marks, run = tmp_path / "marks", tmp_path / "run"
    marks.mkdir()
    backend = KeepsState(marks, (VICTIM,))
    first = run_grid(fast_config(*GRID), run, LocalExecutor(backend)).candidates()
    assert list(first.loc[first["status"] == "failed", "candidate"]) == [VICTIM]
    assert not (run / "train_state").exists()
    (marks / "healed").touch()
    again = resume(run, LocalExecutor(backend), retry_failed=True).candidates()
    assert (again["status"] == "done").all()
    assert not (marks / "found").exists()  # nothing to go on from: trained from the start
    pd.testing.assert_frame_equal(comparable(again), comparable(reference[0]))


#: Files a run writes (through evorew.io.atomic_write), one of each kind.
WRITES = ("checkpoint.npz", "episode_001.npz", "candidate.json", "candidates.parquet", "run.json")


def _full_disk(monkeypatch, name: str, at: int) -> list[Path]:
    """Make the ``at``-th write of a file called ``name`` hit a full disk halfway through."""
    real, seen = evorew.io.atomic_write, []

    def write_until_full(path, write, fsync=False):
        if Path(path).name != name or len(seen) >= at:
            return real(path, write, fsync)
        seen.append(Path(path))
        if len(seen) < at:
            return real(path, write, fsync)

        def torn(f):
            f.write(b"\0" * 512)  # some of it reached the disk
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

        return real(path, torn, fsync)

    monkeypatch.setattr(evorew.io, "atomic_write", write_until_full)
    return seen


def _assert_consistent(run: Path, eval_episodes: int) -> None:
    """No temp file or lock left; the table reads; every done candidate's files load."""
    assert not [p for p in run.rglob("*") if p.name.endswith(".tmp")], "a temp file was left"
    assert not (run / "driver.lock").exists()
    assert table_problem(run) == ""
    store = RunStore.open(run)
    t = store.candidates()
    for cid in t.loc[t["status"] == "done", "candidate"]:
        store.load_checkpoint_bytes(cid)
        store.load_metrics(cid)
        store.load_features(cid)
        assert len(store.load_episodes(cid)) == eval_episodes


@pytest.mark.parametrize("name", WRITES)
def test_a_full_disk_leaves_the_store_consistent_and_resume_finishes(
    tmp_path, monkeypatch, reference, name
):
    table, counts = reference
    run = tmp_path / "run"
    seen = _full_disk(monkeypatch, name, at=counts[name] // 2 + 1)  # half-way through the run
    with pytest.raises(OSError) as err:
        run_grid(fast_config(*GRID), run)
    assert err.value.errno == errno.ENOSPC and seen[-1].name == name
    monkeypatch.undo()  # space freed
    _assert_consistent(run, fast_config(*GRID).eval_episodes)
    resumed = resume(run).candidates()
    assert (resumed["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(resumed), comparable(table))


def test_the_cli_says_how_to_go_on_after_a_full_disk(tmp_path, monkeypatch, capsys, reference):
    run = tmp_path / "run"
    _full_disk(monkeypatch, "candidates.parquet", at=reference[1]["candidates.parquet"] // 2)
    args = ["grid", "--out", str(run), "--no-finish"]
    for o in (*FAST, *GRID):
        args += ["--set", o]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and f"evorew resume {run}" in err
    monkeypatch.undo()
    assert main(["resume", str(run), "--no-finish"]) == 0
    assert (RunStore.open(run).candidates()["status"] == "done").all()
