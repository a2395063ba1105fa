"""The slices of a long run: every invocation of a paper_repro script that worked on it (a run
in slices resumes with the same command), with its command, commit, machine, start, wall time,
phase times and how it stopped.

Kept in ``<dir>/paper_repro_slices.json`` (a list, oldest first), written atomically at the
start of a slice (``ended`` null) and again at its end, so that a slice killed with ``kill -9``
still shows, as one that never ended. ``paper_repro/export.py`` copies them into an export's
README and findings.json.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evorew.io import atomic_write_bytes

FILE = "paper_repro_slices.json"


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


class Slice:
    """One invocation, recorded in ``folder`` from its start (:meth:`end` completes it)."""

    def __init__(self, folder: str | os.PathLike, command: str) -> None:
        from evorew.versions import source_commit

        self.folder = Path(folder)
        self._t0 = time.monotonic()
        self.entry: dict[str, Any] = {
            "command": command,
            "commit": source_commit() or "unknown",
            "machine": machine(),
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "ended": None,
            "wall_s": None,
            "phases_s": {},
            "stop": "killed or still running",
        }
        self._index = len(read(self.folder))
        _write(self.folder, [*read(self.folder), self.entry])

    def end(self, stop: str, phases_s: Mapping[str, float] | None = None) -> dict:
        """Record the slice's end: how it stopped and its phase times (seconds)."""
        self.entry.update(
            ended=datetime.now(UTC).isoformat(timespec="seconds"),
            wall_s=round(time.monotonic() - self._t0, 1),
            phases_s={k: round(float(v), 1) for k, v in (phases_s or {}).items()},
            stop=stop,
        )
        slices = read(self.folder)
        slices[self._index : self._index + 1] = [self.entry]
        _write(self.folder, slices)
        return self.entry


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
    for i, s in enumerate(slices, 1):
        wall = f"{s['wall_s'] / 60:.1f} min" if s.get("wall_s") is not None else "n/a"
        phases = ", ".join(f"{k} {v:.0f} s" for k, v in (s.get("phases_s") or {}).items())
        md.append(
            f"| {i} | `{s['command']}` | `{s['commit']}` | {s['machine']} | {s['started']} | "
            f"{wall} | {phases or 'n/a'} | {s.get('stop', '?')} |"
        )
    return md
