"""Backends that fail on purpose, for the fault tests (importable by Ray workers).

Both are the fake backend plus a failure that a marker file switches off, so that the second
attempt of the same job succeeds, as after a transient fault.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from evorew.search.backends import FakeBackend, train_state_path
from evorew.search.executors import CandidateResult, LocalExecutor


class KilledOnce(FakeBackend):
    """Training a chunk that holds ``victim`` writes the worker's pid to ``marks/pid`` and then
    waits to be killed, until ``marks/killed`` exists; every training call appends its first
    candidate to ``marks/calls``."""

    def __init__(self, marks: str | os.PathLike, victim: str) -> None:
        self.marks, self.victim = str(marks), victim

    def train(self, jobs, settings, on_update=None):
        marks = Path(self.marks)
        with open(marks / "calls", "a") as f:
            f.write(f"{jobs[0].candidate}\n")
        if any(j.candidate == self.victim for j in jobs) and not (marks / "killed").exists():
            tmp = marks / "pid.tmp"
            tmp.write_text(str(os.getpid()))
            tmp.replace(marks / "pid")
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:  # the test kills this process meanwhile
                time.sleep(0.05)
            raise RuntimeError("the worker was not killed")
        return super().train(jobs, settings, on_update)


class FailsOnce(FakeBackend):
    """Training ``victim`` raises (its own failure, as a NaN would) until ``marks/healed``
    exists."""

    def __init__(self, marks: str | os.PathLike, victim: str) -> None:
        self.marks, self.victim = str(marks), victim

    def train(self, jobs, settings, on_update=None):
        if any(j.candidate == self.victim for j in jobs):
            if not (Path(self.marks) / "healed").exists():
                raise FloatingPointError(f"non-finite loss in {self.victim}")
        return super().train(jobs, settings, on_update)


class KeepsState(FakeBackend):
    """The fake backend keeping a training state as the PPO backend does, with a failure of
    its own: every training call writes a file at its chunk's
    :func:`~evorew.search.backends.train_state_path` before it trains, appends to
    ``marks/found`` the candidates of a call that found its file already there (a retry that
    would go on from the saved state), and raises when it trains any of ``victims``, until
    ``marks/healed`` exists."""

    def __init__(self, marks: str | os.PathLike, victims: tuple[str, ...]) -> None:
        self.marks, self.victims = str(marks), tuple(victims)

    def train(self, jobs, settings, on_update=None):
        ids = [j.candidate for j in jobs]
        if settings.train_state_dir:
            path = train_state_path(settings.train_state_dir, ids)
            if path.exists():
                with open(Path(self.marks) / "found", "a") as f:
                    f.write(" ".join(ids) + "\n")
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"state")
        if set(ids) & set(self.victims) and not (Path(self.marks) / "healed").exists():
            raise FloatingPointError(f"non-finite loss in {ids}")
        return super().train(jobs, settings, on_update)


class LosesChunkOnce(LocalExecutor):
    """The local executor, but a chunk holding any of ``victims`` is lost (as with its Ray
    worker killed after it saved its training state) until ``marks/healed`` exists: it writes
    the chunk's state file and returns its candidates failed and ``lost``."""

    def __init__(self, backend, marks: str | os.PathLike, victims: tuple[str, ...]) -> None:
        super().__init__(backend)
        self.marks, self.victims = Path(marks), tuple(victims)

    def wait(self, handles):
        handle, jobs, settings = self._queue[0]
        ids = [j.candidate for j in jobs]
        if not set(ids) & set(self.victims) or (self.marks / "healed").exists():
            return super().wait(handles)
        self._queue.popleft()
        path = train_state_path(settings.train_state_dir, ids)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"state")
        why = "ray task failed: WorkerCrashedError: the worker died (simulated)"
        return handle, [CandidateResult(c, "failed", why, lost=True) for c in ids]


def run_with_a_kill(config, run: Path, marks: Path, kill, victim: str, retries: int):
    """Run ``config``'s grid to its table on a :class:`~evorew.search.ray_executor.RayExecutor`
    whose backend (:class:`KilledOnce`) waits to be killed while it trains ``victim``, with
    ``kill(marks)`` beside it in a thread (it kills once ``marks/pid`` names the worker, and
    touches ``marks/killed``); fails if the kill never came."""
    import threading

    from evorew.search.loop import run_grid
    from evorew.search.ray_executor import RayExecutor

    marks.mkdir()
    killer = threading.Thread(target=kill, args=(marks,), daemon=True)
    killer.start()
    ex = RayExecutor(backend=KilledOnce(marks, victim), retries=retries)
    try:
        table = run_grid(config, run, executor=ex).candidates()
    finally:
        ex.close()
    killer.join(timeout=5)
    assert (marks / "killed").exists(), f"{kill.__name__} never killed"
    return table
