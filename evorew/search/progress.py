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

The ETA assumes the remaining candidates cost what the finished ones did: per update, when the
chunks stream their updates (the local executor), else per chunk (a Ray task reports when it
returns): the time left in the chunks in flight, then the chunks not started, each in the first
of as many slots as chunks have run at once to free. It is a projection, and it says so.
"""

from __future__ import annotations

import dataclasses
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
#: Updates (of any chunk) whose mean time the ETA uses: the recent ones, so that a machine
#: that got busier or freer does not linger in it. A chunk's first update is not timed at all:
#: it also compiles the learner (or loads a saved state), ~40 s against ~10 s for the next ones
#: on 2 cores, and alone it made the first ETA of a run 8-13 h for a 2 h run.
RECENT_UPDATES = 100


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

    Several chunks may be in flight at once (the Ray executor's); each is tracked on its own.
    A chunk that streams its updates (the local executor's) shows its update; one that
    reports only when it returns (a Ray task) shows how long it has run, and the ETA then
    comes from the finished chunks' wall times, shared among the chunks that run at once.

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
        self._flight: list[_Chunk] = []  # chunks in flight, oldest first
        self._chunk_size = 1  # candidates per chunk, from the last chunk started
        self._updates = 0  # updates of the last chunk started
        self._update_s: list[float] = []  # seconds per update, all chunks so far
        self._chunk_s: list[float] = []  # wall seconds of each finished chunk
        self._at_once = 1  # most chunks seen in flight at once
        self._streams = False  # the chunks stream their updates (seen once: the executor does)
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
        """One training update's metrics row of ``candidate`` (each chunk's first candidate's
        rows count its updates)."""
        chunk = next((c for c in self._flight if c.candidates[:1] == [candidate]), None)
        if chunk is not None or not self._flight:
            self.update_rows([row], chunk)

    def evaluated(self, candidate: str, records: list) -> None:
        """A candidate's evaluation episodes are in (nothing to show)."""

    def finished(self, store: Any, results: list) -> None:
        """A chunk's results are stored."""
        self.chunk_done(len(results), [r.candidate for r in results])

    # -- events, as plain calls -----------------------------------------------------------------
    def chunk_started(self, candidates: list[str], updates: int) -> None:
        """A chunk of ``candidates`` starts training for ``updates`` PPO updates."""
        now = time.monotonic()
        chunk = _Chunk(list(candidates), int(updates), start=now, tick=now, streams=self._streams)
        self._flight.append(chunk)
        self._at_once = max(self._at_once, len(self._flight))
        self._chunk_size = max(1, len(candidates))
        self._updates = int(updates)
        self._per_candidate_updates = max(self._per_candidate_updates, int(updates))
        self._emit(force=True)

    def update_rows(self, rows: list[dict], chunk: _Chunk | None = None) -> None:
        """One PPO update of ``chunk`` (default: the last one started) finished; ``rows`` are
        the learner's metric rows."""
        chunk = chunk or (self._flight[-1] if self._flight else None)
        now = time.monotonic()
        if chunk is not None:
            first = int(rows[0].get("update", chunk.update)) if rows else chunk.update
            if chunk.first_at is not None and first < chunk.update - 1:
                chunk.first_at = None  # a retried or restarted chunk: it compiles again
            # a chunk's first update also compiles, sets up or loads its state: untimed, and so
            # are the rows that came with it (a Ray task sends its updates in batches)
            if chunk.first_at is None:
                chunk.first_at = now
            elif now > chunk.first_at:
                self._update_s.append(now - chunk.tick)
            chunk.tick = now
            self._streams = chunk.streams = True
            chunk.update = (
                int(rows[0].get("update", chunk.update)) + 1 if rows else chunk.update + 1
            )
        sps = rows[0].get("steps_per_s") if rows else None
        if sps is not None:
            self._sps = float(sps)
        self._emit()

    def chunk_done(self, n_finished: int, candidates: list[str] | None = None) -> None:
        """A chunk finished (the one holding ``candidates``; default the oldest in flight);
        ``n_finished`` of its candidates are done (or failed)."""
        self.done += int(n_finished)
        if self._bar is not None:
            self._bar.update(int(n_finished))
        ids = set(candidates or ())
        chunk = next((c for c in self._flight if ids & set(c.candidates)), None)
        if chunk is None and self._flight:
            chunk = self._flight[0]
        if chunk is not None:
            self._flight.remove(chunk)
            self._chunk_s.append(time.monotonic() - chunk.start)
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
        """Projected seconds until every candidate is done (NaN before anything is timed).

        A chunk's time is the mean time of the last :data:`RECENT_UPDATES` updates x its
        updates when chunks stream their updates,
        else the mean wall time of the finished chunks. The chunks not started then go, one
        by one, to the first of the slots (as many as chunks have run at once) to free, after
        what the chunks in flight have left."""
        now = time.monotonic()
        if self._update_s:
            recent = self._update_s[-RECENT_UPDATES:]
            per_update = sum(recent) / len(recent)
            chunk_s = per_update * self._per_candidate_updates

            def left_in(c: _Chunk) -> float:
                return per_update * max(0, c.updates - c.update)

        elif self._chunk_s:
            chunk_s = sum(self._chunk_s) / len(self._chunk_s)

            def left_in(c: _Chunk) -> float:
                return max(0.0, chunk_s - (now - c.start))

        else:
            return float("nan")
        left = self.total - self.done - sum(len(c.candidates) for c in self._flight)
        chunks_left = -(-max(0, left) // self._chunk_size)
        # as the executors do: each chunk not started goes to the first slot that frees
        slots = [left_in(c) for c in self._flight]
        slots += [0.0] * max(0, self._at_once - len(slots))
        for _ in range(chunks_left):
            slots.sort()
            slots[0] += chunk_s
        return max(slots, default=0.0)

    def state(self) -> dict:
        """What progress.json holds: the counts, the last chunk started (``chunk``, ``update``,
        ``updates``), every chunk in flight (``in_flight``), the rate and the ETA."""
        now = time.monotonic()
        last = self._flight[-1] if self._flight else None
        return {
            "time": time.time(),
            "done": self.done,
            "total": self.total,
            "chunk": last.candidates if last else [],
            "update": last.update if last else self._updates,
            "updates": last.updates if last else self._updates,
            "in_flight": [c.to_dict(now) for c in self._flight],
            "env_steps_per_s": self._sps,
            "eta_s": self.eta_s(),
        }

    def line(self) -> str:
        eta = format_eta(self.eta_s())
        sps = f" | {self._sps:,.0f} env steps/s" if self._sps == self._sps else ""
        where = _where(self.state())
        return f"candidates {self.done}/{self.total}{where}{sps} | ETA {eta} (projected)"

    # -- output ---------------------------------------------------------------------------------
    def _emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if self._bar is not None:
            where = _where(self.state()).removeprefix(" | ") or "-"
            sps = f"{self._sps:,.0f}" if self._sps == self._sps else "-"
            self._bar.set_postfix_str(f"{where}, {sps} steps/s, ETA {format_eta(self.eta_s())}")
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


@dataclasses.dataclass
class _Chunk:
    """A chunk in flight: its candidates, its updates, the last one done (if it streams them),
    when it started and when its last update came (``time.monotonic``)."""

    candidates: list[str]
    updates: int
    start: float
    tick: float
    update: int = 0
    streams: bool = False
    first_at: float | None = None  # when its first update came (the later ones are timed)

    def to_dict(self, now: float) -> dict:
        return {
            "size": len(self.candidates),
            "update": self.update if self.streams else None,
            "updates": self.updates,
            "running_s": now - self.start,
        }


def _where(state: dict) -> str:
    """`` | chunk of 3: update 4/10``, or for chunks that report only when they return
    `` | 2 chunks of 5 in flight, running 12 min 05 s, 3 min 10 s``; "" with none in flight."""
    flight = state.get("in_flight")
    if flight is None:  # a progress.json from before ``in_flight`` was written
        chunk = state.get("chunk") or []
        return f" | chunk of {len(chunk)}: update {state.get('update')}/{state.get('updates')}" * (
            bool(chunk)
        )
    if not flight:
        return ""
    many = len(flight) > 1
    head = (
        f" | {len(flight)} chunks of {flight[-1]['size']} in flight"
        if many
        else (f" | chunk of {flight[0]['size']}")
    )
    if all(c["update"] is not None for c in flight):
        return head + ": update " + ", ".join(f"{c['update']}/{c['updates']}" for c in flight)
    return head + ", running " + ", ".join(format_eta(c["running_s"]) for c in flight)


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
    """A line for ``evorew status`` from a progress.json state (its ETA and the chunks' running
    times counted on by the state's age)."""
    age = float(state.get("age_s", 0.0))
    eta = float(state.get("eta_s", float("nan"))) - age
    state = dict(state)
    if state.get("in_flight"):
        state["in_flight"] = [{**c, "running_s": c["running_s"] + age} for c in state["in_flight"]]
    where = _where(state).replace(" | ", ", ", 1)
    sps = state.get("env_steps_per_s")
    rate = f", {sps:,.0f} env steps/s" if isinstance(sps, (int, float)) and sps == sps else ""
    return (
        f"in progress: {state.get('done')}/{state.get('total')} candidates"
        f"{where}{rate}; ETA {format_eta(max(eta, 0.0))} (projected, "
        f"as of {format_eta(age)} ago)"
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
