"""The Ray executor on a private local Ray (2 CPUs, no dashboard, bound to 127.0.0.1)."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

from evorew.search.loop import run_grid

from ._helpers import comparable

pytest.importorskip("ray")


@pytest.mark.slow
def test_ray_executor_gives_the_local_table(tmp_path, small_grid):
    import ray

    cfg = dataclasses.replace(
        small_grid, fake=dataclasses.replace(small_grid.fake, fail=("grid_t1_e1_s0",))
    )
    local = run_grid(cfg, tmp_path / "local").candidates()
    remote = run_grid(
        dataclasses.replace(cfg, executor="ray", ray_num_cpus=2), tmp_path / "ray"
    ).candidates()
    assert not ray.is_initialized()  # the executor shut down the Ray it started
    pd.testing.assert_frame_equal(comparable(remote), comparable(local))
    assert (remote["status"] == "done").sum() == 17  # the failure stayed with its candidate


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_joining_a_running_head_with_its_token(tmp_path):
    """The paper_repro README's cluster steps on 127.0.0.1: a head started with `ray start`
    under a generated token, a grid that joins it with `--address`, a driver without the token
    refused with a clear message; the head is stopped at the end."""
    import os
    import secrets
    import subprocess
    import sys
    from pathlib import Path

    ray_bin = Path(sys.executable).with_name("ray")
    evorew_bin = Path(sys.executable).with_name("evorew")
    port = _free_port()
    env = {
        **os.environ,
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # keep every socket on the loopback
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    head = [str(ray_bin), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1"]
    head += ["--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats"]
    subprocess.run(head, env=env, check=True, capture_output=True, timeout=120)
    try:
        grid = [str(evorew_bin), "grid", "--executor", "ray", "--address", f"127.0.0.1:{port}"]
        grid += ["--no-finish", "--set", "backend=fake", "--set", "grid_z=[-1.0,1.0]"]
        grid += ["--set", "seeds=[0]", "--set", "population=2"]
        ok = subprocess.run(
            [*grid, "--out", str(tmp_path / "a")],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert ok.returncode == 0, ok.stderr[-2000:]
        assert "4 done, 0 running, 0 pending, 0 failed of 4" in ok.stdout
        bad = subprocess.run(
            [*grid, "--out", str(tmp_path / "b")],
            env={**env, "RAY_AUTH_TOKEN": "0" * 64},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert bad.returncode == 2
        assert "refused this driver's authentication token" in bad.stderr
        assert "ray get-auth-token" in bad.stderr
    finally:
        subprocess.run([str(ray_bin), "stop", "--force"], env=env, capture_output=True, timeout=120)
