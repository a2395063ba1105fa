"""The skill library end to end on a tiny real (PPO) run: list, export, merge, load, play."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
import warnings

import numpy as np
import pytest

from evorew.cli import main
from evorew.config import load_config
from evorew.pipeline import finish_run
from evorew.pour.video import read_video
from evorew.search.config import SearchConfig
from evorew.search.loop import run_grid
from evorew.skills import SkillError, SkillMismatchWarning, export_skills, load
from evorew.skills.card import read_card
from tests.record.rrd_read import read_rrd

pytestmark = pytest.mark.slow

#: A 2 x 2 grid of tiny PPO trainings in a 2 s task: the demo's pipeline in ~20 s.
TINY = [
    "grid_z=[-1, 1]",
    "seeds=[0]",
    "population=4",
    "eval_episodes=1",
    "ppo.total_env_steps=512",
    "ppo.envs_per_member=4",
    "ppo.rollout_steps=64",
    "ppo.minibatches=2",
    "ppo.epochs=1",
    "task.n_particles=8",
    "task.episode_seconds=2.0",
]


@contextlib.contextmanager
def _umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("skills") / "tiny"
    with _umask(0o022):  # the usual umask, whatever the test process was started with
        run_grid(load_config(SearchConfig, None, TINY), path)
        finish_run(path)  # label, record, report: as grid/demo do
    return path


@pytest.fixture(scope="module")
def library(run, tmp_path_factory):
    lib = tmp_path_factory.mktemp("lib") / "skills"
    with _umask(0o022):
        assert main(["skills", "export", str(run), "--out", str(lib), "--include-none"]) == 0
    return lib


def test_a_fresh_library_and_its_run_are_readable_by_others(run, library):
    """Every file written for people to share gets the usual mode (0644 at umask 022), not
    the 0600 of a temp file: the library's video, recording, index, cards, checkpoints and
    storyboards, and the run's store, labels, report and recordings."""
    files = sorted(p for root in (library, run) for p in root.rglob("*") if p.is_file())
    names = {p.name for p in files}
    want = {"episode.mp4", "recording.rrd", "index.json", "card.json", "checkpoint.npz"}
    want |= {"storyboard.png", "candidates.parquet", "labels.parquet", "labels.json"}
    want |= {"run.json", "report.md", "report.html", "overview.rrd", "weight_map.png"}
    assert want <= names, want - names
    modes = {str(p): oct(stat.S_IMODE(p.stat().st_mode)) for p in files}
    assert {m for m in modes.values()} == {"0o644"}, modes


