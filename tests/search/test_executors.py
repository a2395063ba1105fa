"""run_chunk: lockstep training, per-candidate failure isolation, picklable results."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from evorew.search.backends import FakeBackend
from evorew.search.executors import CandidateJob, LocalExecutor, run_chunk
from evorew.search.loop import settings_of

from ._helpers import fast_config


def _jobs(n: int, fraction: float = 1.0) -> list[CandidateJob]:
    return [
        CandidateJob(f"c{i}", (10.0, 2.0 + i, 0.5), seed=i, train_fraction=fraction)
        for i in range(n)
    ]


def test_chunk_results_in_order_with_failures_isolated():
    settings = settings_of(fast_config("fake.fail=['c1']", "fake.diverge=['c2']"))
    res = run_chunk(_jobs(4), settings)
    assert [r.candidate for r in res] == ["c0", "c1", "c2", "c3"]
    assert [r.status for r in res] == ["done", "failed", "failed", "done"]
    assert "training failed: RuntimeError: fake training failure of c1" in res[1].reason
    assert "physics diverged in 8 of 16 training episodes" in res[2].reason
    done = res[0]
    assert len(done.episodes) == 2 and len(done.features) == 2
    assert done.summary["train_env_steps"] == 1024 and np.isfinite(done.summary["poured_mean"])
    back = pickle.loads(pickle.dumps(res))  # what Ray ships back to the driver
    assert back[0].checkpoint == done.checkpoint and back[0].episodes == done.episodes
    lenient = dataclasses.replace(settings, max_diverged_share=0.6)
    assert run_chunk(_jobs(3), lenient)[2].status == "done"


def test_same_jobs_same_results_and_fraction_must_match():
    settings = settings_of(fast_config())
    a, b = run_chunk(_jobs(2), settings), run_chunk(_jobs(2), settings)
    assert [r.episodes for r in a] == [r.episodes for r in b]
    with pytest.raises(ValueError, match="share train_fraction"):
        run_chunk(_jobs(1) + _jobs(1, 0.5), settings)
    ex = LocalExecutor()
    h = ex.submit(_jobs(1), settings)
    handle, res = ex.wait([h])
    assert handle is h and res[0].episodes == a[0].episodes


class _BadEval(FakeBackend):
    def evaluate(self, job, checkpoint, settings, deterministic=True):
        if job.candidate == "c0":
            raise FloatingPointError("boom")
        recs = super().evaluate(job, checkpoint, settings, deterministic)
        warn = ("physics diverged at t=0.10 s; the simulation was reset",)
        return [dataclasses.replace(recs[0], warnings=warn)] + recs[1:]


class _Short(FakeBackend):
    def train(self, jobs, settings):
        return super().train(jobs, settings)[:-1]


def test_evaluation_errors_and_diverged_episodes_fail_the_candidate():
    settings = settings_of(fast_config())
    res = run_chunk(_jobs(2), settings, backend=_BadEval())
    assert res[0].status == "failed" and "evaluation failed: FloatingPointError: boom" in (
        res[0].reason
    )
    assert res[1].status == "failed" and "diverged in 1 of 2 evaluation" in res[1].reason
    res = run_chunk(_jobs(2), settings, backend=_Short())
    assert all(r.status == "failed" and "backend returned" in r.reason for r in res)


def test_the_noise_check_fills_its_columns_and_can_be_turned_off(tmp_path):
    from evorew.search.loop import run_grid

    on = run_grid(fast_config(), tmp_path / "on").candidates()
    off = run_grid(fast_config("noise_check=false"), tmp_path / "off").candidates()
    cols = ["sampled_poured_mean", "sampled_return_mean"]
    assert on[cols].notna().all().all() and off[cols].isna().all().all()
    assert on["eval_return_mean"].notna().all()
    np.testing.assert_allclose(on["eval_return_mean"], off["eval_return_mean"])
    with pytest.raises(ValueError, match="noise_check must be true or false"):
        fast_config("noise_check=2")
