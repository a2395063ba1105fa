"""``benchmarks/time_preference.py``: its snapshots of the training path."""

from __future__ import annotations

import sys

import jax
import numpy as np
import pytest

from evorew.ppo.checkpoint import Checkpoint
from tests.scripts import load_script


def _run(monkeypatch, *args):
    monkeypatch.setattr(sys, "argv", ["time_preference.py", *args])
    load_script("benchmarks/time_preference.py").main()


def test_snapshots_need_a_save_dir(monkeypatch):
    with pytest.raises(SystemExit, match="--snapshot-every needs --save-dir"):
        _run(monkeypatch, "--w-t", "10", "--w-e", "", "--seeds", "0", "--snapshot-every", "1")


@pytest.mark.slow
def test_a_two_update_run_writes_its_path(monkeypatch, tmp_path, capsys):
    steps = str(2 * 32 * 128)  # two updates of the default recipe
    _run(
        monkeypatch,
        "--w-t",
        "10",
        "--w-e",
        "",
        "--seeds",
        "0",
        "--steps",
        steps,
        "--snapshot-every",
        "1",
        "--threads",
        "2",
        "--save-dir",
        str(tmp_path),
    )
    assert sorted(p.name for p in (tmp_path / "path").iterdir()) == [
        "wt10.0-we0.5-s0-u0000.npz",
        "wt10.0-we0.5-s0-u0001.npz",
    ]
    last = Checkpoint.load(tmp_path / "path" / "wt10.0-we0.5-s0-u0001.npz")
    final = Checkpoint.load(tmp_path / "wt10.0-we0.5-s0.npz")
    assert last.meta["update"] == 1 and last.meta["env_steps"] == int(steps)
    for a, b in zip(jax.tree.leaves(last.params), jax.tree.leaves(final.params)):
        np.testing.assert_array_equal(a, b)
    assert " 10.0 | 0.50 |    0 |" in capsys.readouterr().out


def test_a_failing_policy_is_judged_against_the_passing_ones_return(capsys):
    tp = load_script("benchmarks/time_preference.py")
    out = {
        (1.0, 0.5, 0): {"achieved": 4, "return": 1.95},  # fails, earns more: the reward's choice
        (1.0, 0.5, 1): {"achieved": 8, "return": 1.85},
        (1.0, 0.5, 2): {"achieved": 9, "return": 1.80},
        (100.0, 0.5, 0): {"achieved": 10, "return": 7.80},
        (100.0, 0.5, 2): {"achieved": 5, "return": 5.73},  # fails, earns less: not learnt
        (10.0, 0.5, 0): {"achieved": 3, "return": 6.0},  # no passing seed: nothing to compare
    }
    tp.print_preference(out)
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "w_t 1, w_e 0.5: failing seed 0 returns 1.95, the best passing (seed 1) 1.85: "
        "the reward prefers it",
        "w_t 100, w_e 0.5: failing seed 2 returns 5.73, the best passing (seed 0) 7.80: "
        "a learning failure",
    ]
