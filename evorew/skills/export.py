"""Export a run's skills into a portable skill library (``evorew skills export RUN --out DIR``).

::

    DIR/index.json                     every skill of the library (rebuilt from the cards)
    DIR/<skill id>/card.json           the skill card (evorew.skills.card)
    DIR/<skill id>/checkpoint.npz      the policy
    DIR/<skill id>/storyboard.png      initial, middle and final frame of its first episode
    DIR/<skill id>/episode.mp4         that episode as a video (offscreen EGL)
    DIR/<skill id>/recording.rrd       that episode, its training curves and info, for rerun

A skill id is ``<label>--<run>--<candidate>``. Exports merge: a skill already in the library
with the same checkpoint is kept as it is; another policy under a taken id gets ``-2``, ``-3``,
... Nothing is overwritten. Each skill folder is built under a temporary name in ``DIR`` and
renamed into place when complete, and one exporter at a time holds ``DIR/.lock``, so a library
never shows a half-written skill. The run remembers where its skills went (``RUN/skills.json``)
for its report.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import fcntl
import hashlib
import json
import os
import re
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from evorew.io import atomic_write_bytes
from evorew.reward import RewardWeights
from evorew.search.store import RunStore
from evorew.skills.card import CARD_FILE, FORMAT, VERSION, read_card
from evorew.skills.catalog import SkillError, run_skills
from evorew.versions import source_commit

INDEX_FILE = "index.json"


@dataclasses.dataclass(frozen=True)
class ExportReport:
    """What an export did: skill ids ``added`` to and ``kept`` in ``library`` (already there
    with the same checkpoint), and the library's ``index``."""

    library: Path
    added: tuple[str, ...]
    kept: tuple[str, ...]
    index: Path


def skill_id(label: str, run_name: str, candidate: str) -> str:
    """``<label>--<run>--<candidate>`` with characters other than letters, digits, ``.``,
    ``_`` and ``-`` made ``-`` (a folder name on every system)."""
    slug = lambda s: re.sub(r"[^A-Za-z0-9._-]+", "-", str(s)).strip("-") or "x"  # noqa: E731
    return f"{slug(label)}--{slug(run_name)}--{slug(candidate)}"


@contextlib.contextmanager
def _locked(library: Path) -> Iterator[None]:
    library.mkdir(parents=True, exist_ok=True)
    with open(library / ".lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _select(
    skills: pd.DataFrame,
    labels: Sequence[str] | None,
    candidates: Sequence[str] | None,
    per_label: int,
    include_none: bool,
) -> pd.DataFrame:
    s = skills
    if not include_none:
        s = s[s["label_class"] != "none"]
    if labels:
        s = s[s["label"].isin(labels)]
    if candidates:
        s = s[s["candidate"].isin(candidates)]
    elif per_label > 0:
        s = s[s["rank"] <= per_label]
    return s


def _card(run: Any, row: dict, ck: Any, sha: str, sid: str) -> dict[str, Any]:
    cfg = run.config
    return {
        "format": FORMAT,
        "version": VERSION,
        "id": sid,
        "label": str(row["label"]),
        "class": str(row["label_class"]),
        "explanation": str(row["label_explanation"]),
        "agreement": float(row["label_agreement"]),
        "weights": RewardWeights.from_row(row).to_dict(),
        "seed": int(row["seed"]),
        "figures": {
            "time_to_target_s": float(row["time_to_target_mean"]),
            "poured": float(row["poured_mean"]),
            "spilled": float(row["spilled_mean"]),
            "final_return": float(row.get("final_return", float("nan"))),
        },
        "task": dict(cfg["config"]["task"]),
        "obs_dim": int(ck.obs_dim),
        "act_dim": int(ck.act_dim),
        "versions": dict(ck.versions),
        "provenance": {
            "run": str(run.path.resolve()),
            "run_name": run.path.resolve().name,
            "run_created": cfg.get("created", ""),
            "candidate": str(row["candidate"]),
            "commit": cfg.get("commit") or "unknown (the run predates commit recording)",
            "exported": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "export_commit": source_commit(),
        },
        "files": {
            "checkpoint": "checkpoint.npz",
            "checkpoint_sha256": sha,
            "storyboard": "storyboard.png",
            "video": "episode.mp4",
            "recording": "recording.rrd",
        },
    }


