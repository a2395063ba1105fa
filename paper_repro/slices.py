"""The slices of a long run: every invocation of a paper_repro script that worked on it (a run
in slices resumes with the same command), with its command, commit, machine, start, wall time,
phase times and how it stopped.

Kept in ``<dir>/paper_repro_slices.json`` (a list, oldest first), written atomically at the
start of a slice (``ended`` null), every :data:`HEARTBEAT_S` while it runs (``seen``,
``seen_s``) and at its end, so that a slice killed with ``kill -9`` still shows, as one that
never ended, with how long it ran to within a heartbeat; for a killed slice without heartbeats
(recorded before them) the next slice's start bounds it (:func:`killed_bounds`).
``paper_repro/export.py`` copies them into an export's README and findings.json.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shlex
import sys
import threading
import time
import uuid
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evorew.io import atomic_write_bytes

try:
    import fcntl
except ImportError:  # not POSIX: one invocation per folder at a time
    fcntl = None

FILE = "paper_repro_slices.json"
#: Seconds between a running slice's records of how long it has run (a killed slice's wall
#: time is known to within this).
HEARTBEAT_S = 60.0


def machine() -> str:
    """CPU cores, memory, architecture and OS of this machine, in words."""
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{os.cpu_count()} CPU cores{mem}, {platform.machine()}, {platform.system()}"


def command_line(script: str, argv: list[str]) -> str:
    """The shell command that ran ``script`` with ``argv``."""
    return shlex.join(["python", script, *argv])


def read(folder: str | os.PathLike) -> list[dict]:
    """The slices recorded in ``folder`` (oldest first); [] when none were."""
    path = Path(folder) / FILE
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); delete it or fix it by hand") from None
    if not isinstance(data, list):
        raise ValueError(f"{path} must hold a list of slices, got {type(data).__name__}")
    return data


def _write(folder: Path, slices: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(folder / FILE, (json.dumps(slices, indent=1) + "\n").encode())


@contextlib.contextmanager
def _locked(folder: Path):
    """Hold the folder's slices lock (``FILE.lock``): two invocations on one folder (two
    ``compare_explore.py`` seeds in two shells) read, change and write the file in turn."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{FILE}.lock", "a") as f:
        if fcntl is not None:
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(f, fcntl.LOCK_UN)


