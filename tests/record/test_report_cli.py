"""The report and the record/review/report commands, end to end on a synthetic run store."""

from __future__ import annotations

import argparse
import base64
import json
import re

import pandas as pd
import pytest

from evorew.record import cli, viewer
from evorew.record.report import class_counts, pour_speed_table, sampling_inputs, write_report
from evorew.record.run_data import load_run
from tests.record.fake_run import make_run


def _parser():
    p = argparse.ArgumentParser(prog="evorew")
    cli.add_parser(p.add_subparsers(dest="command", required=True))
    return p


@pytest.mark.slow
def test_report_is_self_contained(tmp_path):
    run = make_run(tmp_path, n_episodes=1, T=40, P=4)
    path = write_report(run)
    text = path.read_text()
    assert path == run / "report" / "report.md"
    images = re.findall(r"!\[[^\]]*\]\(data:image/png;base64,([A-Za-z0-9+/=]+)\)", text)
    # gaussian sampling, weight map and one skill figure per distinct label (5)
    assert len(images) == 2 + 5
    assert all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in images)
    assert "| original | 3 | 60 | 16 | 64 | 3.2 |" in text
    assert "| fast | 1 | 5.4 | 1 | 5.5 |" in text and "| slow | 1 | 7.6 | 1 | 7.5 |" in text
    assert "| train | 72.5 | 14.5 |" in text  # 12.5 + 13.5 + ... + 16.5
    assert '"sigma_t": 2.0' in text and "mixing because of synthetic data" in text
    html = (run / "report" / "report.html").read_text()
    # the 7 figures, and the gallery's tiles: one per policy (5), linked, not embedded
    assert html.count("<img ") == 7 + 5 and "<table>" in html and "<h1>" in html
    assert html.count('<div class="tile"') == 5 and 'src="figures/tile_c0.png"' in html
    figs = {p.name for p in (run / "report" / "figures").iterdir()}
    assert {"weight_map.png", "weight_map.pdf", "gaussian_sampling.pdf"} <= figs
    assert {f"tile_c{i}.png" for i in range(5)} <= figs
    assert "## Seeds against weights" in text and "## Findings next to the paper's" in text


def test_class_counts_scale_to_run_size():
    df = pd.DataFrame({"label_class": ["original"] * 40 + ["other"] * 5 + ["none"] * 5})
    counts = class_counts(df).set_index("class")
    assert counts.loc["original", "run"] == 40 and counts.loc["original", "paper (of 25)"] == 16
    assert counts.loc["original", "paper scaled to 50"] == pytest.approx(32.0)
    assert counts.loc["none", "paper scaled to 50"] == pytest.approx(10.0)
    assert (
        pour_speed_table(pd.DataFrame({"label": ["mixing"], "time_to_target_mean": [1.0]})) is None
    )


def test_review_dry_run_prints_local_viewer_command(tmp_path, capsys):
    run = make_run(tmp_path, n_episodes=1, T=20, P=2)
    args = _parser().parse_args(["review", str(run), "--web", "--dry-run", "--web-port", "9191"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "127.0.0.1:9191" in out and "--serve-web" in out and "--bind 127.0.0.1" in out
    assert "analytics off" in out
    url = "http://127.0.0.1:9191?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
    assert f"the recordings would load at {url}" in out  # the address that carries the data
    assert not (run / "recordings").exists()  # a dry run writes nothing and spawns nothing
    args = _parser().parse_args(["record", str(run)])
    assert args.func(args) == 0
    args = _parser().parse_args(["review", str(run), "--dry-run", "--candidate", "c1"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "native" in out and "candidate_c1.rrd" in out and "overview.rrd" in out
    assert "candidate_c0.rrd" not in out.split("\n")[-2]


def test_browser_opens_only_where_a_display_exists(monkeypatch):
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    assert not viewer.has_display({}) and viewer.has_display({"DISPLAY": ":0"})
    assert viewer.has_display({"WAYLAND_DISPLAY": "wayland-0"})
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert viewer.open_in_browser("http://127.0.0.1:1") is False  # headless: print, do not open


def test_viewer_env_disables_analytics():
    env = viewer.viewer_env({"FORCE_RERUN_ANALYTICS": "1", "PATH": "/bin"})
    assert env["CI"] and "FORCE_RERUN_ANALYTICS" not in env and env["PATH"] == "/bin"
    with pytest.raises(ValueError, match="no recordings"):
        viewer.viewer_command([])


def test_commands_report_bad_run(tmp_path, capsys):
    for cmd in ("review", "report", "record"):
        args = _parser().parse_args([cmd, str(tmp_path / "missing")])
        assert args.func(args) == 2
        assert "no run at" in capsys.readouterr().err
    run = make_run(tmp_path, n_episodes=1, T=20, P=2)
    args = _parser().parse_args(["report", str(run), "--max-skills", "0"])
    assert args.func(args) == 0 and "report.md" in capsys.readouterr().out


def test_the_sampling_figure_follows_the_runs_time_scale(tmp_path):
    """A run whose w_t was mutated on a log scale draws w_t's density on a log axis."""
    run = make_run(tmp_path, n_episodes=1, T=20, P=4)
    assert sampling_inputs(load_run(run))[3] == ()
    meta = json.loads((run / "run.json").read_text())
    meta["config"]["t_scale"] = "log"
    (run / "run.json").write_text(json.dumps(meta))
    base, sigma, chosen, log = sampling_inputs(load_run(run))
    assert log == ("w_t",) and base["w_t"] == 4.0 and sigma["w_t"] == 2.0


def test_the_report_flags_policies_whose_mean_is_not_the_trained_policy():
    from evorew.record.report import NOISE_GAP_TOLERANCE, _noise_section, noise_gaps

    cands = pd.DataFrame(
        {
            "candidate": ["a", "b", "c", "d"],
            "status": ["done", "done", "done", "failed"],
            "label": ["slow pour", "base pour", "fast pour", ""],
            "poured_mean": [0.90, 1.02, 0.95, 0.1],
            "sampled_poured_mean": [1.07, 0.99, 0.95 - NOISE_GAP_TOLERANCE * 1.2, 0.9],
            "eval_return_mean": [7.0, 7.9, 1.7, 0.0],
            "sampled_return_mean": [7.3, 7.8, 1.6, 1.0],
        }
    )
    gaps = noise_gaps(cands)
    assert list(gaps["candidate"]) == ["a", "c"]  # largest first; b within; d not done
    assert gaps["fill_gap"].iloc[0] == pytest.approx(0.17)
    assert gaps["return_gap"].iloc[0] == pytest.approx(0.3)
    text = "\n".join(_noise_section(cands))
    assert "**2 of 3**" in text and "| a |" in text and "| b |" not in text
    close = cands.assign(sampled_poured_mean=cands["poured_mean"])
    assert "**0 of 3**" in "\n".join(_noise_section(close))
    assert "every label describes the behaviour training scored" in "\n".join(_noise_section(close))
    assert _noise_section(cands.drop(columns="sampled_poured_mean")) == []  # not checked
    assert noise_gaps(cands.drop(columns="sampled_poured_mean")).empty
