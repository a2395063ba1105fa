"""`evorew label RUN` on a small run store built from synthetic episodes."""

import argparse
import json

import numpy as np
import pandas as pd

from evorew.behaviour import cli
from evorew.behaviour.labelling import POLICY_COLUMNS
from evorew.pipeline import run_features
from evorew.pour.episode import save_records
from tests.behaviour import synth

BEHAVIOUR_OF = {"c0": "fast_pour", "c1": "fast_pour", "c2": "mixing", "c3": "no_policy"}
BASELINE = {"w_a": 10.0, "w_t": 4.0, "w_e": 0.5}


def make_run(path, still_pouring=False, n_eps=3, behaviours=BEHAVIOUR_OF, baseline=None):
    """A run store of synthetic episodes; the planner marked candidate ``baseline`` (an id of
    ``behaviours``) as the baseline configuration."""
    rows = []
    rng = np.random.default_rng(0)
    for i, (cid, b) in enumerate(behaviours.items()):
        recs = [synth.synth_record(b, synth.variant(b, rng), 10 * i + e) for e in range(n_eps)]
        if still_pouring:
            recs = [synth.make_like(r, still_pouring=True) for r in recs]
        save_records(recs, path / "candidates" / cid / "episodes")
        w = (BASELINE["w_t"], BASELINE["w_e"]) if cid == baseline else (1.0 + i, 0.1 * i)
        row = {"candidate": cid, "status": "done", "w_t": w[0], "w_e": w[1]}
        rows.append({**row, "baseline": cid == baseline})
    rows.append({"candidate": "c9", "status": "failed", "w_t": 9.0, "w_e": 0.0, "baseline": False})
    pd.DataFrame(rows).to_parquet(path / "candidates.parquet", index=False)
    meta = {"format_version": 1, "mode": "grid", "config": {"baseline": BASELINE}}
    (path / "run.json").write_text(json.dumps(meta))
    return path


def run_cli(*argv):
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["label", *map(str, argv)])
    return args.func(args)


def test_label_run_writes_candidates_and_episode_labels(tmp_path, capsys):
    run = make_run(tmp_path)
    assert run_cli(run, "--save-model", tmp_path / "m.label") == 0
    cands = pd.read_parquet(run / "candidates.parquet").set_index("candidate")
    for col in POLICY_COLUMNS:
        assert col in cands
    assert cands.loc["c2", "label"] == "mixing" and cands.loc["c2", "label_class"] == "other"
    assert cands.loc["c3", "label"] == "no policy" and cands.loc["c3", "label_class"] == "none"
    assert cands.loc["c0", "label_class"] == "original"
    assert cands.loc["c0", "label_agreement"] == 1.0
    assert cands.loc["c9", "label"] == "" and np.isnan(cands.loc["c9", "label_agreement"])
    assert cands.loc["c1", "w_t"] == 2.0  # other columns are kept
    eps = pd.read_parquet(run / "labels.parquet")
    assert len(eps) == 12 and set(eps["candidate"]) == set(BEHAVIOUR_OF)
    out = capsys.readouterr().out
    assert "labelled 4 candidates from 12 episodes" in out and "mixing" in out
    assert not list(run.glob("*.tmp"))
    # the saved model labels the run the same way
    assert run_cli(run, "--model", tmp_path / "m.label") == 0
    again = pd.read_parquet(run / "candidates.parquet").set_index("candidate")
    assert again["label"].equals(cands["label"])


def test_all_still_pouring_run_is_excluded_not_a_crash(tmp_path, capsys):
    run = make_run(tmp_path, still_pouring=True, n_eps=1)
    assert run_cli(run) == 0
    cands = pd.read_parquet(run / "candidates.parquet").set_index("candidate")
    assert (cands.loc[list(BEHAVIOUR_OF), "label"] == "excluded").all()
    assert "episodes excluded (still pouring): 4" in capsys.readouterr().out


def test_bad_run_and_bad_model_are_clear_errors(tmp_path, capsys):
    assert run_cli(tmp_path / "nope") == 2
    err = capsys.readouterr().err
    assert "no run at" in err and "nope (no such directory)" in err
    run = make_run(tmp_path / "r", n_eps=1)
    (tmp_path / "bad.label").write_bytes(b"junk")
    assert run_cli(run, "--model", tmp_path / "bad.label") == 2
    assert "not an evorew label model" in capsys.readouterr().err


def test_pours_are_fast_against_the_baseline_configuration_and_the_report_says_so(tmp_path):
    """Issue 12: against the run's own median, a run whose pours are mostly fast calls them base;
    against the baseline configuration's pours they are fast, and the report names the
    reference."""
    from evorew.record.report import speed_reference
    from evorew.record.run_data import load_run

    behaviours = {"b": "base_pour", "f0": "fast_pour", "f1": "fast_pour", "f2": "fast_pour"}
    run = make_run(tmp_path / "with", behaviours=behaviours, baseline="b")
    _, feats, _ = run_features(run)
    assert set(feats.loc[feats["baseline_config"], "candidate"]) == {"b"}  # the planner's mark
    assert run_cli(run) == 0
    cands = pd.read_parquet(run / "candidates.parquet").set_index("candidate")
    assert cands.loc["b", "label"] == "base pour"
    assert (cands.loc[["f0", "f1", "f2"], "label"] == "fast pour").all()
    speed = json.loads((run / "labels.json").read_text())
    assert speed["speed"]["source"] == "baseline configuration"
    assert speed["speed"]["detail"] == "b: 3/3 episodes"
    line = speed_reference(load_run(run))
    assert line.startswith("Speed reference (fast / base / slow): reference ")
    assert "the baseline configuration's pours (b: 3/3 episodes)" in line
    # the same pours without the baseline configuration: the median pour is a fast one
    alone = make_run(tmp_path / "without", behaviours=behaviours, baseline=None)
    assert run_cli(alone) == 0
    cands = pd.read_parquet(alone / "candidates.parquet").set_index("candidate")
    assert (cands.loc[["f0", "f1", "f2"], "label"] == "base pour").all()
    line = speed_reference(load_run(alone))
    assert "the median pour of this run" in line
    assert "Skipped: baseline configuration: no episode of the baseline configuration" in line


def test_a_run_another_process_drives_is_not_relabelled(tmp_path, capsys):
    """Labels are written under the run's lock: while a live driver holds it, `evorew label`
    refuses and leaves the table as it was."""
    import subprocess
    import sys

    run = make_run(tmp_path, n_eps=1)
    before = (run / "candidates.parquet").read_bytes()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (run / "driver.lock").write_text(f"{sleeper.pid}\n")
        assert run_cli(run) == 2
    finally:
        sleeper.kill()
        sleeper.wait()
    assert f"being run by process {sleeper.pid}" in capsys.readouterr().err
    assert (run / "candidates.parquet").read_bytes() == before
    assert not (run / "labels.parquet").exists()
