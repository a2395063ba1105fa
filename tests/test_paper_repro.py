"""paper_repro/run.py: the profiles, the smoke profile end to end, resuming a killed run."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from evorew.config import load_config, to_dict
from evorew.pour.config import TaskConfig
from evorew.reward import RewardWeights
from evorew.search.config import SearchConfig
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "paper_repro" / "run.py"


def _module():
    return load_script(SCRIPT, "paper_repro_run")


def _cmd(out: Path, *overrides: str, profile: str = "smoke") -> list[str]:
    cmd = [sys.executable, str(SCRIPT), "--profile", profile, "--out", str(out)]
    for o in overrides:
        cmd += ["--set", o]
    return cmd


def test_profiles_are_the_papers_experiment_at_three_scales():
    cfg = {
        p: load_config(SearchConfig, ROOT / "paper_repro/profiles" / f"{p}.toml")
        for p in ("smoke", "quick", "paper")
    }
    assert len(cfg["smoke"].grid_z) == 2 and cfg["smoke"].seeds == (0,)
    assert cfg["smoke"].eval_episodes == 2
    assert len(cfg["quick"].grid_z) == 5 and len(cfg["quick"].seeds) == 1
    paper = cfg["paper"]
    assert paper.grid_z == (-2.0, -1.0, 0.0, 1.0, 2.0) and paper.seeds == (0, 1, 2)
    assert paper.eval_episodes == 10 and paper.ppo == SearchConfig().ppo  # the baseline PPO
    assert paper.task == SearchConfig().task
    # the grid is centred where the reward's optimum moves both ways (w_t 3.2-316 s, the
    # profiles' comment): the library's baseline w_t, 10 s, sits where the optimum is flat
    assert paper.baseline == RewardWeights(w_t=31.6227766) == cfg["quick"].baseline
    # quick is one seed of the paper's experiment at the paper's budget (at half of it, 23 of
    # 25 policies underfilled); smoke is a tiny budget
    assert cfg["quick"].ppo == paper.ppo and cfg["quick"].seeds == (paper.seeds[0],)
    assert cfg["smoke"].ppo.total_env_steps < paper.ppo.total_env_steps
    assert cfg["quick"].chunk < cfg["quick"].population  # a stopped run keeps finished chunks
    for p in cfg:  # every profile runs the default task: upright start
        assert cfg[p].task == TaskConfig()
        assert cfg[p].task.init_tilt == 0.0


def test_bad_profile_and_bad_key_are_clear_errors(tmp_path, capsys):
    run = _module()
    assert run.main(["--profile", "nope", "--out", str(tmp_path / "a")]) == 2
    assert "no profile 'nope'" in capsys.readouterr().err
    assert run.main(["--out", str(tmp_path / "b"), "--set", "ppo.total_env_step=5"]) == 2
    assert "ppo.total_env_step" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.slow
def test_resume_keeps_the_config_but_may_extend_the_budget(tmp_path, capsys):
    run = _module()
    out = tmp_path / "run"
    fake = ["backend=fake", "fake.steps=24", "population=1"]
    args = ["--out", str(out)] + [a for o in fake for a in ("--set", o)]
    assert run.main([*args, "--set", "budget.max_trainings=2"]) == 0
    table = pd.read_parquet(out / "candidates.parquet")
    assert sorted(table["status"]) == ["done", "done", "pending", "pending"]
    assert run.main(["--out", str(out), "--set", "seeds=[5]"]) == 2
    assert "(seeds differ)" in capsys.readouterr().err
    assert run.main(["--out", str(out), "--profile", "paper"]) == 2  # not what it started with
    assert "grid_z" in capsys.readouterr().err
    assert run.main(["--out", str(out), "--set", "budget.max_trainings=0"]) == 0
    assert "resuming" in capsys.readouterr().out
    assert (pd.read_parquet(out / "candidates.parquet")["status"] == "done").all()


@pytest.mark.slow
def test_smoke_profile_end_to_end(tmp_path):
    out = tmp_path / "smoke"
    # the smoke profile with a smaller PPO budget, to keep CI's CPU time down
    proc = subprocess.run(
        _cmd(out, "ppo.total_env_steps=1024"), capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Comparison with the paper" in proc.stdout and "paper (of 25)" in proc.stdout

    cands = pd.read_parquet(out / "candidates.parquet")
    assert len(cands) == 4 and (cands["status"] == "done").all()
    assert (cands["label"] != "").all()
    assert cands["label_class"].isin(["original", "other", "none"]).all()
    assert len(pd.read_parquet(out / "labels.parquet")) == 4 * 2  # 2 episodes per policy

    report = (out / "report" / "report.md").read_text()
    assert "| class | run | run % | paper (of 25) | paper % | paper scaled to 4 |" in report
    for klass, paper in (("original", 16), ("other", 4), ("none", 5)):
        n = int((cands["label_class"] == klass).sum())
        row = f"| {klass} | {n} | {100 * n / 4:.4g} | {paper} | {100 * paper / 25:.4g} | "
        assert row + f"{paper * 4 / 25:.4g} |" in report
    assert "Fast vs slow pour" in report and "figures/weight_map.png" in report
    assert (out / "report" / "figures" / "weight_map.png").is_file()
    html = (out / "report" / "report.html").read_text()
    # the gallery: one tile per policy, its storyboard rendered from the task
    assert html.count('<div class="tile"') == 4 == len(list(out.glob("report/figures/tile_*.png")))
    assert "## Seeds against weights" in report and "## Findings next to the paper's" in report
    assert "| physics |" in report and "| learner |" in report  # where the time went

    rrd = {p.name for p in (out / "recordings").glob("*.rrd")}
    assert "overview.rrd" in rrd and len(rrd) == 1 + len(cands)


def _done(run: Path) -> int:
    try:
        return int((pd.read_parquet(run / "candidates.parquet")["status"] == "done").sum())
    except (OSError, ValueError):
        return 0


@pytest.mark.slow
def test_killed_run_resumes_with_the_same_command(tmp_path):
    out = tmp_path / "run"
    cmd = _cmd(out, "backend=fake", "fake.steps=24", "population=1", "fake.delay_s=0.4")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while _done(out) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, f"run ended before the kill: {proc.stderr.read().decode()}"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = pd.read_parquet(out / "candidates.parquet")
    kept = before.loc[before["status"] == "done", "candidate"].tolist()
    assert 1 <= len(kept) < 4 and not (out / "report").exists()
    stamps = {c: (out / "candidates" / c / "checkpoint.npz").stat().st_mtime_ns for c in kept}

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "resuming" in again.stdout
    after = pd.read_parquet(out / "candidates.parquet")
    assert (after["status"] == "done").all() and (after["label"] != "").all()
    for c in kept:  # finished before the kill: kept, not retrained
        assert (out / "candidates" / c / "checkpoint.npz").stat().st_mtime_ns == stamps[c]
    assert "paper (of 25)" in (out / "report" / "report.md").read_text()


@pytest.mark.slow
def test_resume_may_move_a_run_onto_ray(tmp_path, capsys):
    pytest.importorskip("ray")
    run = _module()
    out = tmp_path / "run"
    fake = ["backend=fake", "fake.steps=24", "population=1", "budget.max_trainings=1"]
    assert run.main(["--out", str(out)] + [a for o in fake for a in ("--set", o)]) == 0
    args = ["--out", str(out), "--executor", "ray", "--set", "budget.max_trainings=0"]
    assert run.main(args) == 0
    assert (pd.read_parquet(out / "candidates.parquet")["status"] == "done").all()


@pytest.mark.slow
def test_failed_policies_are_trained_again_only_when_asked(tmp_path, capsys):
    from evorew.search.store import RunStore

    run = _module()
    out = tmp_path / "run"
    fake = ["backend=fake", "fake.steps=24", "population=1", "budget.max_trainings=2"]
    assert run.main(["--out", str(out)] + [a for o in fake for a in ("--set", o)]) == 0
    done = pd.read_parquet(out / "candidates.parquet")
    lost = done.loc[done["status"] == "done", "candidate"].iloc[0]
    reason = "ray task failed (submitted 3 times): LocalRayletDiedError"
    RunStore.open(out).update_many({lost: {"status": "failed", "reason": reason}}, save_rows=True)
    args = ["--out", str(out), "--set", "budget.max_trainings=0"]
    assert run.main(args) == 0
    table = pd.read_parquet(out / "candidates.parquet").set_index("candidate")
    assert table.at[lost, "status"] == "failed"  # kept: it may fail for its own reasons
    assert run.main([*args, "--retry-failed"]) == 0
    again = pd.read_parquet(out / "candidates.parquet")
    assert (again["status"] == "done").all()
    pd.testing.assert_series_equal(
        again.set_index("candidate").loc[lost, ["final_return", "poured_mean"]],
        done.set_index("candidate").loc[lost, ["final_return", "poured_mean"]],
    )  # the same seeds, the same policy
    assert run.main(["--out", str(tmp_path / "new"), "--retry-failed"]) == 2
    assert "--retry-failed resumes a run" in capsys.readouterr().err


RESULTS = ROOT / "paper_repro" / "results"
QUICK = RESULTS / "quick"
#: The committed exports whose findings are recomputed here (each skipped until committed).
EXPORTS = ("quick", "quick-old-task", "paper")


def _script(name: str):
    return load_script(f"paper_repro/{name}.py", f"paper_repro_{name}")


def _export_module():
    return _script("export")


def _same(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return (a != a and b != b) or abs(a - b) < 1e-9
    return a == b


@pytest.mark.parametrize("name", EXPORTS)
def test_a_committed_result_agrees_with_its_tables_and_report(name):
    """A committed result (paper_repro/export.py) is consistent: its findings are what its
    tables say (recomputed here from the CSVs), and its report's and README's counts are the
    labels' counts."""
    import json

    folder = RESULTS / name
    if not (folder / "findings.json").is_file():
        pytest.skip(f"no committed {name} result")
    export = _export_module()
    cands = pd.read_csv(folder / "candidates.csv")
    episodes = pd.read_csv(folder / "episodes.csv")
    saved = json.loads((folder / "findings.json").read_text())
    again = export.findings(cands, episodes=episodes)
    for key in again:
        assert _same(again[key], saved[key]), key
    n_seeds = cands["seed"].nunique()
    assert len(cands) == 25 * n_seeds  # the 5 x 5 grid, whichever scale spread its w_t
    assert cands["w_t"].round(6).nunique() == 5 and cands["w_e"].round(6).nunique() == 5
    assert n_seeds == (3 if name == "paper" else 1)
    done = cands[cands["status"] == "done"]
    assert set(episodes["candidate"]) == set(done["candidate"])
    # every policy's label is its episodes' majority label
    majority = episodes.groupby("candidate")["label"].agg(lambda s: s.value_counts().index[0])
    for cid, label in done.set_index("candidate")["label"].items():
        assert label == majority[cid] or (episodes["candidate"] == cid).sum() % 2 == 0, cid
    report = (folder / "report.md").read_text()
    for klass, n in saved["class_counts"].items():
        assert f"| {klass} | {n} |" in report, klass
    assert (folder / "figures" / "weight_map.png").is_file()
    readme = (folder / "README.md").read_text()
    assert saved["provenance"]["commit"] in readme and "command:" in readme
    for sl in saved["provenance"]["slices"]:  # every slice of the run, in the README
        assert f"`{sl['command']}`" in readme and f"`{sl['commit']}`" in readme

    # seeds against weights, recomputed independently of evorew.record.paper
    s = saved["seeds_against_weights"]
    key = done["w_t"].round(6).astype(str) + "/" + done["w_e"].round(6).astype(str)
    per = done.groupby(key)["label"]
    assert s["configurations"] == 25 and s["seeds_per_configuration"] == [n_seeds]
    assert s["share_configurations_all_agree"] == pytest.approx((per.nunique() == 1).mean())
    assert s["class_counts_by_policy"] == {
        k: int((done["label_class"] == k).sum()) for k in ("original", "other", "none")
    }
    assert sum(s["class_counts_by_configuration"].values()) == 25
    heading = "## Seeds against weights"
    assert heading in report and heading in readme
    bc = s["class_counts_by_configuration"]
    for k in bc:
        row = f"| {k} | {bc[k]} | {s['class_counts_by_policy'][k]} |"
        assert row in report and row in readme, row

    # the findings next to the paper's
    f = saved["paper_findings"]
    original = done[done["label_class"] == "original"]
    ok = original["time_to_target_mean"].notna()
    rho = original.loc[ok, "w_t"].corr(original.loc[ok, "time_to_target_mean"], method="spearman")
    if ok.sum() < 3:  # two points always rank-correlate +-1: the finding says n/a
        rho = float("nan")
    assert _same(f["spearman_w_t_time_to_target"]["pooled"], float(rho))
    effort = episodes.groupby("candidate")["mean_effort"].mean()
    eff = done.set_index("candidate")["w_e"].to_frame().join(effort)
    rho_e = eff["w_e"].corr(eff["mean_effort"], method="spearman")
    assert _same(f["spearman_w_e_effort"]["pooled"], float(rho_e))
    for skill, o in f["other_skills"].items():
        held = done[done["label"].str.startswith(skill)]
        assert o["appears"] == bool(len(held)) and len(o["policies"]) == len(held)
    for kind in ("fast", "slow"):
        m = original[original["label"].str.startswith(kind)]["time_to_target_mean"].dropna()
        assert _same(f["pour_times"][kind]["median_s"], float(m.median()) if len(m) else math.nan)
    assert "## Findings next to the paper's" in report
    assert (folder / "report.html").is_file() and "<h1>" in (folder / "report.html").read_text()
    assert "## Where the wall time went" in readme


