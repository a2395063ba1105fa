"""``benchmarks/effort_lever.py``: where each policy of a run waits, and the effort it pays."""

from __future__ import annotations

import numpy as np
import pytest

from evorew.search.loop import run_grid
from tests.scripts import load_script

from ._helpers import fast_config


def test_each_policy_s_waiting_place_and_effort_are_read_from_its_episodes(tmp_path):
    bench = load_script("benchmarks/effort_lever.py")
    store = run_grid(fast_config("grid_z=[-1, 1]", "seeds=[0]", "population=4"), tmp_path / "r")
    df = bench.parked(store, tail_s=0.2)
    done = store.candidates().query("status == 'done'")
    assert sorted(df["candidate"]) == sorted(done["candidate"])
    row = df.iloc[0]
    recs = store.load_episodes(row["candidate"])
    n = int(round(0.2 / np.median(np.diff(recs[0].time))))
    assert row["x"] == pytest.approx(np.median([r.ee_pos[-n:, 0].mean() for r in recs]))
    assert row["tail_effort"] == pytest.approx(np.mean([r.effort[-n:].sum() for r in recs]))
    assert row["effort"] == pytest.approx(np.mean([r.effort.sum() for r in recs]))
    assert (df["tail_effort"] <= df["effort"] + 1e-12).all()  # a tail costs less than it all
