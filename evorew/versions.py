"""Versions of the libraries that decide results, recorded in every run's metadata."""

from __future__ import annotations

import functools
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

#: Distributions whose versions change numbers (physics, learner, recordings).
PINNED = (
    "evorew",
    "mujoco",
    "dm-control",
    "jax",
    "jaxlib",
    "optax",
    "numpy",
    "rerun-sdk",
    "scikit-learn",
    "pandas",
)


def library_versions() -> dict[str, str]:
    """``{distribution: version}`` for :data:`PINNED` plus Python and the platform."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PINNED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def check_compatible(saved: dict[str, str], keys: tuple[str, ...] = ("mujoco", "jax")) -> list[str]:
    """Human-readable differences between ``saved`` versions and the running ones."""
    now = library_versions()
    return [
        f"{k}: saved {saved.get(k)} vs running {now.get(k)}"
        for k in keys
        if k in saved and saved.get(k) != now.get(k)
    ]


@functools.cache
def source_commit() -> str:
    """The git commit of the evorew source in use (``<sha>`` or ``<sha>-dirty`` when tracked
    files have changes), or ``""`` when it is not a git checkout or git is missing."""
    root = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() if out.returncode == 0 else ""

    try:
        # an installed package's folder may sit inside some other checkout (a venv in it)
        top = git("rev-parse", "--show-toplevel")
        if not top or Path(top).resolve() != root:
            return ""
        sha = git("rev-parse", "HEAD")
        if not sha:
            return ""
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{sha}-dirty" if dirty else sha


def version_text() -> str:
    """What ``evorew --version`` prints: evorew's version, then every version a run records
    (:func:`library_versions`) and the source commit when evorew runs from a git checkout."""
    versions = library_versions()
    lines = [f"evorew {versions.pop('evorew')}"]
    lines += [f"  {k:14s} {v}" for k, v in versions.items()]
    if commit := source_commit():
        lines.append(f"  {'commit':14s} {commit}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(version_text())