def test_estimate_projects_the_paper_profile_from_the_quick_result():
    run = _module()
    config = run.build_config("paper", [])
    e = run.estimate(config, QUICK)
    cands = pd.read_csv(QUICK / "candidates.csv")
    per_step = cands["train_seconds"].sum() / cands["train_env_steps"].sum()
    assert e["policies"] == 75 and e["env_steps_per_policy"] == config.ppo.total_env_steps
    assert e["train_s"] == pytest.approx(75 * config.ppo.total_env_steps * per_step)
    per_episode = cands["eval_seconds"].sum() / 250  # 25 policies x 10 episodes
    assert e["eval_s"] == pytest.approx(75 * 10 * per_episode)
    assert e["total_s"] == pytest.approx(e["train_s"] + e["eval_s"])
    # the local executor trains one chunk at a time: the wall time is the chunks' sum
    assert (e["chunks"], e["chunks_at_once"], e["waves"]) == (15, 1, 15)
    assert e["wall_s"] == pytest.approx(e["total_s"])
    text = run.estimate_text(e)
    assert "75 policies" in text and f"{e['total_s'] / 3600:.2f} h" in text

    import json

    task = json.loads((QUICK / "findings.json").read_text())["provenance"]["task"]
    ref = to_dict(config.task)
    differs = [k for k in set(task) | set(ref) if task.get(k) != ref.get(k)]
    assert (e["task_differs"] != []) == bool(differs)  # the quick result predates the task
    assert ("warning: measured on another task" in text) == bool(differs)


