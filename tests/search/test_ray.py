"""The Ray executor on a private local Ray (2 CPUs, no dashboard, bound to 127.0.0.1)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest

from evorew.search.cli import main
from evorew.search.loop import run_grid
from evorew.search.store import RunStore

from ._faulty import run_with_a_kill
from ._helpers import comparable

pytest.importorskip("ray")


@pytest.mark.slow
def test_ray_executor_gives_the_local_table(tmp_path, small_grid):
    import ray

    cfg = dataclasses.replace(
        small_grid, fake=dataclasses.replace(small_grid.fake, fail=("grid_t1_e1_s0",))
    )
    local = run_grid(cfg, tmp_path / "local").candidates()
    remote = run_grid(
        dataclasses.replace(cfg, executor="ray", ray_num_cpus=2), tmp_path / "ray"
    ).candidates()
    assert not ray.is_initialized()  # the executor shut down the Ray it started
    pd.testing.assert_frame_equal(comparable(remote), comparable(local))
    assert (remote["status"] == "done").sum() == 17  # the failure stayed with its candidate


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _own_head(command: list[str], env: dict, log: Path, timeout: float = 120.0):
    """Run ``ray start --head --block`` in a process group and a temp dir of its own until the
    block exits, then stop that head alone: SIGTERM to its group, on which `ray start` shuts
    its processes down (workers that Ray put in groups of their own exit with their raylet).
    Not `ray stop`, which stops every Ray on the machine, a user's running search included;
    and not /tmp/ray, where `ray start` leaves its address for every later `ray.init()` on
    the machine to join (a short path: Ray's socket paths must stay short)."""
    import shutil
    import subprocess
    import tempfile

    temp = tempfile.mkdtemp(prefix="rh", dir="/tmp")
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [*command, f"--temp-dir={temp}"],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + timeout
        while "block forever" not in log.read_text():
            assert proc.poll() is None, f"ray start exited: {log.read_text()[-2000:]}"
            assert time.monotonic() < deadline, f"the head did not start: {log.read_text()[-2000:]}"
            time.sleep(0.2)
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):  # the group may be gone already
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=30)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_joining_a_running_head_with_its_token(tmp_path):
    """The paper_repro README's cluster steps on 127.0.0.1: a head started with `ray start`
    under a generated token, a grid that joins it with `--address`, a driver without the token
    refused with a clear message; the head is stopped at the end."""
    import os
    import secrets
    import subprocess
    import sys
    from pathlib import Path

    ray_bin = Path(sys.executable).with_name("ray")
    evorew_bin = Path(sys.executable).with_name("evorew")
    port = _free_port()
    env = {
        **os.environ,
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # keep every socket on the loopback
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    head = [str(ray_bin), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1"]
    head += ["--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats", "--block"]
    with _own_head(head, env, tmp_path / "head.log"):
        grid = [str(evorew_bin), "grid", "--executor", "ray", "--address", f"127.0.0.1:{port}"]
        grid += ["--no-finish", "--set", "backend=fake", "--set", "grid_z=[-1.0,1.0]"]
        grid += ["--set", "seeds=[0]", "--set", "population=2"]
        ok = subprocess.run(
            [*grid, "--out", str(tmp_path / "a")],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert ok.returncode == 0, ok.stderr[-2000:]
        assert "4 done, 0 running, 0 pending, 0 failed of 4" in ok.stdout
        bad = subprocess.run(
            [*grid, "--out", str(tmp_path / "b")],
            env={**env, "RAY_AUTH_TOKEN": "0" * 64},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert bad.returncode == 2
        assert "refused this driver's authentication token" in bad.stderr
        assert "ray get-auth-token" in bad.stderr


VICTIM = "grid_t1_e1_s0"  # first of the second chunk of the small grid (chunks of 4)


@pytest.fixture(scope="module")
def local_ray():
    """A private local Ray on 127.0.0.1 shared by the kill tests (2 CPUs)."""
    from evorew.search.ray_executor import _ray

    ray = _ray(loopback=True)
    ray.init(
        address="local",  # never another Ray on the machine (RAY_ADDRESS, a `ray start` head)
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        _node_ip_address="127.0.0.1",
    )
    yield ray
    ray.shutdown()


def _kill_the_worker_that_trains(marks: Path, timeout: float = 120.0) -> None:
    """Wait for the worker training the victim to say its pid, then SIGKILL it."""
    deadline = time.monotonic() + timeout
    while not (marks / "pid").exists():
        if time.monotonic() > deadline:
            return
        time.sleep(0.02)
    (marks / "killed").touch()  # the next attempt trains normally
    os.kill(int((marks / "pid").read_text()), signal.SIGKILL)


def _run_with_a_kill(config, run: Path, marks: Path, retries: int) -> pd.DataFrame:
    return run_with_a_kill(config, run, marks, _kill_the_worker_that_trains, VICTIM, retries)


@pytest.mark.slow
def test_a_chunk_whose_worker_is_killed_runs_again_to_the_uninterrupted_table(
    tmp_path, small_grid, local_ray, capfd
):
    reference = run_grid(small_grid, tmp_path / "local").candidates()
    cfg = dataclasses.replace(small_grid, executor="ray")
    table = _run_with_a_kill(cfg, tmp_path / "ray", tmp_path / "marks", cfg.fault_retries)
    assert (table["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(table), comparable(reference))
    err = capfd.readouterr().err
    assert err.count("lost to WorkerCrashedError; running it again with the same seeds") == 1
    assert "(retry 1 of 2)" in err and VICTIM in err
    calls = (tmp_path / "marks" / "calls").read_text().split()
    assert calls.count(VICTIM) == 2  # the victim heads its chunk: killed, then run again
    assert len(calls) == 6  # the five chunks once, the killed one twice


@pytest.mark.slow
def test_a_chunk_lost_past_its_retries_fails_and_resume_retry_failed_trains_it(
    tmp_path, small_grid, local_ray
):
    reference = run_grid(small_grid, tmp_path / "local").candidates()
    cfg = dataclasses.replace(small_grid, executor="ray", fault_retries=0)
    run = tmp_path / "ray"
    table = _run_with_a_kill(cfg, run, tmp_path / "marks", cfg.fault_retries)
    failed = table[table["status"] == "failed"]
    assert VICTIM in set(failed["candidate"]) and len(failed) == 4  # its whole chunk
    assert failed["reason"].str.startswith("ray task failed: WorkerCrashedError").all()
    assert main(["resume", str(run), "--no-finish", "--executor", "local"]) == 0
    assert (RunStore.open(run).candidates()["status"] == "failed").sum() == 4  # kept
    assert main(["resume", str(run), "--retry-failed", "--no-finish", "--executor", "local"]) == 0
    resumed = RunStore.open(run).candidates()
    assert (resumed["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(resumed), comparable(reference))


def test_only_lost_workers_and_nodes_count_as_infrastructure_faults():
    import ray.exceptions as ex

    from evorew.search.ray_executor import infrastructure_fault

    class Ray:
        exceptions = ex

    assert infrastructure_fault(Ray, ex.WorkerCrashedError())
    assert infrastructure_fault(Ray, ex.NodeDiedError("node 1"))
    own = ex.RayTaskError("run_chunk", "traceback", FloatingPointError("nan"))
    assert not infrastructure_fault(Ray, own)
    assert not infrastructure_fault(Ray, own.as_instanceof_cause())
    assert not infrastructure_fault(Ray, ValueError("bad config"))


@pytest.mark.slow
def test_a_ray_chunk_streams_its_training_updates_to_the_driver(tmp_path, small_grid, local_ray):
    """What a local chunk tells its watchers in process, a Ray chunk tells the driver's: every
    member's training updates, in order, before its chunk's results are stored; and the
    progress line then counts updates rather than showing "update 0/N" to the end."""
    import io

    from evorew.search.progress import Progress, Watchers

    class Seen:
        def __init__(self) -> None:
            self.events: list[tuple] = []

        def update(self, candidate: str, row: dict) -> None:
            self.events.append(("update", candidate, int(row["update"])))

        def finished(self, store, results) -> None:
            self.events.append(("finished", {r.candidate for r in results}))

    seen, out = Seen(), io.StringIO()
    progress = Progress(tmp_path / "ray", total=0, stream=out, tty=False, every_s=0.0)
    cfg = dataclasses.replace(small_grid, executor="ray")
    table = run_grid(cfg, tmp_path / "ray", live=Watchers(seen, progress)).candidates()
    assert (table["status"] == "done").all()
    updates: dict[str, list[int]] = {}
    for event in seen.events:
        if event[0] == "update":
            updates.setdefault(event[1], []).append(event[2])
        else:  # a chunk stored: each of its members has sent all its updates, in order
            assert all(updates.get(c) == [0, 1, 2, 3] for c in event[1]), (event, updates)
    assert sorted(updates) == sorted(table["candidate"])
    assert ": update 4/" in out.getvalue()
