"""``benchmarks/time_preference.py``: its snapshots of the training path, and fine-tuning a
finished run's policies on."""

from __future__ import annotations

import sys

import jax
import numpy as np
import pytest

from evorew.ppo.checkpoint import Checkpoint
from tests.scripts import load_script


def _run(monkeypatch, *args):
    monkeypatch.setattr(sys, "argv", ["time_preference.py", *map(str, args)])
    load_script("benchmarks/time_preference.py").main()


def test_snapshots_need_a_save_dir(monkeypatch):
    with pytest.raises(SystemExit, match="--snapshot-every needs --save-dir"):
        _run(monkeypatch, "--w-t", "10", "--w-e", "", "--seeds", "0", "--snapshot-every", "1")


class _Stop(Exception):
    pass


def test_init_dir_fine_tunes_each_member_from_its_own_policy(monkeypatch, tmp_path):
    import evorew.ppo.train

    names = ["wt10.0-we0.0-s0.npz", "wt10.0-we0.0-s1.npz", "wt10.0-we1.0-s0.npz"]
    names.append("wt10.0-we1.0-s1.npz")
    for name in names:
        (tmp_path / name).write_bytes(b"")
    monkeypatch.setattr(Checkpoint, "load", staticmethod(lambda path: path.name))
    seen = {}

    def train(make_env, weights, seeds, cfg, init=None, **kw):
        seen.update(weights=weights[:, 2].tolist(), seeds=seeds, init=init)
        raise _Stop

    monkeypatch.setattr(evorew.ppo.train, "train_population", train)
    with pytest.raises(_Stop):
        _run(monkeypatch, "--w-t", "", "--w-e", "0,1", "--seeds", "0,1", "--init-dir", tmp_path)
    assert seen["weights"] == [0.0, 0.0, 1.0, 1.0] and seen["seeds"] == [0, 1, 0, 1]
    assert seen["init"] == names


def test_init_dir_names_the_policy_it_lacks(monkeypatch, tmp_path):
    (tmp_path / "wt10.0-we0.0-s0.npz").write_bytes(b"")
    with pytest.raises(SystemExit, match=r"no policy for .*wt10\.0-we1\.0-s0\.npz"):
        _run(monkeypatch, "--w-t", "", "--w-e", "0,1", "--seeds", "0", "--init-dir", str(tmp_path))


def test_init_from_and_init_dir_exclude_each_other(monkeypatch, tmp_path):
    with pytest.raises(SystemExit, match="not both"):
        _run(monkeypatch, "--init-from", "a.npz", "--init-dir", str(tmp_path))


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

    def policy(achieved, returns, accuracy_term=8.0):
        mean = float(np.mean(returns))
        return {
            "achieved": achieved,
            "episodes": 10,
            "return": mean,
            "returns": returns,
            "accuracy_term": accuracy_term,
        }

    out = {
        # fails and earns more in every episode: ranked above
        (1.0, 0.5, 0): policy(4, [2.0, 1.9, 2.1, 2.0], accuracy_term=7.9),
        (1.0, 0.5, 1): policy(8, [1.8, 1.7, 1.9, 1.8]),
        (1.0, 0.5, 2): policy(9, [1.7, 1.7, 1.8, 1.7]),
        # more on average, but not episode by episode
        (1.0, 0.5, 3): policy(2, [2.8, 0.8, 2.9, 0.9]),
        (100.0, 0.5, 0): policy(10, [7.8, 7.7, 7.9, 7.8]),
        (100.0, 0.5, 2): policy(5, [5.7, 5.6, 5.8, 5.9]),  # fails, earns less: not learnt
        (10.0, 0.5, 0): policy(3, [6.0, 6.1, 6.0, 6.0]),  # no passing seed: nothing to compare
    }
    tp.print_preference(out)
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(": ")[-1] for line in lines] == [
        "the reward ranks it above",
        "the reward cannot tell them apart",
        "a learning failure",
    ]
    assert lines[0].startswith("w_t 1, w_e 0.5: failing seed 0 returns 2.00, the best passing")
    assert "(seed 1) 1.80; paired difference +0.20 +- 0.00 (accuracy term -0.10," in lines[0]
    assert "effort term +0.30)" in lines[0]
    assert lines[2].startswith("w_t 100, w_e 0.5: failing seed 2")


def test_the_bars_pair_the_parked_glass_over_the_same_episodes(capsys):
    tp = load_script("benchmarks/time_preference.py")

    def policy(ttt, stream, park_xs, effort=3.0, achieved=10):
        return {
            "achieved": achieved,
            "episodes": 10,
            "ttt": ttt,
            "stream": stream,
            "effort": effort,
            "park_x": float(np.mean(park_xs)),
            "park_z": 0.0,
            "park_xs": park_xs,
        }

    home = [0.01, -0.01, 0.02, 0.00]
    out = {
        (1.0, 0.5, 0): policy(1.2, 0.6, home),
        (10.0, 0.5, 0): policy(1.3, 0.7, home),
        (100.0, 0.5, 0): policy(2.9, 2.2, home, achieved=7),
        (10.0, 0.0, 0): policy(1.4, 0.8, home, effort=3.3),
        (10.0, 1.0, 0): policy(1.4, 0.8, [x - 0.04 for x in home], effort=2.2),
        (10.0, 0.0, 1): policy(1.4, 0.8, home),  # seed 1 has no w_e = 1: no pair
    }
    tp.print_bars(out)
    text = capsys.readouterr().out
    assert "w_t = 100.0 over w_t = 1.0: 3.67 x" in text
    assert "seed 0: time to target by w_t [1.0, 10.0, 100.0]: [1.2 1.3 2.9] ordered: True" in text
    assert "rubric >= 8/10: False" in text
    assert (
        "(1.50 x)" in text and "reach w_e=1.0 less w_e=0.0 -4.00 +- 0.00 cm over 4 paired" in text
    )
    assert "seed 1: effort" not in text and "seed 1: time" not in text

    # around the paper_repro grid's centre: the w_e pair is read at the given baseline w_t
    out = {
        (31.6, 0.0, 0): policy(1.9, 1.1, home, effort=3.0),
        (31.6, 1.0, 0): policy(1.8, 1.0, [x - 0.02 for x in home], effort=2.0),
        (10.0, 0.0, 0): policy(1.4, 0.8, home, effort=9.0),
    }
    tp.print_bars(out, tp.RewardWeights(w_t=31.6))
    text = capsys.readouterr().out
    assert "seed 0: effort w_e=0.0: 3.00, w_e=1.0: 2.00 (1.50 x)" in text
    assert "reach w_e=1.0 less w_e=0.0 -2.00 +- 0.00 cm" in text
