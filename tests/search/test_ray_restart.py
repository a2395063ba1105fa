"""A local Ray lost under a running search (its raylet killed, as `ray stop --force` from another
shell or the OOM killer does) is started again and the chunks in flight run again.

Its own module: the executor must start (own) the Ray, so no module-wide Ray may be running.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest

from evorew.search.loop import run_grid

from ._faulty import run_with_a_kill
from ._helpers import comparable

pytest.importorskip("ray")

VICTIM = "grid_t1_e1_s0"  # first of the second chunk of the small grid (chunks of 4)


def _kill_the_local_ray(marks: Path, timeout: float = 120.0) -> None:
    """Once the victim's worker says its pid, SIGKILL the raylet and the GCS of the Ray this
    process started, and that worker: what `ray stop --force` does to it."""
    import ray

    deadline = time.monotonic() + timeout
    while not (marks / "pid").exists():
        if time.monotonic() > deadline:
            return
        time.sleep(0.02)
    node = ray._private.worker._global_node  # private: the node ray.init started here
    pids = [int((marks / "pid").read_text())]
    pids += [p.process.pid for kind in ("raylet", "gcs_server") for p in node.all_processes[kind]]
    (marks / "killed").touch()  # the next attempt trains normally
    for pid in pids:
        os.kill(pid, signal.SIGKILL)


def _run_with_a_lost_ray(cfg, run: Path, marks: Path) -> pd.DataFrame:
    return run_with_a_kill(cfg, run, marks, _kill_the_local_ray, VICTIM, cfg.fault_retries)


@pytest.mark.slow
def test_a_lost_local_ray_is_started_again_and_the_run_ends_as_if_uninterrupted(
    tmp_path, small_grid, capfd
):
    import ray

    assert not ray.is_initialized()
    reference = run_grid(small_grid, tmp_path / "local").candidates()
    cfg = dataclasses.replace(small_grid, executor="ray")
    table = _run_with_a_lost_ray(cfg, tmp_path / "ray", tmp_path / "marks")
    assert not ray.is_initialized()  # the executor shut down the Ray it started again
    assert (table["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(table), comparable(reference))
    err = capfd.readouterr().err
    assert err.count("the local Ray this run started was lost") == 1
    assert "starting a new one and running the" in err and "chunk(s) in flight again" in err
    calls = (tmp_path / "marks" / "calls").read_text().split()
    assert calls.count(VICTIM) == 2  # killed with its Ray, then run again on the new one


@pytest.mark.slow
def test_without_retries_a_lost_local_ray_fails_the_chunks_in_flight_and_the_rest_train(
    tmp_path, small_grid, capfd
):
    from evorew.search.cli import main
    from evorew.search.store import RunStore

    reference = run_grid(small_grid, tmp_path / "local").candidates()
    cfg = dataclasses.replace(small_grid, executor="ray", fault_retries=0)
    run = tmp_path / "ray"
    table = _run_with_a_lost_ray(cfg, run, tmp_path / "marks")
    failed = table[table["status"] == "failed"]
    assert VICTIM in set(failed["candidate"]) and len(failed) in (
        4,
        6,
        8,
    )  # the chunks in flight, no retry
    assert failed["reason"].str.startswith("ray task failed: ").all()
    assert (table["status"] == "done").sum() == len(table) - len(failed)  # the rest trained
    assert "running the 0 chunk(s) in flight again" in capfd.readouterr().err
    assert main(["resume", str(run), "--retry-failed", "--no-finish", "--executor", "local"]) == 0
    resumed = RunStore.open(run).candidates()
    pd.testing.assert_frame_equal(comparable(resumed), comparable(reference))