def _build(run: Any, row: dict, folder: Path, sid: str, data: bytes, sha: str) -> None:
    """Write one skill's files into ``folder`` (a temporary folder of the library)."""
    from evorew.pour.episode import EpisodeRecord
    from evorew.pour.render import storyboard
    from evorew.pour.video import write_video
    from evorew.ppo.checkpoint import Checkpoint
    from evorew.record.recordings import write_candidate_recording

    cid = str(row["candidate"])
    (folder / "checkpoint.npz").write_bytes(data)
    ck = Checkpoint.load(folder / "checkpoint.npz")
    paths = run.episode_paths(cid)
    if not paths:
        raise SkillError(f"candidate {cid} of {run.path} has no evaluation episode to show")
    record = EpisodeRecord.load(paths[0])
    storyboard(record, folder / "storyboard.png")
    write_video(record, folder / "episode.mp4")
    write_candidate_recording(run, cid, folder / "recording.rrd", max_episodes=1)
    card = _card(
        run, {**run.candidates.set_index("candidate").loc[cid].to_dict(), **row}, ck, sha, sid
    )
    (folder / CARD_FILE).write_text(json.dumps(card, indent=2))


def write_index(library: Path) -> Path:
    """Rewrite ``library/index.json`` from the cards of its skill folders (atomically)."""
    skills = []
    for d in sorted(p for p in library.iterdir() if p.is_dir() and not p.name.startswith(".")):
        try:
            c = read_card(d)
        except SkillError:
            continue  # not a skill folder: left alone, not indexed
        skills.append(
            {
                "id": c["id"],
                "path": d.name,
                "label": c["label"],
                "class": c["class"],
                "weights": c["weights"],
                "figures": c["figures"],
                "run": c["provenance"]["run_name"],
                "candidate": c["provenance"]["candidate"],
                "checkpoint_sha256": c["files"]["checkpoint_sha256"],
            }
        )
    index = {"format": "evorew.skill-library", "version": VERSION, "skills": skills}
    return atomic_write_bytes(library / INDEX_FILE, json.dumps(index, indent=2).encode())


def export_skills(
    run_dir: str | os.PathLike,
    out: str | os.PathLike,
    labels: Sequence[str] | None = None,
    candidates: Sequence[str] | None = None,
    per_label: int = 1,
    include_none: bool = False,
) -> ExportReport:
    """Export the run's skills into the library ``out`` (created if needed; merged into if
    it exists, see the module docstring).

    Args:
      run_dir: a labelled run of the ``ppo`` backend.
      out: the library folder.
      labels: only these labels (default: all).
      candidates: exactly these policies (default: the best ``per_label`` of each label).
      per_label: policies per label, best first (0: all).
      include_none: also export policies labelled ``no policy`` (class ``none``).

    Raises :class:`SkillError` when nothing matches or the run's policies cannot run in the
    task (the ``fake`` backend's stand-ins).
    """
    from evorew.record.run_data import load_run

    run = load_run(run_dir)
    if run.config.get("config", {}).get("backend", "ppo") != "ppo":
        raise SkillError(
            f"{run.path} was trained with the fake backend: its policies are stand-ins that "
            "cannot run in the task, so there is no skill to export (train with backend=ppo)"
        )
    chosen = _select(run_skills(run.path), labels, candidates, per_label, include_none)
    if not len(chosen):
        raise SkillError(
            f"no skill of {run.path} matches (labels {list(labels or []) or 'all'}, candidates "
            f"{list(candidates or []) or 'best per label'}"
            + ("" if include_none else "; policies labelled 'no policy' need --include-none")
            + "); `evorew skills RUN` lists them"
        )
    library = Path(out)
    added, kept, ids = [], [], {}
    with _locked(library):
        for row in chosen.to_dict("records"):
            cid = str(row["candidate"])
            data = run.checkpoint_path(cid).read_bytes()
            sha = hashlib.sha256(data).hexdigest()
            base = skill_id(row["label"], run.path.resolve().name, cid)
            sid, n = base, 1
            while (library / sid).exists():
                try:
                    same = read_card(library / sid)["files"]["checkpoint_sha256"] == sha
                except SkillError:
                    same = False
                if same:
                    break
                n += 1
                sid = f"{base}-{n}"
            ids[cid] = sid
            if (library / sid).exists():
                kept.append(sid)
                continue
            tmp = library / f".incoming-{sid}-{os.getpid()}"
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            try:
                _build(run, row, tmp, sid, data, sha)
                os.rename(tmp, library / sid)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            added.append(sid)
        index = write_index(library)
    RunStore.open(run.path, check_table=False).link_skills(library, ids)
    return ExportReport(library, tuple(added), tuple(kept), index)
