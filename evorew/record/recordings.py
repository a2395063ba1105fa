"""Write a run store's rerun recordings (``RUN/recordings/*.rrd``).

One file per candidate, ``candidate_<id>.rrd`` (its info text, training curves and evaluation
episodes), plus ``overview.rrd`` (the weight -> skill map and the candidate table). Why per
candidate: an episode of T=500 steps, P=32 particles and L=10 links costs about 0.3 MB at the
default particle stride (BENCHMARKS.md, "Rerun recordings"), so a 10-episode candidate is
~3 MB and a paper run of 75 candidates ~230 MB in all; per-candidate files let a reviewer
open one policy in a second instead of loading the whole run, and are rewritten
independently.

Each file is its own recording, named in the viewer ``<run> · <candidate> · <label>`` (and
``<run> · overview``). A candidate's recording has the application id ``evorew/<candidate>``:
the viewer shares one blueprint per application id, and each candidate's blueprint shows that
candidate's episode, so switching recordings switches the scene. The overview (application id
``evorew``) also holds every candidate's training curves and info, so its training tab compares
them all (a few kB per candidate; the episodes are never duplicated).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr

from evorew.io import atomic_write_path
from evorew.pour.episode import EpisodeRecord
from evorew.record.rerun_log import (
    PARTICLE_STRIDE,
    blueprint,
    candidate_path,
    log_candidate,
    log_episode,
    log_run_overview,
    log_training,
)
from evorew.record.run_data import RunData, load_run

APPLICATION_ID = "evorew"


def recording_id(run: RunData, part: str = "overview") -> str:
    """The recording id of one file of a run: run directory name + creation time + ``part``
    (``overview`` or a candidate id)."""
    return f"evorew-run:{run.path.resolve().name}:{run.config.get('created', '')}:{part}"


def recording_name(run_name: str, candidate: str | None = None, label: str = "") -> str:
    """The name the viewer lists a recording under: ``<run> · <candidate> · <label>`` (label
    when known), or ``<run> · overview`` without a candidate."""
    if candidate is None:
        return f"{run_name} · overview"
    return " · ".join([run_name, str(candidate)] + ([label] if label else []))


def application_id(candidate: str | None = None) -> str:
    """``evorew`` for a run's overview and live stream, ``evorew-<candidate>`` for a candidate's
    recording (one blueprint per application id in the viewer; characters other than letters,
    digits, ``-`` and ``_`` become ``_``, as rerun's entry names need)."""
    if candidate is None:
        return APPLICATION_ID
    safe = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in candidate)
    return f"{APPLICATION_ID}-{safe}"


def _save(
    path: Path,
    rid: str,
    bp: rr.blueprint.Blueprint,
    fill: Callable[[rr.RecordingStream], None],
    name: str = "",
    app_id: str = APPLICATION_ID,
) -> Path:
    """Log ``fill(rec)`` into a new recording saved to ``path`` atomically
    (:func:`evorew.io.atomic_write_path`); ``name`` is the recording's name shown by the viewer."""

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(app_id, recording_id=rid, send_properties=False)
        rec.save(tmp, default_blueprint=bp)
        if name:
            rec.send_recording_name(name)
        fill(rec)
        rec.flush()
        rec.disconnect()

    return atomic_write_path(path, write)


def _candidate_row(run: RunData, candidate: str) -> dict:
    row = run.candidates.set_index("candidate").loc[candidate].to_dict()
    row["candidate"] = candidate
    return row


def _log_candidate_and_training(rec: rr.RecordingStream, run: RunData, candidate: str) -> None:
    cpath = candidate_path(candidate)
    log_candidate(rec, _candidate_row(run, candidate), cpath)
    metrics = run.metrics(candidate)
    if len(metrics):
        log_training(rec, metrics, cpath)


def write_candidate_recording(
    run: RunData,
    candidate: str,
    out: Path,
    particle_stride: int = PARTICLE_STRIDE,
    max_episodes: int | None = None,
    ids: list[str] | None = None,
) -> tuple[Path, int]:
    """Write ``out`` for one candidate (its info, training curves and evaluation episodes, in
    a recording of its own, see the module docstring); returns (path, episodes logged).
    ``ids``: the candidates the blueprint's training tab lists (default: the run's)."""
    paths = run.episode_paths(candidate)[:max_episodes]
    cpath = candidate_path(candidate)

    def fill(rec: rr.RecordingStream) -> None:
        _log_candidate_and_training(rec, run, candidate)
        for k, p in enumerate(paths):
            log_episode(rec, EpisodeRecord.load(p), f"{cpath}/episode/{k}", particle_stride)

    bp = blueprint(ids or list(run.candidates["candidate"]), focus=candidate)
    label = str(_candidate_row(run, candidate).get("label", "") or "")
    name = recording_name(run.path.resolve().name, candidate, label)
    rid = recording_id(run, candidate)
    return _save(out, rid, bp, fill, name, application_id(candidate)), len(paths)


def recording_file(candidate: str) -> str:
    """File name of a candidate's recording: ``candidate_<id>.rrd`` (odd characters -> _)."""
    return "candidate_" + "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in candidate)


def write_run_recordings(
    run_dir: str | os.PathLike,
    particle_stride: int = PARTICLE_STRIDE,
    max_episodes: int | None = None,
    verbose: bool = True,
) -> list[Path]:
    """Write ``RUN/recordings/overview.rrd`` and one ``candidate_<id>.rrd`` per candidate.

    Args:
      run_dir: the run store.
      particle_stride: particles are logged every this many control steps (>= 1).
      max_episodes: log at most this many episodes per candidate (all when None).
      verbose: print each file's size and its bytes per evaluation episode.

    Returns:
      The written paths, overview first.
    """
    run = load_run(run_dir)
    out_dir = run.path / "recordings"
    ids = list(run.candidates["candidate"])
    if not ids:
        raise ValueError(f"{run.path} has no candidates; nothing to record")

    def fill_overview(rec: rr.RecordingStream) -> None:
        log_run_overview(rec, run.candidates)
        for cid in ids:
            _log_candidate_and_training(rec, run, cid)

    overview = _save(
        out_dir / "overview.rrd",
        recording_id(run),
        blueprint(ids, tab="training"),
        fill_overview,
        recording_name(run.path.resolve().name),
    )
    written, total, n_total = [overview], overview.stat().st_size, 0
    for cid in ids:
        p, n = write_candidate_recording(
            run, cid, out_dir / f"{recording_file(cid)}.rrd", particle_stride, max_episodes, ids
        )
        size = p.stat().st_size
        written.append(p)
        total, n_total = total + size, n_total + n
        if verbose:
            per = f"{size / n:,.0f} B/episode" if n else "no episodes"
            print(f"wrote {p} ({size:,} B, {n} episodes, {per})")
    if verbose:
        per = f", {total / n_total:,.0f} B per evaluation episode" if n_total else ""
        print(f"recordings of {run.path}: {len(written)} files, {total:,} B in all{per}")
    return written


def episode_bytes(record: EpisodeRecord, particle_stride: int = PARTICLE_STRIDE) -> int:
    """Bytes one episode adds to an .rrd file (file with the episode minus an empty one)."""
    with tempfile.TemporaryDirectory() as d:
        sizes = []
        for n in (0, 1):
            p = Path(d) / f"{n}.rrd"
            _save(
                p,
                "measure",
                blueprint(["x"]),
                lambda rec, n=n: [
                    log_episode(rec, record, f"run/candidate/x/episode/{k}", particle_stride)
                    for k in range(n)
                ],
            )
            sizes.append(p.stat().st_size)
    return int(np.subtract(sizes[1], sizes[0]))
