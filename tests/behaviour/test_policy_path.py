"""``benchmarks/policy_path.py``: the rubric along a run's snapshots and of their average."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from evorew.ppo.config import POUR_BASELINE
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
BASELINE = ROOT / "assets" / "baseline_pour.npz"


def test_snapshots_are_found_per_member_and_ordered_by_update(tmp_path):
    bench = load_script("benchmarks/policy_path.py")
    path = tmp_path / "path"
    path.mkdir()
    for name in (
        "wt1.0-we0.5-s0-u0010.npz",
        "wt1.0-we0.5-s0-u0002.npz",
        "wt10.0-we0.5-s1-u0004.npz",
    ):
        (path / name).write_bytes(b"")
    (path / "notes.txt").write_text("not a snapshot")
    found = bench.snapshots(path)
    assert list(found) == ["wt1.0-we0.5-s0", "wt10.0-we0.5-s1"]
    assert [u for u, _ in found["wt1.0-we0.5-s0"]] == [2, 10]
    with pytest.raises(SystemExit, match="--snapshot-every"):
        bench.snapshots(tmp_path)


@pytest.mark.slow
def test_the_path_and_its_average_are_scored(tmp_path, monkeypatch, capsys):
    """Two copies of the shipped baseline as a run's path: each snapshot and their mean (the
    baseline itself) meet the rubric in the one episode asked for."""
    bench = load_script("benchmarks/policy_path.py")
    (tmp_path / "path").mkdir()
    for u in (5, 9):
        shutil.copy(BASELINE, tmp_path / "path" / f"wt10.0-we0.5-s0-u{u:04d}.npz")
    argv = [
        "policy_path.py",
        str(tmp_path),
        "--every",
        "1",
        "--average-from",
        "0",
        "--episodes",
        "1",
    ]
    monkeypatch.setattr(sys, "argv", argv)
    bench.main()
    out = capsys.readouterr().out
    assert "wt10.0-we0.5-s0: 2 snapshots, updates 5-9" in out
    rows = [ln for ln in out.splitlines() if ln.strip().startswith(("update", "mean from"))]
    assert len(rows) == 3 and all("1/1" in r for r in rows), out


def test_the_averages_start_where_the_runs_anneal_does_unless_told():
    bench = load_script("benchmarks/policy_path.py")
    assert bench.average_starts(None, POUR_BASELINE) == [234, 331]
    assert bench.average_starts("10,20", POUR_BASELINE) == [10, 20]
    assert bench.average_starts("", POUR_BASELINE) == []
