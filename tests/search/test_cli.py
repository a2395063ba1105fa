"""The search commands end to end through argparse (fake backend)."""

from __future__ import annotations

import json

import pytest

from evorew.search.cli import main

from ._helpers import FAST


def _sets(*items: str) -> list[str]:
    return [a for item in [*FAST, *items] for a in ("--set", item)]


def test_grid_status_resume(tmp_path, capsys):
    run = tmp_path / "run"
    cfg = tmp_path / "grid.toml"
    cfg.write_text(
        'grid_z = [-1.0, 0.0, 1.0]\nseeds = [0]\npopulation = 4\n[fake]\nfail = ["grid_t0_e0_s0"]\n'
    )
    rc = main(["grid", "--config", str(cfg), "--out", str(run), *_sets("budget.max_trainings=5")])
    assert rc == 0
    assert "4 done, 0 running, 4 pending, 1 failed of 9" in capsys.readouterr().out
    assert main(["status", str(run), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["done"], s["pending"], s["failed"]) == (4, 4, 1)
    assert s["best"]["candidate"].startswith("grid_") and s["most_novel"] is not None
    assert "fake training failure" in s["failures"][0]["reason"]
    assert main(["resume", str(run), "--set", "budget.max_trainings=0"]) == 0
    out = capsys.readouterr().out
    assert "8 done, 0 running, 0 pending, 1 failed of 9; last stop: complete" in out
    assert main(["status", str(run)]) == 0
    assert "best:" in capsys.readouterr().out


def test_explore_command(tmp_path, capsys):
    rc = main(
        [
            "explore",
            "--out",
            str(tmp_path / "e"),
            *_sets("population=2", "budget.max_generations=2"),
        ]
    )
    assert rc == 0 and "4 done" in capsys.readouterr().out


def test_errors_exit_2_with_a_message(tmp_path, capsys):
    assert main(["grid", "--out", str(tmp_path / "x"), "--set", "sigma=1"]) == 2
    assert "Did you mean 'sigma_t'" in capsys.readouterr().err
    assert main(["status", str(tmp_path / "none")]) == 2
    assert "no run at" in capsys.readouterr().err
    main(["grid", "--out", str(tmp_path / "r"), *_sets("grid_z=[0]", "seeds=[0]")])
    assert main(["resume", str(tmp_path / "r"), "--set", "sigma_t=3"]) == 2
    assert "only changes the budget" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", ["grid", "explore", "resume", "status"])
def test_help(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0 and "usage:" in capsys.readouterr().out


def test_a_run_shows_progress_and_status_shows_its_eta(tmp_path, capsys):
    run = tmp_path / "run"
    rc = main(
        [
            "grid",
            "--out",
            str(run),
            "--no-finish",
            *_sets("grid_z=[-1.0,1.0]", "seeds=[0]", "population=2"),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err
    # without a terminal: a line per chunk start and end, with the chunk's update (once the
    # chunks are seen to stream their updates: the first has run 0 s) and an ETA
    assert "candidates 0/4 | chunk of 2, running 0 s" in err
    assert "candidates 2/4 | chunk of 2: update 0/" in err and "ETA" in err
    assert "candidates 4/4" in err
    # a run in progress: status reads the progress file the running process writes
    from evorew.search.progress import Progress
    from evorew.search.store import RunStore

    store = RunStore.open(run)
    store.update_many({store.candidates()["candidate"].iloc[0]: {"status": "running"}})
    prog = Progress(run, total=4, done=3, tty=False)
    prog.chunk_started(["c"], updates=10)
    prog.update_rows([{"update": 0, "steps_per_s": 500.0}])
    prog.close()
    assert main(["status", str(run)]) == 0
    out = capsys.readouterr().out
    assert "in progress: 3/4 candidates, chunk of 1: update 1/10, 500 env steps/s; ETA" in out
