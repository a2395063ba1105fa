"""`evorew review RUN --web` in a real browser: headless Chromium loads the printed address and
the wasm viewer receives the run's recordings (checked through the DevTools protocol)."""

from __future__ import annotations

import base64
import os
import re
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun as rr

from evorew.record.recordings import write_run_recordings
from evorew.record.viewer import web_viewer_url
from tests.record import chromium
from tests.record.fake_run import CANDIDATES, make_run

pytestmark = pytest.mark.slow

#: The viewer's own handle (index.html sets ``window._handle``): the viewer's state (a
#: protobuf naming every loaded store) and the active recording as RRD bytes, base64.
_STATE_JS = """(() => { const h = window._handle; if (!h) return null;
  const enc = b => { let s = ''; for (let i = 0; i < b.length; i += 8192)
    s += String.fromCharCode.apply(null, b.subarray(i, i + 8192)); return btoa(s); };
  let rec = null; try { rec = enc(h.save_recording()); } catch (e) {}
  return {state: enc(h.viewer_state()), recording: rec}; })()"""


def _whole(recording: bytes) -> list[str]:
    """Entities the recording on show must hold once it has fully arrived: the overview's
    weight map and every candidate's training curve, or candidate c1's curve and its episode's
    3D scene."""
    if b"weight_map" in recording:
        return ["/run/overview/weight_map"] + [
            f"/run/candidate/{c}/train/return" for c, *_ in CANDIDATES
        ]
    return ["/run/candidate/c1/train/return", "/run/candidate/c1/episode/0/world/robot"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stores(state: bytes, want: set[str]) -> set[str]:
    """Those of the store ids ``app_id:recording_id`` in ``want`` that the viewer state (a
    protobuf message) lists as ``Recording:<store id>``."""
    return {w for w in want if f"Recording:{w}".encode() in state}


@pytest.fixture
def served_run(tmp_path):
    """A run with recordings, served by `evorew review --web`; yields (run, printed url, ports).
    Stopping review (SIGTERM) stops rerun's viewer processes too."""
    run = make_run(tmp_path, n_episodes=1, T=30, P=4)
    write_run_recordings(run, verbose=False)
    port, web_port = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "evorew.cli", "review", str(run), "--web", "--no-browser"]
    cmd += ["--candidate", "c1"]  # c1 and the overview: less for a loaded machine to stream
    cmd += ["--port", str(port), "--web-port", str(web_port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env={**os.environ})
    url, lines, end = None, [], time.monotonic() + 60
    while url is None and time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if m := re.match(r"open (\S+) in a browser", line):
            url = m.group(1)
    try:
        assert url, f"review printed no address:\n{''.join(lines)}"
        yield run, url, port, web_port
    finally:
        proc.terminate()
        proc.wait(10)


def test_printed_address_loads_the_recordings_in_chromium(served_run, tmp_path):
    if chromium.chromium() is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium)")
    run, url, port, web_port = served_run
    assert url == web_viewer_url(port, web_port)
    assert url.startswith(f"http://127.0.0.1:{web_port}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A")
    rid = "evorew-run:run:2026-12-13T09:00:00+00:00"
    want = {f"evorew:{rid}:overview", f"evorew-c1:{rid}:c1"}
    with chromium.Browser() as browser:
        browser.navigate(f"http://127.0.0.1:{web_port}")  # the bare page: welcome screen
        time.sleep(8)
        empty = browser.screenshot(tmp_path / "empty.png").astype(float)
        browser.navigate(url)
        stores, active, end = set(), None, time.monotonic() + 120
        while time.monotonic() < end:
            time.sleep(2)
            got = browser.evaluate(_STATE_JS)
            if got:
                stores = _stores(base64.b64decode(got["state"]), want)
                active = base64.b64decode(got["recording"]) if got["recording"] else None
            # wait for all of it: on a loaded machine the curves stream in after the rest
            if stores == want and active and all(e.encode() in active for e in _whole(active)):
                break
        time.sleep(3)  # let the viewer draw the scene
        loaded = browser.screenshot(tmp_path / "loaded.png").astype(float)
    assert stores == want, f"viewer received {sorted(stores)}, expected {sorted(want)}"
    # the recording on show came over the wire whole: read it back with rerun's reader. Which
    # of the two the viewer shows first is the viewer's choice (it varies with arrival order).
    path = tmp_path / "active.rrd"
    path.write_bytes(active)
    reader = rr.chunk.RrdReader(path)
    (info,) = reader.recordings()
    assert f"{info.application_id}:{info.recording_id}" in want
    paths = {c.entity_path for c in reader.stream().to_chunks()}
    assert set(_whole(active)) <= paths, sorted(paths)
    names = [
        v
        for c in reader.stream().to_chunks()
        if c.entity_path == "/__properties"
        for col in c.to_record_batch().columns
        for v in col.to_pylist()
        if isinstance(v, list) and v and isinstance(v[0], str)
    ]
    overview = info.recording_id.endswith(":overview")
    label = {c: lab for c, _, _, lab, _ in CANDIDATES}["c1"]
    assert (["run · overview"] if overview else [f"run · c1 · {label}"]) in names, names
    assert np.abs(loaded - empty).mean() > 10, "the page looks the same as the empty viewer"
