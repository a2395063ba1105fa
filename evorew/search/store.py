"""The run store: one directory per search run, and the only code that writes its files.

::

    RUN/run.json                          config, mode, library versions, source commit, created,
                                          adjustments
    RUN/candidates.parquet                one row per candidate (:mod:`evorew.search.table`)
    RUN/labels.parquet                    one label per evaluation episode (``evorew label``)
    RUN/labels.json                       the speed rule the pours were named by
    RUN/skills.json                       the skill libraries its skills were exported to
    RUN/candidates/<id>/candidate.json    the candidate's own row (for rebuilding the table)
    RUN/candidates/<id>/checkpoint.npz    the trained policy (format owned by evorew.ppo)
    RUN/candidates/<id>/metrics.parquet   the training curve
    RUN/candidates/<id>/features.parquet  behaviour features per evaluation episode
    RUN/candidates/<id>/episodes/episode_000.npz ...

Every write is atomic (temp file in the same directory, then ``os.replace``), so a run killed at
any moment leaves each file either old or new. The driver writes a candidate's files first and
its ``done`` row last, so a ``done`` row implies complete files. Each candidate's folder also
holds its own row (``candidate.json``, written before the table row at planning and when it
finishes), so a lost or corrupt table can be rebuilt from the folders
(:mod:`evorew.search.repair`).

Readers that only read (the report, the recordings, the skill catalogue) use the read-only view
:class:`evorew.record.run_data.RunData` over a store; everything that writes goes through
:class:`RunStore`, while holding the run's lock (:meth:`RunStore.driving`) where others might
drive the same run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import os
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evorew.io import atomic_write_bytes
from evorew.pour.episode import EpisodeRecord, load_records, save_records
from evorew.search.table import STATUSES, empty_table, make_rows, typed
from evorew.versions import library_versions, source_commit

FORMAT_VERSION = 1
#: The kinds of run: the paper's grid, open-ended exploration, the skill atlas (evorew.atlas).
MODES = ("grid", "explore", "atlas")
#: A candidate's own row inside its folder.
ROW_FILE = "candidate.json"
#: The run's episode labels and its speed rule (written by :meth:`RunStore.write_labels`).
LABELS_FILE, LABEL_RULE_FILE = "labels.parquet", "labels.json"
#: Where the run's skills were exported: ``{"libraries": {DIR: {candidate: skill id}}}``.
SKILL_LINKS_FILE = "skills.json"


class StoreError(RuntimeError):
    """A run directory or one of its files is missing, corrupt or inconsistent."""


def frame_to_parquet_bytes(df: pd.DataFrame) -> bytes:
    import io

    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def read_parquet(path: Path, what: str) -> pd.DataFrame:
    if not path.is_file():
        raise StoreError(f"{what} missing: {path}")
    try:
        return pd.read_parquet(path)
    except Exception as e:  # pyarrow raises several types for truncated files
        remedy = _REMEDY.get(path.name, "restore it from a copy or rerun the candidate")
        raise StoreError(f"{what} at {path} is corrupt ({e}); {remedy}") from e


_REMEDY = {
    "candidates.parquet": "`evorew repair RUN` (or `evorew resume RUN`) rebuilds it from the "
    "candidate folders",
}


class RunStore:
    """Read/write access to one run directory. Use :meth:`create` or :meth:`open`."""

    def __init__(self, path: Path, meta: dict[str, Any]) -> None:
        self.path = Path(path)
        self.meta = meta
        self._table: pd.DataFrame | None = None

    # -- creation / opening ----------------------------------------------------------------
    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        config: Any,
        mode: str = "grid",
        extra: Mapping[str, Any] | None = None,
    ) -> RunStore:
        """A new run at ``path`` (must not hold a run yet). ``config``: a config dataclass or
        its plain dict (saved in run.json); ``mode``: one of :data:`MODES`."""
        if dataclasses.is_dataclass(config) and not isinstance(config, type):
            from evorew.config import to_dict

            config = to_dict(config)
        path = Path(path)
        if (path / "run.json").exists():
            raise StoreError(
                f"{path} already holds a run; use `evorew resume {path}` or "
                "choose another directory"
            )
        if mode not in MODES:
            raise StoreError(f"mode must be one of {MODES}, got {mode!r}")
        meta = {
            "format_version": FORMAT_VERSION,
            "mode": mode,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "versions": library_versions(),
            "commit": source_commit(),
            "config": dict(config),
            **(extra or {}),
        }
        (path / "candidates").mkdir(parents=True, exist_ok=True)
        store = cls(path, meta)
        store.write_table(empty_table())
        store.write_meta(meta)
        return store

    @classmethod
    def open(cls, path: str | os.PathLike, check_table: bool = True) -> RunStore:
        """Open an existing run; :class:`StoreError` if ``run.json`` is missing or corrupt, or
        (``check_table``) if the candidates table is missing or corrupt."""
        path = Path(path)
        meta_path = path / "run.json"
        if not path.is_dir():
            raise StoreError(
                f"no run at {path} (no such directory); pass the RUN folder written by "
                "`evorew grid|explore|demo`"
            )
        if not meta_path.is_file():
            raise StoreError(f"no run at {path} (run.json missing)")
        try:
            meta = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise StoreError(f"{meta_path} is corrupt ({e})") from e
        if not isinstance(meta, dict) or "config" not in meta or "mode" not in meta:
            raise StoreError(f"{meta_path} is not an evorew run file (no config/mode)")
        if meta.get("format_version") != FORMAT_VERSION:
            raise StoreError(
                f"{meta_path} is run format {meta.get('format_version')}; this "
                f"evorew reads format {FORMAT_VERSION}"
            )
        store = cls(path, meta)
        if check_table:
            store.candidates()  # fail early on a corrupt table
        return store

    # -- metadata ----------------------------------------------------------------------------
    def write_meta(self, meta: Mapping[str, Any]) -> None:
        text = json.dumps(dict(meta), indent=2, default=_json_default)
        atomic_write_bytes(self.path / "run.json", text.encode(), fsync=True)
        self.meta = json.loads(text)  # in memory exactly what a reader of the file sees

    def update_meta(self, **fields: Any) -> None:
        self.write_meta({**self.meta, **fields})

    # -- the candidates table ---------------------------------------------------------------------
    @property
    def table_path(self) -> Path:
        return self.path / "candidates.parquet"

    def candidates(self) -> pd.DataFrame:
        """The candidates table (a copy; one row per candidate, in planning order).

        A store caches the table it last read or wrote: one driver process writes a run."""
        if self._table is None:
            self._table = typed(read_parquet(self.table_path, "candidates table"))
        return self._table.copy()

    def write_table(self, df: pd.DataFrame) -> None:
        df = typed(df.copy())
        if df["candidate"].duplicated().any():
            raise StoreError(
                f"duplicate candidate ids: {df['candidate'][df['candidate'].duplicated()].tolist()}"
            )
        bad = set(df["status"]) - set(STATUSES)
        if bad:
            raise StoreError(f"invalid status values {sorted(bad)}; valid: {STATUSES}")
        atomic_write_bytes(self.table_path, frame_to_parquet_bytes(df), fsync=True)
        self._table = df

    def set_aside_table(self) -> Path | None:
        """Move the candidates table aside as ``candidates.parquet.damaged-<UTC time>`` (kept,
        never deleted) before it is rebuilt; returns where it went (None: there is none)."""
        if not self.table_path.is_file():
            return None
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
        backup = self.table_path.with_name(f"{self.table_path.name}.damaged-{stamp}")
        os.replace(self.table_path, backup)
        self._table = None
        return backup

    def add_candidates(self, rows: list[Mapping[str, Any]]) -> None:
        """Append new candidate rows (ids must be new); each row goes to its candidate folder
        first (``candidate.json``), then to the table."""
        table = self.candidates()
        new = make_rows(rows)
        for k, row in enumerate(new.to_dict("records")):
            self.save_row(row, len(table) + k)
        self.write_table(pd.concat([table, new], ignore_index=True))

    def update(self, candidate_id: str, **fields: Any) -> None:
        """Set columns of one candidate."""
        self.update_many({candidate_id: fields})

    def update_many(
        self, changes: Mapping[str, Mapping[str, Any]], save_rows: bool = False
    ) -> None:
        """Set columns of several candidates in one atomic table write; ``save_rows`` also
        writes each changed row to its folder (``candidate.json``) before the table."""
        df = self.candidates()
        index = {c: i for i, c in enumerate(df["candidate"])}
        for cid, fields in changes.items():
            if cid not in index:
                raise StoreError(f"unknown candidate {cid!r} in {self.path}")
            for k, v in fields.items():
                if k not in df.columns:
                    raise StoreError(f"unknown column {k!r}; columns: {list(df.columns)}")
                df.at[index[cid], k] = v
        if save_rows:
            df = typed(df)
            for cid in changes:
                self.save_row(df.iloc[index[cid]].to_dict(), index[cid])
        self.write_table(df)

    # -- one driver at a time -------------------------------------------------------------------
    @contextlib.contextmanager
    def driving(self) -> Iterator[None]:
        """Hold ``RUN/driver.lock`` (this process's pid) while driving the run.

        Raises :class:`StoreError` if another live process holds it. A lock left by a killed
        process (its pid no longer exists) is taken over, so ``resume`` works after kill -9.
        Re-entrant: inside a ``driving()`` of the same run (by any store of this process) it
        only holds on, and the outer one releases the lock.
        """
        lock = self.path / "driver.lock"
        key = str(lock.resolve())
        if _HELD.get(key):
            _HELD[key] += 1
            try:
                yield
            finally:
                _HELD[key] -= 1
            return
        if lock.is_file():
            try:
                pid = int(lock.read_text().split()[0])
            except (ValueError, IndexError):
                pid = -1
            if pid != os.getpid() and _alive(pid):
                raise StoreError(
                    f"{self.path} is being run by process {pid}; wait for it or "
                    f"stop it (kill {pid}) before resuming"
                )
        atomic_write_bytes(lock, f"{os.getpid()}\n".encode())
        _HELD[key] = 1
        try:
            yield
        finally:
            del _HELD[key]
            lock.unlink(missing_ok=True)

    @property
    def driven(self) -> bool:
        """Whether this process holds the run's lock (inside :meth:`driving`)."""
        return bool(_HELD.get(str((self.path / "driver.lock").resolve())))

    # -- labels ---------------------------------------------------------------------------------
    def write_labels(
        self,
        episodes: pd.DataFrame,
        policies: Mapping[str, Mapping[str, Any]],
        rule: Mapping[str, Any],
    ) -> None:
        """Store a labelling of the run: the episode labels (``labels.parquet``), the speed
        rule (``labels.json``), then each candidate's label columns in the table (``policies``:
        candidate id -> {column: value}, typed as :data:`evorew.search.table.COLUMNS` says).
        Needs the run's lock (call it inside :meth:`driving`), so no driver rewrites the table
        meanwhile."""
        if not self.driven:
            raise StoreError(
                f"labels of {self.path} are written under the run's lock: call write_labels "
                "inside `with store.driving():`"
            )
        atomic_write_bytes(self.path / LABELS_FILE, frame_to_parquet_bytes(episodes))
        text = json.dumps(dict(rule), indent=1, default=_json_default) + "\n"
        atomic_write_bytes(self.path / LABEL_RULE_FILE, text.encode())
        self.update_many(policies)

    def episode_labels(self) -> pd.DataFrame:
        """The episode labels of the last labelling; :class:`StoreError` if missing/corrupt."""
        return read_parquet(self.path / LABELS_FILE, "episode labels")

    def label_rule(self) -> dict[str, Any] | None:
        """The speed rule of the last labelling (``labels.json``); None if missing/unreadable."""
        try:
            data = json.loads((self.path / LABEL_RULE_FILE).read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    # -- exported skills ------------------------------------------------------------------------
    def skill_links(self) -> dict[str, dict[str, str]]:
        """Skill library folder -> {candidate: skill id} of the skills exported from this run
        (``skills.json``); {} when none was exported or the file is unreadable."""
        try:
            libs = json.loads((self.path / SKILL_LINKS_FILE).read_text())["libraries"]
            return {str(lib): {str(c): str(s) for c, s in ids.items()} for lib, ids in libs.items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return {}

    def link_skills(self, library: str | os.PathLike, ids: Mapping[str, str]) -> None:
        """Record that the skills of candidates ``ids`` (candidate -> skill id) are in the
        library folder ``library`` (merged with the links already recorded)."""
        links = self.skill_links()
        key = str(Path(library).resolve())
        links[key] = {**links.get(key, {}), **ids}
        text = json.dumps({"libraries": links}, indent=2)
        atomic_write_bytes(self.path / SKILL_LINKS_FILE, text.encode())

    # -- per-candidate files --------------------------------------------------------------------
    def candidate_dir(self, candidate_id: str) -> Path:
        return self.path / "candidates" / candidate_id

    def clear_candidate(self, candidate_id: str) -> None:
        """Remove a candidate's files (a half-written attempt) before it is retrained; its
        planned row (``candidate.json``) stays."""
        d = self.candidate_dir(candidate_id)
        if not d.is_dir():
            return
        for p in d.iterdir():
            if p.name == ROW_FILE:
                continue
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)

    def row_path(self, candidate_id: str) -> Path:
        return self.candidate_dir(candidate_id) / ROW_FILE

    def save_row(self, row: Mapping[str, Any], index: int) -> None:
        """Write one candidate's table row (and its planning position ``index``) to its folder."""
        text = json.dumps({"index": int(index), "row": dict(row)}, default=_json_default)
        atomic_write_bytes(self.row_path(str(row["candidate"])), text.encode())

    def load_row(self, candidate_id: str) -> tuple[int, dict[str, Any]]:
        """(planning position, row) saved by :meth:`save_row`; :class:`StoreError` if the file
        is missing or corrupt."""
        p = self.row_path(candidate_id)
        try:
            d = json.loads(p.read_text())
            return int(d["index"]), dict(d["row"])
        except FileNotFoundError as e:
            raise StoreError(f"row of {candidate_id} missing: {p}") from e
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as e:
            raise StoreError(f"row of {candidate_id} at {p} is corrupt ({e})") from e

    def save_metrics(self, candidate_id: str, df: pd.DataFrame) -> None:
        atomic_write_bytes(
            self.candidate_dir(candidate_id) / "metrics.parquet", frame_to_parquet_bytes(df)
        )

    def load_metrics(self, candidate_id: str) -> pd.DataFrame:
        return read_parquet(
            self.candidate_dir(candidate_id) / "metrics.parquet", f"metrics of {candidate_id}"
        )

    def save_features(self, candidate_id: str, df: pd.DataFrame) -> None:
        atomic_write_bytes(
            self.candidate_dir(candidate_id) / "features.parquet", frame_to_parquet_bytes(df)
        )

    def load_features(self, candidate_id: str) -> pd.DataFrame:
        return read_parquet(
            self.candidate_dir(candidate_id) / "features.parquet", f"features of {candidate_id}"
        )

    def checkpoint_path(self, candidate_id: str) -> Path:
        return self.candidate_dir(candidate_id) / "checkpoint.npz"

    def save_checkpoint_bytes(self, candidate_id: str, data: bytes) -> None:
        atomic_write_bytes(self.checkpoint_path(candidate_id), data)

    def load_checkpoint_bytes(self, candidate_id: str) -> bytes:
        p = self.checkpoint_path(candidate_id)
        if not p.is_file():
            raise StoreError(f"checkpoint of {candidate_id} missing: {p}")
        return p.read_bytes()

    def episodes_dir(self, candidate_id: str) -> Path:
        return self.candidate_dir(candidate_id) / "episodes"

    def episode_paths(self, candidate_id: str) -> list[Path]:
        """The candidate's episode files in order (empty if it has none)."""
        return sorted(self.episodes_dir(candidate_id).glob("episode_*.npz"))

    def save_episodes(self, candidate_id: str, records: list[EpisodeRecord]) -> None:
        save_records(records, self.episodes_dir(candidate_id))

    def save_episode_bytes(self, candidate_id: str, blobs: list[bytes]) -> None:
        """Episode files already encoded (``EpisodeRecord.save`` output), in order."""
        for i, b in enumerate(blobs):
            atomic_write_bytes(self.episodes_dir(candidate_id) / f"episode_{i:03d}.npz", b)

    def load_episodes(self, candidate_id: str) -> list[EpisodeRecord]:
        return load_records(self.episodes_dir(candidate_id))


#: Locks this process holds: resolved lock path -> nesting depth of :meth:`RunStore.driving`.
_HELD: dict[str, int] = {}


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (tuple, set)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
