"""A local Ray lost under a running search (its raylet killed, as `ray stop --force` from another
shell or the OOM killer does) is started again and the chunks in flight run again.

Its own module: the executor must start (own) the Ray, so no module-wide Ray may be running.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from evorew.search.loop import run_grid

from ._faulty import KilledOnce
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


@pytest.mark.slow
def test_a_lost_local_ray_is_started_again_and_the_run_ends_as_if_uninterrupted(
    tmp_path, small_grid, capfd
):
    import ray

    from evorew.search.ray_executor import RayExecutor

    assert not ray.is_initialized()
    reference = run_grid(small_grid, tmp_path / "local").candidates()
    marks = tmp_path / "marks"
    marks.mkdir()
    killer = threading.Thread(target=_kill_the_local_ray, args=(marks,), daemon=True)
    killer.start()
    cfg = dataclasses.replace(small_grid, executor="ray")
    ex = RayExecutor(num_cpus=2, backend=KilledOnce(marks, VICTIM), retries=cfg.fault_retries)
    try:
        table = run_grid(cfg, tmp_path / "ray", executor=ex).candidates()
    finally:
        ex.close()
    killer.join(timeout=5)
    assert (marks / "killed").exists(), "the local Ray was never killed"
    assert not ray.is_initialized()  # the executor shut down the Ray it started again
    assert (table["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(table), comparable(reference))
    err = capfd.readouterr().err
    assert err.count("the local Ray this run started was lost") == 1
    assert "starting a new one and running the" in err
    calls = (marks / "calls").read_text().split()
    assert calls.count(VICTIM) == 2  # killed with its Ray, then run again on the new one
