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
        sha = git("rev-parse", "HEAD")
        if not sha:
            return ""
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{sha}-dirty" if dirty else sha


if __name__ == "__main__":
    for k, v in library_versions().items():
        print(f"{k:14s} {v}")
