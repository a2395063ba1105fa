"""A small atlas run end to end on the real task and learner: train, SIGKILL mid-training,
resume to exactly the uninterrupted atlas, evaluate the 3 x 3 lattice, label, status, record,
report, the map, a chosen point, and export a point as a skill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from evorew.atlas.config import load_atlas_config
from evorew.atlas.run import CHECKPOINT, STATE, atlas_dir, load_atlas, metrics
from evorew.atlas.train import load_state, train_atlas
from evorew.cli import main
from evorew.ppo.checkpoint import Checkpoint
from evorew.search.store import RunStore

pytestmark = pytest.mark.slow

#: 16 updates of 4 simulations x 25 steps in a 2 s task with 8 particles, in segments of 2;
#: a 3 x 3 lattice of one evaluation episode per point.
TINY = [
    "eval_episodes=1",
    "task.n_particles=8",
    "task.episode_seconds=2.0",
    "ppo.envs_per_member=4",
    "ppo.rollout_steps=25",
    "ppo.minibatches=2",
    "ppo.epochs=1",
    "ppo.total_env_steps=1600",
    "atlas.lattice=3",
    "atlas.checkpoint_every=2",
    "atlas.scale_min_episodes=2",
    "physics_threads=1",
]


def _updates(path) -> int:
    try:
        return int(json.loads(_header(path))["update"])
    except (OSError, ValueError, KeyError):
        return 0


def _header(path) -> str:
    with np.load(path) as z:
        return z["__header__"].tobytes().decode()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The atlas run, killed with SIGKILL after its first segments, then resumed."""
    path = tmp_path_factory.mktemp("atlas") / "run"
    cmd = [sys.executable, "-m", "evorew.cli", "atlas", "--out", str(path), "--no-finish"]
    for o in TINY:
        cmd += ["--set", o]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    state = atlas_dir(path) / STATE
    deadline = time.monotonic() + 300
    while _updates(state) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, f"the run ended before the kill: {proc.stderr.read().decode()}"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = _updates(state)
    assert 2 <= killed_at < 16 and not (atlas_dir(path) / CHECKPOINT).exists()
    assert main(["resume", str(path), "--no-finish"]) == 0
    return path, killed_at


def test_a_killed_atlas_resumes_to_the_uninterrupted_atlas(run, tmp_path):
    path, killed_at = run
    m = metrics(path)
    assert m["update"].tolist() == list(range(16))  # every update once, none redone twice
    assert m["episodes"].sum() > 0 and np.isfinite(m["loss"]).all()
    config = load_atlas_config(None, TINY)
    from evorew.atlas.run import _make_env

    ref, ref_m = train_atlas(config, tmp_path / "state.npz", _make_env(config), verbose=False)
    got, box = load_atlas(path)
    assert got.obs_dim == ref.obs_dim and ref.meta == got.meta
    for a, b in zip(*(np.asarray(x, object) for x in ([ref.params], [got.params])), strict=True):
        import jax

        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_array_equal(x, y)
    cols = [c for c in ref_m.columns if c not in ("steps_per_s", "wall_s")]
    pd.testing.assert_frame_equal(ref_m[cols], m[cols])
    st = load_state(atlas_dir(path) / STATE, config, got.obs_dim, got.act_dim)
    assert st["update"] == 16 and st["scale"].count.sum() == m["episodes"].sum()


def test_the_lattice_is_evaluated_labelled_and_mapped(run, capsys):
    path, _ = run
    t = RunStore.open(path).candidates()
    assert len(t) == 9 and (t["status"] == "done").all() and (t["source"] == "atlas").all()
    assert sorted(zip(t["grid_i"], t["grid_j"])) == [(i, j) for i in range(3) for j in range(3)]
    assert (
        sorted(t["w_t"].unique()) == pytest.approx([1.0, 10.0, 100.0]) and t["baseline"].sum() == 1
    )
    ck = Checkpoint.load(RunStore.open(path).checkpoint_path("atlas_t00_e02"))
    assert ck.obs_dim == load_atlas(path)[0].obs_dim - 2
    assert ck.weights.tolist() == pytest.approx([10.0, 1.0, 1.0])
    assert len(RunStore.open(path).load_episodes("atlas_t00_e02")) == 1
    assert main(["status", str(path), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["mode"], s["done"], s["total"]) == ("atlas", 9, 9)
    assert main(["label", str(path)]) == 0
    labelled = RunStore.open(path).candidates()
    assert (labelled["label"] != "").all() and set(labelled["source"]) == {"atlas"}
    from evorew.atlas.finish import draw_map

    png, _ = draw_map(path)
    assert png.stat().st_size > 1000
    assert main(["record", str(path)]) == 0
    assert main(["report", str(path)]) == 0
    assert "Atlas: filled weight -> skill map" in (path / "report" / "report.md").read_text()


def test_a_chosen_point_is_added_and_exported_as_a_skill(run, tmp_path, capsys):
    path, _ = run
    assert main(["atlas", "point", str(path), "--w-t", "2.2", "--w-e", "0.3"]) == 0
    out = capsys.readouterr().out
    cid = out.split(":")[0]
    row = RunStore.open(path).candidates().set_index("candidate").loc[cid]
    assert (row["w_t"], row["w_e"], row["source"], row["status"]) == (2.2, 0.3, "atlas", "done")
    assert row["label"] != ""
    lib = tmp_path / "skills"
    args = ["skills", "export", str(path), "--out", str(lib), "--candidate", cid]
    assert main([*args, "--include-none"]) == 0
    (skill,) = [p for p in lib.iterdir() if p.is_dir() and not p.name.startswith(".")]
    card = json.loads((skill / "card.json").read_text())
    assert card["weights"]["w_t"] == pytest.approx(2.2)
    assert card["provenance"]["candidate"] == cid
    import evorew.skills

    loaded = evorew.skills.load(skill)
    obs = np.zeros((2, load_atlas(path)[0].obs_dim - 2), np.float32)
    assert loaded.policy(obs).shape == (2, load_atlas(path)[0].act_dim)
    assert main(["atlas", "point", str(path), "--w-t", "-1", "--w-e", "0.3"]) == 2
    assert "w_t must be > 0" in capsys.readouterr().err
