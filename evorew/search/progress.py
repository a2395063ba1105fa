"""Progress of a running search: a bar on a terminal, log lines elsewhere, an ETA for `status`.

:class:`Progress` is a watcher of the search loop (like the live stream,
``evorew.record.live.LiveStream``; :class:`Watchers` runs several): the loop tells it when a chunk
starts (its candidates and PPO updates), of every training update of every candidate as it
happens (in this process; a Ray chunk reports when it returns) and when a chunk's results are
stored. It turns them into

* on a terminal, a tqdm bar of candidates done with the chunk's update, env steps/s and the ETA;
* elsewhere (logs, CI), one line every ``every_s`` seconds and one per finished chunk;
* ``RUN/progress.json`` (written atomically at most every few seconds), from which
  ``evorew status RUN`` shows the same ETA while the run goes on.

The ETA assumes the remaining candidates cost what the finished ones did per update: it is the
time left in the current chunk (updates left x the mean update time) plus the remaining chunks'
updates at the same rate. It is a projection, and it says so.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from evorew.io import atomic_write_bytes

PROGRESS_FILE = "progress.json"
#: Seconds between log lines when the output is not a terminal.
LOG_EVERY_S = 30.0
#: Seconds between writes of progress.json.
WRITE_EVERY_S = 5.0


def format_eta(seconds: float) -> str:
    """``1 h 02 min``, ``12 min 05 s``, ``40 s`` or ``?`` for an unknown ETA."""
    if not seconds == seconds or seconds < 0 or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    if s >= 60:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s} s"


class Progress:
    """Reports a run's progress (see the module docstring).

    Args:
      run_dir: the run directory (for progress.json); None writes no file.
      total: candidates in the run (or the generation); done: already finished ones.
      stream: where lines go (default stderr); tty: draw a bar (default: the stream is a tty).
      every_s: seconds between log lines without a terminal.
    """

    def __init__(
        self,
        run_dir: str | Path | None,
        total: int,
        done: int = 0,
        stream: Any = None,
        tty: bool | None = None,
        every_s: float = LOG_EVERY_S,
    ) -> None:
        self.path = Path(run_dir) / PROGRESS_FILE if run_dir is not None else None
        self.total, self.done = int(total), int(done)
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.every_s = every_s
        self._bar = None
        self._chunk: list[str] = []
        self._chunk_size = 1  # candidates per chunk, from the last chunk started
        self._updates = 0  # updates of the current chunk
        self._update = 0
        self._chunk_start = time.monotonic()
        self._update_s: list[float] = []  # seconds per update, all chunks so far
        self._per_candidate_updates = 0
        self._sps = float("nan")
        self._last_log = self._last_write = -1e9
        if self.tty:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit="cand", file=self.stream)

    # -- events (the loop's watcher protocol) -----------------------------------------------------
    def started(
        self, candidates: list[str], updates: int, total: int | None = None, done: int | None = None
    ) -> None:
        """A chunk of ``candidates`` starts training for ``updates`` PPO updates; ``total`` and
        ``done`` (candidates of the run, finished so far) correct the counts when given."""
        if total is not None:
            self.total = int(total)
        if done is not None:
            self.done = int(done)
            if self._bar is not None:
                self._bar.total, self._bar.n = self.total, self.done
                self._bar.refresh()
        self.chunk_started(candidates, updates)

    def update(self, candidate: str, row: dict) -> None:
        """One training update's metrics row of ``candidate`` (the chunk's first candidate's
        rows count the updates)."""
        if not self._chunk or candidate == self._chunk[0]:
            self.update_rows([row])

    def evaluated(self, candidate: str, records: list) -> None:
        """A candidate's evaluation episodes are in (nothing to show)."""

    def finished(self, store: Any, results: list) -> None:
        """A chunk's results are stored."""
        self.chunk_done(len(results))

    # -- events, as plain calls -----------------------------------------------------------------
    def chunk_started(self, candidates: list[str], updates: int) -> None:
        """A chunk of ``candidates`` starts training for ``updates`` PPO updates."""
        self._chunk, self._updates, self._update = list(candidates), int(updates), 0
        self._chunk_size = max(1, len(self._chunk))
        self._per_candidate_updates = max(self._per_candidate_updates, int(updates))
        self._chunk_start = self._tick = time.monotonic()
        self._emit(force=True)

    def update_rows(self, rows: list[dict]) -> None:
        """One PPO update of the chunk finished; ``rows`` are the learner's metric rows."""
        now = time.monotonic()
        self._update_s.append(now - self._tick)
        self._tick = now
        self._update = int(rows[0].get("update", self._update)) + 1 if rows else self._update + 1
        sps = rows[0].get("steps_per_s") if rows else None
        if sps is not None:
            self._sps = float(sps)
        self._emit()

    def chunk_done(self, n_finished: int) -> None:
        """The chunk finished; ``n_finished`` of its candidates are done (or failed)."""
        self.done += int(n_finished)
        if self._bar is not None:
            self._bar.update(int(n_finished))
        self._chunk, self._update = [], self._updates
        self._emit(force=True)

    def close(self) -> None:
        """Close the bar and write the final state (again is harmless)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.total:
            self._write(force=True)

    # -- the numbers ----------------------------------------------------------------------------
    def eta_s(self) -> float:
        """Projected seconds until every candidate is done (NaN before the first update)."""
        if not self._update_s:
            return float("nan")
        per_update = sum(self._update_s) / len(self._update_s)
        in_chunk = max(0, self._updates - self._update) if self._chunk else 0
        left = self.total - self.done - len(self._chunk)
        chunks_left = -(-max(0, left) // self._chunk_size)
        return per_update * (in_chunk + chunks_left * self._per_candidate_updates)

    def state(self) -> dict:
        """What progress.json holds."""
        return {
            "time": time.time(),
            "done": self.done,
            "total": self.total,
            "chunk": self._chunk,
            "update": self._update,
            "updates": self._updates,
            "env_steps_per_s": self._sps,
            "eta_s": self.eta_s(),
        }

    def line(self) -> str:
        eta = format_eta(self.eta_s())
        chunk = (
            f" | chunk of {len(self._chunk)}: update {self._update}/{self._updates}"
            if self._chunk
            else ""
        )
        sps = f" | {self._sps:,.0f} env steps/s" if self._sps == self._sps else ""
        return f"candidates {self.done}/{self.total}{chunk}{sps} | ETA {eta} (projected)"

    # -- output ---------------------------------------------------------------------------------
    def _emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if self._bar is not None:
            chunk = f"{self._update}/{self._updates}" if self._chunk else "-"
            sps = f"{self._sps:,.0f}" if self._sps == self._sps else "-"
            self._bar.set_postfix_str(
                f"update {chunk}, {sps} steps/s, ETA {format_eta(self.eta_s())}"
            )
        elif force or now - self._last_log >= self.every_s:
            self._last_log = now
            print(self.line(), file=self.stream, flush=True)
        self._write(force)

    def _write(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.path is None or (not force and now - self._last_write < WRITE_EVERY_S):
            return
        self._last_write = now
        atomic_write_bytes(self.path, json.dumps(self.state()).encode())


class Watchers:
    """Several watchers of the loop as one: each event goes to every watcher that has it."""

    def __init__(self, *watchers: Any) -> None:
        self.watchers = [w for w in watchers if w is not None]

    def _call(self, name: str, *args: Any, **kwargs: Any) -> None:
        for w in self.watchers:
            fn = getattr(w, name, None)
            if fn is not None:
                fn(*args, **kwargs)

    def started(self, *args: Any, **kwargs: Any) -> None:
        self._call("started", *args, **kwargs)

    def update(self, candidate: str, row: dict) -> None:
        self._call("update", candidate, row)

    def evaluated(self, candidate: str, records: list) -> None:
        self._call("evaluated", candidate, records)

    def finished(self, store: Any, results: list) -> None:
        self._call("finished", store, results)

    def labels(self, *args: Any, **kwargs: Any) -> None:
        self._call("labels", *args, **kwargs)

    def close(self) -> None:
        self._call("close")


def describe(state: dict) -> str:
    """A line for ``evorew status`` from a progress.json state (its ETA counted down by the
    state's age)."""
    eta = float(state.get("eta_s", float("nan"))) - float(state.get("age_s", 0.0))
    chunk = state.get("chunk") or []
    where = f", chunk of {len(chunk)} at update {state.get('update')}/{state.get('updates')}"
    sps = state.get("env_steps_per_s")
    rate = f", {sps:,.0f} env steps/s" if isinstance(sps, (int, float)) and sps == sps else ""
    return (
        f"in progress: {state.get('done')}/{state.get('total')} candidates"
        f"{where if chunk else ''}{rate}; ETA {format_eta(max(eta, 0.0))} (projected, "
        f"as of {format_eta(state.get('age_s', 0.0))} ago)"
    )


def read_progress(run_dir: str | Path) -> dict | None:
    """The last progress.json of a run, with ``age_s`` (seconds since it was written); None if
    the run has none or it is unreadable."""
    path = Path(run_dir) / PROGRESS_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    data["age_s"] = time.time() - float(data.get("time", 0.0))
    return data
