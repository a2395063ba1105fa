"""Atomic file writes: a temp file in the target's folder, then ``os.replace``.

A process killed at any moment leaves either the old file or the new one, never a torn one;
every writer in the library (run store, records, checkpoints, label models, reports,
recordings, figures, the skill library) uses these. The files are meant to be shared, so they
get the mode a plain ``open(path, "w")`` gives (0666 less the user's umask: 0644 at umask 022),
not the 0600 of :func:`tempfile.mkstemp`.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

#: Mode of a new file before the umask, as ``open()`` creates it.
FILE_MODE = 0o666


def temp_file(folder: Path, name: str) -> tuple[int, Path]:
    """(open descriptor, path) of a new, empty temp file ``.<name>.<random>.tmp`` in ``folder``,
    created exclusively with :data:`FILE_MODE` under the umask (what ``mkstemp`` does, but with
    the mode of an ordinary file, so the renamed file is as readable as any other)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    flags |= getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = folder / f".{name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, flags, FILE_MODE), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temp file name for {name} in {folder}")


def atomic_write(
    path: str | os.PathLike, write: Callable[[BinaryIO], None], fsync: bool = False
) -> Path:
    """Let ``write(f)`` fill a binary file object, then rename it onto ``path``.

    ``fsync`` also flushes the data to disk first (to survive a power cut, not only a kill).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = temp_file(path.parent, path.name)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(data), fsync)


def atomic_write_path(path: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
    """Let ``writer(tmp_path)`` write a file by name (for libraries that take a path), then
    rename it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = temp_file(path.parent, path.name)
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


#: The npz entry that holds a file's JSON header (kind, version, metadata).
HEADER_KEY = "__header__"


def save_npz(path: str | os.PathLike, header: dict, arrays: dict) -> Path:
    """Atomically write ``arrays`` plus a JSON ``header`` as one compressed ``.npz``."""
    import json

    import numpy as np

    entries = {**arrays, HEADER_KEY: np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    return atomic_write(path, lambda f: np.savez_compressed(f, **entries))


def load_npz(path: Path, error: type[Exception], what: str, remedy: str) -> tuple[dict, dict]:
    """(header, arrays) of a file written by :func:`save_npz`.

    Raises ``error`` naming ``path`` when it has no header ("not an evorew ``what``") or is
    corrupt or truncated (with ``remedy``, what the user should do).
    """
    import json
    import zipfile
    import zlib

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            if HEADER_KEY not in z.files:
                raise error(f"{path} is not an evorew {what} (no header)")
            header = json.loads(z[HEADER_KEY].tobytes().decode())
            arrays = {k: z[k] for k in z.files if k != HEADER_KEY}
    except error:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        raise error(f"{path} is corrupt or truncated ({e}); {remedy}") from e
    return header, arrays


def check_header(
    header: object,
    kind: str,
    version: int,
    where: object,
    error: type[Exception],
    remedy: str,
    kind_key: str = "kind",
    version_key: str = "version",
) -> dict:
    """``header`` (a file's parsed JSON header) when it names ``kind`` at ``version``.

    Otherwise raises ``error`` naming ``where`` (the file): "holds <its kind>, not an <kind>"
    for a foreign file, and for another version which one it is, the one this evorew reads and
    ``remedy`` (what the user should do, e.g. "refit the model with this version").
    ``kind_key`` / ``version_key`` are the header's field names.
    """
    found = header.get(kind_key) if isinstance(header, dict) else None
    if found != kind:
        raise error(f"{where} holds {found!r}, not an {kind}")
    assert isinstance(header, dict)
    if header.get(version_key) != version:
        raise error(
            f"{where} is {kind} version {header.get(version_key)}; this evorew reads version "
            f"{version}: {remedy}"
        )
    return header
