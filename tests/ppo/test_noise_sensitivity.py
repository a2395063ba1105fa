"""``benchmarks/noise_sensitivity.py``: a checkpoint's policy sampled at a chosen std, and the
benchmark's rows on the shipped baseline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evorew.ppo.checkpoint import Checkpoint
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
BASELINE = ROOT / "assets" / "baseline_pour.npz"


def _bench():
    return load_script("benchmarks/noise_sensitivity.py")


def test_a_policy_sampled_at_a_set_std_scatters_by_that_std_around_its_mean():
    ck = Checkpoint.load(BASELINE)
    obs = np.zeros((4096, ck.obs_dim), np.float32)
    mean = ck.policy()(obs)
    assert np.all(np.abs(mean) < 0.9)  # away from the clip, so the scatter is the std's
    for log_std in (-3.0, -2.0):
        noisy = _bench().with_log_std(ck, log_std)
        a = noisy.policy(deterministic=False, seed=1)(obs)
        sd = (a - mean).std(axis=0)
        np.testing.assert_allclose(sd, np.exp(log_std), rtol=0.1)
        assert abs((a - mean).mean()) < 0.2 * np.exp(log_std)
        # the checkpoint itself is untouched
        np.testing.assert_array_equal(ck.policy()(obs), mean)


@pytest.mark.slow
def test_the_benchmark_prints_one_row_per_std_and_refuses_a_missing_file(capsys, tmp_path):
    bench = _bench()
    assert bench.main([str(BASELINE), "--episodes", "2", "--log-stds=-3.0"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("baseline_pour |")]
    assert [r.split("|")[1].strip() for r in rows] == ["mean", "-3.0"]
    assert all("/2 |" in r for r in rows)
    for r in rows:  # where the liquid ends: glass / container / rim / spilled, shares summing to 1
        shares = [float(v) for v in r.split("|")[4].split("/")]
        assert len(shares) == 4 and sum(shares) == pytest.approx(1.0, abs=0.02)
        assert shares[1] > 0.5  # the baseline pours most of it into the container
        # and from inside the walls (+-6.5 cm): its lip, x and y relative to the centre
        lip = [float(v.split("(")[0]) for v in r.split("|")[5].split(",")]
        assert len(lip) == 2 and all(abs(v) < 6.5 for v in lip), r
        # the effort of an episode: what holding the arm still at home costs is ~3.4
        assert 1.0 < float(r.split("|")[-1]) < 6.0, r
    with pytest.raises(SystemExit, match="no checkpoint at"):
        bench.main([str(tmp_path / "missing.npz")])
