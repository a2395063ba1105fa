"""Stream a run to a rerun viewer while it trains (``evorew grid|explore|resume --viewer`` or
``--connect ADDR``).

One live recording per run (application id ``evorew``, named ``<run> · live``) receives, with
the entity paths of :mod:`evorew.record.rerun_log`:

* every training update of every candidate as it happens (``run/candidate/<id>/train/<term>``
  on the ``update`` / ``env_steps`` timelines; with the Ray executor, whole curves when a
  chunk comes back, since remote workers cannot stream),
* each candidate's evaluation episodes as soon as they are finished, and its info text,
* the labels and the weight -> skill map once the run is labelled.

The recordings on disk (``RUN/recordings``) are written as before; the live stream is extra.
A spawned viewer binds 127.0.0.1 only; ``--connect`` goes wherever it is told (default
``127.0.0.1:9876``). A viewer that goes away does not stop the run: rerun buffers and drops.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import rerun as rr

from evorew.pour.episode import EpisodeRecord
from evorew.record.layout import blueprint, candidate_path
from evorew.record.recordings import APPLICATION_ID
from evorew.record.rerun_log import log_candidate, log_episode, log_run_overview, log_training
from evorew.record.viewer import (
    DEFAULT_PORT,
    LOCALHOST,
    viewer_command,
    viewer_env,
    wait_for_port,
)


def grpc_url(address: str) -> str:
    """A rerun gRPC proxy URL from ``PORT``, ``HOST:PORT`` or a full ``rerun+http://...``
    URL; :class:`ValueError` naming the accepted forms otherwise."""
    a = address.strip()
    if a.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        return a if a.rstrip("/").endswith("/proxy") else a.rstrip("/") + "/proxy"
    host, _, port = a.rpartition(":") if ":" in a else (LOCALHOST, "", a)
    if not port.isdigit() or not 0 < int(port) < 65536 or "/" in host:
        raise ValueError(
            f"--connect {address!r}: give PORT, HOST:PORT or rerun+http://HOST:PORT/proxy"
        )
    return f"rerun+http://{host or LOCALHOST}:{int(port)}/proxy"


class LiveStream:
    """A live recording of one run, streamed over gRPC (see the module docstring).

    Implements :class:`evorew.search.executors.ChunkObserver` (``update``, ``evaluated``) and
    is told of finished candidates (:meth:`finished`) and labels (:meth:`labels`).
    """

    def __init__(self, run_dir: str | Path, url: str, viewer: subprocess.Popen | None = None):
        self.run_name = Path(run_dir).resolve().name
        self.url = url
        self._viewer = viewer
        rid = f"evorew-live:{self.run_name}:{time.time_ns()}"
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid)
        self.rec.connect_grpc(url)
        self.rec.send_recording_name(f"{self.run_name} · live")
        self._ids: list[str] = []
        # updates that arrived one by one, per candidate (a Ray chunk's may miss some: a chunk
        # resumed from its saved state, updates lost with a lost Ray)
        self._streamed: dict[str, int] = {}
        self._episodes: set[str] = set()  # candidates whose episodes were logged

    @classmethod
    def open(
        cls, run_dir: str | Path, viewer: bool = False, connect: str | None = None
    ) -> LiveStream | None:
        """The stream asked for on the command line: ``connect`` (an address) or ``viewer``
        (spawn a native viewer on 127.0.0.1:9876); None when neither is given."""
        if connect:
            return cls(run_dir, grpc_url(connect))
        if not viewer:
            return None
        cmd = viewer_command([], port=DEFAULT_PORT, live=True)
        proc = subprocess.Popen(cmd, env=viewer_env())
        if not wait_for_port(DEFAULT_PORT, proc, timeout_s=20):
            raise RuntimeError(
                f"the rerun viewer did not start on {LOCALHOST}:{DEFAULT_PORT} (is a display "
                "available? on a headless machine use `evorew review RUN --web` afterwards, or "
                "--connect to a viewer elsewhere)"
            )
        return cls(run_dir, grpc_url(str(DEFAULT_PORT)), proc)

    # -- layout ----------------------------------------------------------------------------
    def _know(self, candidates: Iterable[str], focus: str | None = None) -> None:
        new = [c for c in candidates if c not in self._ids]
        if not new and focus is None:
            return
        first = not self._ids
        self._ids += new
        bp = blueprint(self._ids, focus=focus or self._ids[0], tab="training")
        self.rec.send_blueprint(bp, make_active=first, make_default=True)

    # -- ChunkObserver -----------------------------------------------------------------------
    def update(self, candidate: str, row: Mapping[str, Any]) -> None:
        """Log one training update of ``candidate``."""
        self._know([candidate])
        self._streamed[candidate] = self._streamed.get(candidate, 0) + 1
        log_training(self.rec, row, candidate_path(candidate))

    def evaluated(self, candidate: str, records: list[EpisodeRecord]) -> None:
        """Log ``candidate``'s evaluation episodes."""
        self._know([candidate])
        self._episodes.add(candidate)
        for k, r in enumerate(records):
            log_episode(self.rec, r, f"{candidate_path(candidate)}/episode/{k}")

    # -- the driver's events -------------------------------------------------------------------
    def finished(self, store: Any, results: Iterable[Any]) -> None:
        """Candidates whose results the driver just stored (``CandidateResult`` s): their info
        row, and their curves and episodes where they did not stream in full."""
        table = store.candidates().set_index("candidate")
        for r in results:
            cid = r.candidate
            self._know([cid], focus=cid if r.status == "done" else None)
            cpath = candidate_path(cid)
            n = 0 if r.metrics is None else len(r.metrics)
            if n and self._streamed.get(cid, 0) < n:
                log_training(self.rec, r.metrics, cpath)
            if cid not in self._episodes and r.status == "done":
                self.evaluated(cid, store.load_episodes(cid))
            log_candidate(self.rec, {"candidate": cid, **table.loc[cid].to_dict()}, cpath)

    def labels(self, candidates: pd.DataFrame) -> None:
        """The labelled candidates table: each candidate's info and the weight -> skill map."""
        ids = [str(c) for c in candidates["candidate"]]
        self._know(ids)
        log_run_overview(self.rec, candidates)
        for row in candidates.to_dict("records"):
            log_candidate(self.rec, row, candidate_path(str(row["candidate"])))

    def close(self) -> None:
        """Flush what is buffered and disconnect (a spawned viewer stays open)."""
        self.rec.flush()
        self.rec.disconnect()