class Slice:
    """One invocation, recorded in ``folder`` from its start (:meth:`end` completes it); a
    daemon thread records every ``heartbeat_s`` how long it has run. The entry is found again
    by its ``id`` (process, start and a random tag), whatever other invocations wrote meanwhile."""

    def __init__(
        self, folder: str | os.PathLike, command: str, heartbeat_s: float = HEARTBEAT_S
    ) -> None:
        from evorew.versions import source_commit

        self.folder = Path(folder)
        self._t0 = time.monotonic()
        started = _now()
        self.entry: dict[str, Any] = {
            "id": f"{os.getpid()}@{started}@{uuid.uuid4().hex[:8]}",
            "command": command,
            "commit": source_commit() or "unknown",
            "machine": machine(),
            "started": started,
            "ended": None,
            "wall_s": None,
            "phases_s": {},
            "stop": "killed or still running",
            "heartbeat_s": heartbeat_s,
        }
        self._lock = threading.Lock()
        self._stop = threading.Event()
        with _locked(self.folder):
            _write(self.folder, [*read(self.folder), self.entry])
        self._beats = threading.Thread(target=self._beat, args=(heartbeat_s,), daemon=True)
        self._beats.start()

    def _beat(self, every_s: float) -> None:
        warned = False
        while not self._stop.wait(every_s):
            with self._lock:
                if self._stop.is_set():
                    return
                self.entry.update(seen=_now(), seen_s=round(time.monotonic() - self._t0, 1))
                try:
                    self._store()
                except Exception as e:  # a full disk, a hand-edited file: beat on, say it once
                    if not warned:
                        print(f"warning: cannot record this slice in {self.folder}: {e}",
                              file=sys.stderr)  # fmt: skip
                        warned = True

    def _store(self) -> None:
        with _locked(self.folder):
            slices = read(self.folder)
            at = [i for i, s in enumerate(slices) if s.get("id") == self.entry["id"]]
            if at:
                slices[at[0]] = self.entry
            else:  # the file was replaced meanwhile: keep this slice in it
                slices.append(self.entry)
            _write(self.folder, slices)

    def end(self, stop: str, phases_s: Mapping[str, float] | None = None) -> dict:
        """Record the slice's end: how it stopped and its phase times (seconds)."""
        self._stop.set()
        with self._lock:
            self.entry.update(
                ended=_now(),
                wall_s=round(time.monotonic() - self._t0, 1),
                phases_s={k: round(float(v), 1) for k, v in (phases_s or {}).items()},
                stop=stop,
            )
            self._store()
        self._beats.join()
        return self.entry


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def killed_bounds(slices: list[dict]) -> list[tuple[float | None, float | None]]:
    """For each slice that did not end, (at least, at most) the seconds it ran: at least its
    last heartbeat (``seen_s``) and at most one heartbeat more; recorded before heartbeats, at
    most until the next slice started; None where unknown. An ended slice gives ``(wall_s,
    wall_s)``."""
    out: list[tuple[float | None, float | None]] = []
    for i, s in enumerate(slices):
        if s.get("wall_s") is not None:
            out.append((float(s["wall_s"]), float(s["wall_s"])))
            continue
        hi = None
        if i + 1 < len(slices):
            try:
                start = datetime.fromisoformat(s["started"])
                hi = (datetime.fromisoformat(slices[i + 1]["started"]) - start).total_seconds()
            except (KeyError, TypeError, ValueError):
                hi = None
        lo = s.get("seen_s")
        if lo is not None and s.get("heartbeat_s") is not None:  # it beat until it stopped
            hi = lo + float(s["heartbeat_s"])
        out.append((None if lo is None else float(lo), hi))
    return out


def killed_text(slices: list[dict]) -> str:
    """How long the slices that did not end ran, in words ("" when every slice ended)."""
    bounds = [b for s, b in zip(slices, killed_bounds(slices)) if s.get("wall_s") is None]
    if not bounds:
        return ""
    lo = sum(b[0] or 0.0 for b in bounds)
    hi = None if any(b[1] is None for b in bounds) else sum(b[1] for b in bounds)
    n = len(bounds)
    what = f"{n} slice{'s' * (n > 1)} that did not end (killed, or still running)"
    if hi is None:
        return f"{what}: at least {lo / 60:.0f} min more" if lo else f"{what}: time unknown"
    if not lo:
        return f"{what}: at most {hi / 60:.0f} min more (until the next slice started)"
    return f"{what}: {lo / 60:.0f}-{hi / 60:.0f} min more"


def total_wall_s(slices: list[dict]) -> float | None:
    """Wall seconds over the slices that ended; None when none did."""
    ended = [s["wall_s"] for s in slices if s.get("wall_s") is not None]
    return float(sum(ended)) if ended else None


def markdown(slices: list[dict]) -> list[str]:
    """The README's table of slices: one row per slice."""
    if not slices:
        return ["No slices recorded (the run predates `paper_repro_slices.json`)."]
    md = [
        "| slice | command | commit | machine | started | wall time | phases | stopped |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, (s, (lo, hi)) in enumerate(zip(slices, killed_bounds(slices)), 1):
        if s.get("wall_s") is not None:
            wall = f"{s['wall_s'] / 60:.1f} min"
        elif lo is not None:
            wall = f">= {lo / 60:.1f} min (last seen {s.get('seen', '?')})"
        elif hi is not None:
            wall = f"<= {hi / 60:.1f} min (until slice {i + 1} started)"
        else:
            wall = "n/a"
        phases = ", ".join(f"{k} {v:.0f} s" for k, v in (s.get("phases_s") or {}).items())
        md.append(
            f"| {i} | `{s['command']}` | `{s['commit']}` | {s['machine']} | {s['started']} | "
            f"{wall} | {phases or 'n/a'} | {s.get('stop', '?')} |"
        )
    return md