def test_estimate_runs_chunks_side_by_side_as_the_executor_would():
    """A local Ray of 2 CPUs at 1 per task trains two chunks at once; the quick profile's 5
    chunks then take 3 waves of the measured chunk's time."""
    run = _module()
    quick = run.build_config("quick", ["ray_cpus_per_task=1"], executor="ray")
    assert run.chunks_at_once(quick) == 2
    e = run.estimate(quick, QUICK)
    assert (e["chunks"], e["waves"]) == (5, 3)
    assert e["wall_s"] == pytest.approx(3 / 5 * e["total_s"]) == pytest.approx(3 * e["chunk_s"])
    assert "2 at once (3 waves)" in run.estimate_text(e)
    # max_in_flight caps it, a cluster's size is not known, and an explicit count wins
    capped = run.build_config("quick", ["ray_cpus_per_task=1", "max_in_flight=1"], "ray")
    assert run.chunks_at_once(capped) == 1
    cluster = run.build_config("quick", [], "ray", "10.0.0.1:6379")
    assert run.chunks_at_once(cluster) == 1
    assert run.estimate(cluster, QUICK, concurrent=5)["waves"] == 1
    with pytest.raises(ValueError, match="chunks at once must be >= 1"):
        run.estimate(quick, QUICK, concurrent=0)


