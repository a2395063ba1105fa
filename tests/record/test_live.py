"""Live viewing: a run streams to a gRPC sink on the loopback while it trains; what arrived is
read back from the sink's recording."""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest

from evorew.cli import main
from evorew.record.live import grpc_url
from evorew.record.viewer import viewer_env, wait_for_port
from evorew.search.store import RunStore
from tests.record.rrd_read import read_rrd


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def sink(tmp_path):
    """A rerun gRPC server on 127.0.0.1 that saves what it receives; yields (port, read())."""
    port, out = _free_port(), tmp_path / "received.rrd"
    # The rerun binary itself, not `python -m rerun_cli`: that wrapper waits on the binary and
    # does not pass an interrupt on. SIGINT is reset in the child, since a test run can leave
    # it ignored, and an ignored signal stays ignored across exec.
    rerun = Path(importlib.util.find_spec("rerun_cli").origin).parent / "rerun"
    cmd = [str(rerun), "--bind", "127.0.0.1", "--port", str(port), "--save", str(out)]
    proc = subprocess.Popen(
        cmd,
        env=viewer_env(),
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert wait_for_port(port, proc), "rerun's gRPC server did not start"

    def read():
        os.killpg(proc.pid, signal.SIGINT)  # the server writes what it holds and exits
        try:
            proc.wait(60)  # it can take a while on a loaded machine
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)  # a second interrupt makes it hurry
            proc.wait(60)
        return read_rrd(out)[0]

    try:
        yield port, read
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_grid_streams_curves_episodes_and_labels_while_it_runs(tmp_path, sink, capsys):
    port, read = sink
    run = tmp_path / "run"
    sets = ["backend=fake", "eval_episodes=2", "fake.steps=24", "grid_z=[-1, 1]", "seeds=[0]"]
    args = ["grid", "--out", str(run), "--connect", f"127.0.0.1:{port}"]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    assert "streaming the run live to rerun+http://127.0.0.1" in capsys.readouterr().err
    got = read()
    table = RunStore.open(run).candidates()
    assert len(table) == 4 and (table["label"] != "").all()
    assert got["/__properties"].column("name") == [["run · live"]]
    for cid in table["candidate"]:
        base = f"/run/candidate/{cid}"
        curve = got[f"{base}/train/return"]
        metrics = RunStore.open(run).load_metrics(cid)
        np.testing.assert_array_equal(curve.time_values("update"), metrics["update"])
        assert curve.rows == len(metrics) and len(curve.times["update"]) == len(metrics)
        assert {f"{base}/episode/{k}/world/robot" for k in (0, 1)} <= set(got)
        info = got[f"{base}/info"].column("text")
        label = table.set_index("candidate").loc[cid, "label"]
        assert any(label in t[0] for t in info)  # the labelled info came last
    labels = got["/run/overview/weight_map"].column("labels")[-1]
    assert sorted(labels) == sorted(
        f"{c}: {lab}" for c, lab in zip(*table[["candidate", "label"]].T.values)
    )
    # the recordings on disk are written as before
    assert (run / "recordings" / "overview.rrd").is_file()


def test_connect_address_forms():
    assert grpc_url("9876") == "rerun+http://127.0.0.1:9876/proxy"
    assert grpc_url("10.0.0.2:9000") == "rerun+http://10.0.0.2:9000/proxy"
    assert grpc_url("rerun+http://127.0.0.1:1/proxy") == "rerun+http://127.0.0.1:1/proxy"
    with pytest.raises(ValueError, match="HOST:PORT"):
        grpc_url("localhost:notaport")