def test_skills_lists_labels_with_their_policies_best_first(run, capsys):
    assert main(["skills", str(run)]) == 0
    out = capsys.readouterr().out
    heading = out.splitlines()[0]
    assert "[none]" in heading and "4 policies" in heading  # a tiny budget learns no pour
    assert all(f"grid_t{i}_e{j}_s0" in out for i in (0, 1) for j in (0, 1))
    assert main(["skills", str(run), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["rank"] for r in rows] == [1, 2, 3, 4] and {"w_t", "poured_mean"} <= set(rows[0])


def test_export_writes_a_complete_validated_skill(run, library):
    (skill,) = [p for p in library.iterdir() if p.is_dir() and not p.name.startswith(".")]
    card = read_card(skill)
    meta = json.loads((run / "run.json").read_text())
    assert card["id"] == skill.name and card["label"] == "no policy"
    assert card["task"] == meta["config"]["task"] and card["provenance"]["run"] == str(run)
    assert card["provenance"]["commit"] == meta["commit"] and card["versions"]["mujoco"]
    index = json.loads((library / "index.json").read_text())
    assert [s["id"] for s in index["skills"]] == [skill.name]
    vmeta, frames = read_video(skill / card["files"]["video"])
    assert vmeta["size"] == (480, 360) and len(frames) == 50  # 2 s at 25 fps
    assert np.std(frames[0]) > 10  # a rendered scene, not a blank frame
    import matplotlib.image

    assert matplotlib.image.imread(skill / "storyboard.png").shape[:2] == (300, 1200)
    ents, _, _ = read_rrd(skill / card["files"]["recording"])
    cid = card["provenance"]["candidate"]
    assert f"/run/candidate/{cid}/episode/0/world/robot" in ents
    report = (run / "report" / "report.md").read_text()
    assert f"[{skill.name}](" in report and "## Skill library" in report
    assert '<a href="' in (run / "report" / "report.html").read_text()


def test_export_merges_without_clobbering(run, library, tmp_path):
    lib = tmp_path / "lib"
    shutil.copytree(library, lib)
    (lib / "notes").mkdir()
    (lib / "notes" / "mine.txt").write_text("keep me")
    first = sorted(p.name for p in lib.iterdir())
    stamp = {p.name: p.stat().st_mtime_ns for p in next(lib.glob("no-policy--*")).iterdir()}
    rep = export_skills(run, lib, include_none=True, per_label=2)
    assert len(rep.added) == 1 and len(rep.kept) == 1
    kept = lib / rep.kept[0]
    assert {p.name: p.stat().st_mtime_ns for p in kept.iterdir()} == stamp  # untouched
    assert (lib / "notes" / "mine.txt").read_text() == "keep me"
    assert set(first) < {p.name for p in lib.iterdir()}
    assert not list(lib.glob(".incoming-*"))
    index = json.loads((lib / "index.json").read_text())
    assert len(index["skills"]) == 2


def test_load_and_play(library, tmp_path, capsys):
    skill_dir = next(library.glob("no-policy--*"))
    skill = load(skill_dir)
    obs = np.zeros((3, skill.card["obs_dim"]), np.float32)
    act = skill.policy(obs)
    assert act.shape == (3, skill.card["act_dim"]) and np.all(np.abs(act) <= 1)
    video = tmp_path / "play.mp4"
    assert main(["play", str(skill_dir), "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert "poured" in out and "card" in out and f"wrote {video}" in out
    assert len(read_video(video)[1]) == 50  # one 2 s episode at 25 fps


def test_mismatched_or_damaged_skills_are_refused(library, tmp_path, capsys):
    skill_dir = tmp_path / "s"
    shutil.copytree(next(library.glob("no-policy--*")), skill_dir)
    card = json.loads((skill_dir / "card.json").read_text())
    bad = {**card, "versions": {**card["versions"], "mujoco": "0.0.1"}}
    (skill_dir / "card.json").write_text(json.dumps(bad))
    with pytest.raises(SkillError, match=r"mujoco: skill made with 0.0.1.*--allow-mismatch"):
        load(skill_dir)
    with pytest.warns(SkillMismatchWarning, match="mujoco"):
        load(skill_dir, allow_mismatch=True)
    assert main(["play", str(skill_dir)]) == 2
    assert "does not match this setup" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["play", str(skill_dir), "--allow-mismatch"]) == 0
    assert "warning: skill" in capsys.readouterr().err
    task = {**card["task"], "a_field_from_the_future": 1}
    (skill_dir / "card.json").write_text(json.dumps({**card, "task": task}))
    with pytest.raises(SkillError, match="another task definition"):
        load(skill_dir)
    (skill_dir / "card.json").write_text(json.dumps(card))
    (skill_dir / "checkpoint.npz").write_bytes(b"broken")
    with pytest.raises(SkillError, match="checksum"):
        load(skill_dir)
    (skill_dir / "card.json").write_text(json.dumps({k: v for k, v in card.items() if k != "seed"}))
    with pytest.raises(SkillError, match="lacks or mistypes seed"):
        load(skill_dir)
    with pytest.raises(SkillError, match="no skill folder"):
        load(tmp_path / "nope")


def test_fake_backend_runs_have_no_exportable_skills(tmp_path, capsys):
    from tests.search._helpers import fast_config

    run = tmp_path / "fake"
    run_grid(fast_config("grid_z=[0]", "seeds=[0]"), run)
    from evorew.pipeline import label_run

    label_run(run)
    assert main(["skills", "export", str(run), "--out", str(tmp_path / "lib")]) == 2
    assert "fake backend" in capsys.readouterr().err
    assert main(["skills", str(tmp_path / "missing")]) == 2
    assert "no run at" in capsys.readouterr().err