def test_estimate_cli_and_its_errors(tmp_path, capsys):
    run = _module()
    assert run.main(["--estimate", str(QUICK), "--profile", "paper"]) == 0
    assert "projected from" in capsys.readouterr().out
    assert run.main(["--estimate", str(QUICK), "--profile", "paper", "--concurrent", "3"]) == 0
    assert "3 at once (5 waves)" in capsys.readouterr().out
    assert run.main(["--estimate", str(tmp_path)]) == 2
    assert "neither candidates.parquet nor candidates.csv" in capsys.readouterr().err
    assert run.main([]) == 2 and "--out RUN is needed" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_in_slices_exports_every_slice(tmp_path, capsys):
    """Two invocations of run.py (a budget stop, then the rest) are two slices; the export's
    README and findings.json list both, with the total wall time."""
    import json

    run, export = _module(), _export_module()
    out = tmp_path / "run"
    fake = ["backend=fake", "fake.steps=24", "population=1"]
    args = ["--out", str(out)] + [a for o in fake for a in ("--set", o)]
    assert run.main([*args, "--set", "budget.max_trainings=2"]) == 0
    assert run.main(["--out", str(out), "--set", "budget.max_trainings=0"]) == 0
    recorded = json.loads((out / "paper_repro_slices.json").read_text())
    assert len(recorded) == 2
    assert recorded[0]["stop"] == "training budget of 2 reached"
    assert recorded[1]["stop"] == "complete" and recorded[1]["command"].endswith(
        "--set budget.max_trainings=0"
    )
    assert all(s["wall_s"] > 0 and "search" in s["phases_s"] for s in recorded)
    stale = tmp_path / "export" / "figures" / "skill_an_earlier_runs_label.png"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"an earlier export's panel")
    f = export.export(out, tmp_path / "export", None, None)
    assert not stale.exists()  # re-exporting over a folder keeps nothing of the old export
    assert f["provenance"]["slices"] == recorded
    assert f["provenance"]["wall_s"] == pytest.approx(sum(s["wall_s"] for s in recorded))
    readme = (tmp_path / "export" / "README.md").read_text()
    assert "in 2 slices" in readme and "| 2 | `python paper_repro/run.py --out" in readme
    assert "## Where the wall time went" in readme and "| report |" in readme
    # which labeller made the labels (a run can be labelled again after its slices)
    made = json.loads((out / "labels.json").read_text())
    assert f["provenance"]["labels"] == {"labelled": made["labelled"], "commit": made["commit"]}
    assert f"- labels: made by `evorew label` at {made['labelled']} with the labeller" in readme
    assert (tmp_path / "export" / "report.html").is_file()
    assert len(list((tmp_path / "export" / "figures").glob("tile_*.png"))) == 4  # the gallery
    capsys.readouterr()
    with pytest.raises(SystemExit, match="--command"):
        (out / "paper_repro_slices.json").unlink()
        export.export(out, tmp_path / "export2", None, None)


