"""A grid run whose chunk is killed with SIGKILL mid-training goes on from the chunk's saved
training state, not from its first update, and ends with the table of a run never stopped
(``ChunkSettings.train_state_dir``, :mod:`evorew.ppo.train_state`)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from evorew.config import load_config
from evorew.ppo import train_state
from evorew.search.cli import main as cli_main
from evorew.search.config import SearchConfig
from evorew.search.loop import resume, run_grid
from evorew.search.store import RunStore

from ._helpers import comparable

pytestmark = pytest.mark.slow

#: Two chunks of one real PPO member each, 20-step episodes and 10-step rollouts, so that
#: every second update ends at an episode start and saves; 120 updates keep a chunk in training for
#: long enough to be killed in it.
SETTINGS = [
    "grid_z=[-1, 1]",
    "sigma_e=0",
    "seeds=[0]",
    "population=1",
    "eval_episodes=1",
    "noise_check=false",
    "ppo.envs_per_member=2",
    "ppo.rollout_steps=10",
    "ppo.minibatches=1",
    "ppo.epochs=1",
    "ppo.total_env_steps=2400",
    "ppo.actor_hidden=[8]",
    "ppo.critic_hidden=[8]",
    "task.n_particles=6",
    "task.episode_seconds=0.8",
    "physics_threads=1",
]


def _saved_update(folder) -> int | None:
    """The update of the newest readable training state in ``folder``, or None."""
    for path in sorted(folder.glob("chunk-*.npz")):
        if (head := train_state.peek(path)) is not None:
            return head["update"]
    return None


def test_a_chunk_killed_mid_training_resumes_from_its_saved_state(tmp_path, monkeypatch, capsys):
    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "evorew.search.cli", "grid", "--out", str(run)]
    for o in SETTINGS:
        cmd += ["--set", o]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        u = _saved_update(run / "train_state")
        if u is not None and u >= 20:
            break
        time.sleep(0.01)
    assert proc.poll() is None, f"run ended before the kill: {proc.stderr.read().decode()}"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    killed_at = _saved_update(run / "train_state")
    assert killed_at is not None and 20 <= killed_at < 119
    assert (RunStore.open(run).candidates()["status"] != "done").any()
    assert cli_main(["status", str(run)]) == 0
    assert f"after update {killed_at + 1} of 120 (a resume goes on from there)" in (
        capsys.readouterr().out
    )
    # had the chunk been lost with its Ray worker, its member would be failed, and its state
    # is where --retry-failed goes on from: status says which candidates a state trains, and so
    store = RunStore.open(run)
    cid = store.candidates().query("status == 'running'")["candidate"].iloc[0]
    store.update_many({cid: {"status": "failed", "reason": "ray task failed: WorkerCrashedError"}})
    assert cli_main(["status", str(run)]) == 0
    assert (
        f"[{cid}] after update {killed_at + 1} of 120 (lost with its worker or Ray: a resume "
        "with --retry-failed goes on from there)"
    ) in capsys.readouterr().out
    store.update_many({cid: {"status": "running", "reason": ""}})

    loaded = []
    real_load = train_state.load

    def spy(*args, **kwargs):
        ts = real_load(*args, **kwargs)
        loaded.append(ts.update)
        return ts

    monkeypatch.setattr(train_state, "load", spy)
    resumed = resume(run)
    assert loaded and loaded[0] >= killed_at  # the killed chunk went on from its state
    assert not (run / "train_state").exists()  # dropped once every chunk is stored

    ref = run_grid(load_config(SearchConfig, None, SETTINGS), tmp_path / "ref")
    a, b = resumed.candidates(), ref.candidates()
    assert (a["status"] == "done").all()
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    for cid in a["candidate"]:
        timing = ["steps_per_s", "wall_s", "rollout_s", "physics_s", "learn_s"]
        ma, mb = resumed.load_metrics(cid), ref.load_metrics(cid)
        pd.testing.assert_frame_equal(ma.drop(columns=timing), mb.drop(columns=timing))
        assert len(ma) == 120
