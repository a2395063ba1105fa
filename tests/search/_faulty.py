"""Backends that fail on purpose, for the fault tests (importable by Ray workers).

Both are the fake backend plus a failure that a marker file switches off, so that the second
attempt of the same job succeeds, as after a transient fault.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from evorew.search.backends import FakeBackend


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