def test_a_killed_slice_still_says_how_long_it_ran(tmp_path):
    """A running slice records how long it has run every heartbeat, so a slice killed with
    SIGKILL keeps it; one recorded before heartbeats is bounded by the next slice's start; the
    export's README says how many slices ended and how long the others ran."""

    sl = _script("slices")
    first = sl.Slice(tmp_path, "python paper_repro/run.py --out x", heartbeat_s=0.05)
    deadline = time.monotonic() + 10
    while "seen_s" not in sl.read(tmp_path)[0] and time.monotonic() < deadline:
        time.sleep(0.02)
    first._stop.set()  # as if killed: its heartbeats stop, its end never comes
    first._beats.join()
    seen = sl.read(tmp_path)[0]
    assert seen["wall_s"] is None and seen["seen_s"] >= 0.05 and seen["seen"]
    second = sl.Slice(tmp_path, "python paper_repro/run.py --out x", heartbeat_s=0.05)
    time.sleep(0.12)
    assert second.end("complete")["wall_s"] >= 0.1
    assert not second._beats.is_alive()
    after = sl.read(tmp_path)
    time.sleep(0.15)  # three heartbeats: none comes after the end
    assert sl.read(tmp_path) == after and after[1]["stop"] == "complete"
    assert after[0] == seen and after[0]["id"] != after[1]["id"]
    # at least its last heartbeat, at most one more
    assert sl.killed_bounds(after)[0] == (seen["seen_s"], pytest.approx(seen["seen_s"] + 0.05))
    assert ">= 0.0 min (last seen" in "\n".join(sl.markdown(after))
    # another invocation rewrote the file meanwhile (its own entry first): each finds its own
    third = sl.Slice(tmp_path, "python paper_repro/compare_explore.py", heartbeat_s=60)
    sl._write(tmp_path, [{"id": "other", "command": "x"}, *sl.read(tmp_path)])
    third.end("complete")
    final = sl.read(tmp_path)
    assert [s["id"] for s in final] == ["other", after[0]["id"], after[1]["id"], third.entry["id"]]
    assert final[-1]["stop"] == "complete" and final[1:3] == after

    # recorded before heartbeats: the next slice's start is all that bounds it
    old = [
        {**after[0], "started": "2026-12-25T04:52:48+00:00"},
        {**after[1], "started": "2026-12-25T07:35:44+00:00", "wall_s": 600.0},
    ]
    del old[0]["seen_s"], old[0]["seen"]
    assert sl.killed_bounds(old) == [(None, 9776.0), (600.0, 600.0)]
    assert "<= 162.9 min (until slice 2 started)" in "\n".join(sl.markdown(old))
    text = _export_module()._slices_text(old)
    assert text == (
        " in the 1 slice that ended; 1 slice that did not end (killed, or still running): "
        "at most 163 min more (until the next slice started)"
    )
