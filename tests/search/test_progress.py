"""Progress reporting: log lines without a terminal, the ETA, progress.json for `status`."""

import io

import pytest

from evorew.search import progress as P


def test_eta_formatting():
    assert P.format_eta(42) == "42 s"
    assert P.format_eta(125) == "2 min 05 s"
    assert P.format_eta(3725) == "1 h 02 min"
    assert P.format_eta(float("nan")) == "?"


def test_lines_chunks_and_eta_without_a_terminal(tmp_path, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    prog = P.Progress(tmp_path, total=6, stream=out, tty=False, every_s=0.0)
    prog.chunk_started(["a", "b", "c"], updates=10)
    for u in range(4):
        clock[0] += 2.0  # two seconds per update
        prog.update_rows([{"update": u, "steps_per_s": 1234.0}])
    # 6 updates left in this chunk + one more chunk of 10 updates, at 2 s each
    assert prog.eta_s() == pytest.approx(2.0 * (6 + 10))
    prog.chunk_done(3)
    assert prog.eta_s() == pytest.approx(2.0 * 10)
    prog.close()
    text = out.getvalue()
    assert "candidates 0/6 | chunk of 3: update 4/10 | 1,234 env steps/s | ETA 32 s" in text
    assert "candidates 3/6" in text
    state = P.read_progress(tmp_path)
    assert state["done"] == 3 and state["total"] == 6 and state["eta_s"] == pytest.approx(20.0)


def test_log_lines_are_rate_limited(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    prog = P.Progress(None, total=2, stream=out, tty=False, every_s=30.0)
    prog.chunk_started(["a", "b"], updates=100)
    for u in range(100):
        clock[0] += 1.0
        prog.update_rows([{"update": u}])
    lines = out.getvalue().splitlines()
    assert 3 <= len(lines) <= 5, "one line at the start, then one per 30 s"


def test_a_missing_or_corrupt_progress_file_reads_as_none(tmp_path):
    assert P.read_progress(tmp_path) is None
    (tmp_path / P.PROGRESS_FILE).write_text("{not json")
    assert P.read_progress(tmp_path) is None


def test_chunks_that_report_only_when_they_return_share_the_eta(tmp_path, monkeypatch):
    """The Ray executor: two chunks in flight at once, no updates until each returns. The line
    says how long each has run (not "update 0/781"), and once a chunk has returned the ETA is
    the finished chunks' wall time, shared between the two that run at once."""
    clock = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    prog = P.Progress(tmp_path, total=10, stream=out, tty=False, every_s=0.0)
    prog.started(["a0", "a1"], updates=781)
    prog.started(["b0", "b1"], updates=781)
    assert prog.eta_s() != prog.eta_s()  # nothing timed yet: unknown, not a guess
    clock[0] = 600.0
    prog._emit(force=True)
    assert "candidates 0/10 | 2 chunks of 2 in flight, running 10 min 00 s, 10 min 00 s" in (
        out.getvalue()
    )
    assert "update 0/781" not in out.getvalue()
    clock[0] = 1000.0
    prog.chunk_done(2, ["a1", "a0"])  # chunk a took 1000 s
    prog.started(["c0", "c1"], updates=781)
    clock[0] = 1100.0
    # left: chunk b (1000 - 1100 s run: 0), chunk c (900 s), then chunks d and e (1000 s
    # each), two at a time: d where b's slot frees (now), e where c's does (in 900 s)
    assert prog.eta_s() == pytest.approx(900 + 1000)
    clock[0] = 1200.0
    prog.chunk_done(2, ["b0", "b1"])
    assert [c["size"] for c in P.read_progress(tmp_path)["in_flight"]] == [2]
    # `evorew status` counts the running time on by the file's age
    state = {**P.read_progress(tmp_path), "age_s": 60.0}
    assert "chunk of 2, running 4 min 20 s" in P.describe(state)
    # a progress.json written before chunks in flight were kept still reads
    old = {"done": 3, "total": 4, "chunk": ["c"], "update": 1, "updates": 10, "eta_s": 5.0}
    assert "3/4 candidates, chunk of 1: update 1/10; ETA 5 s" in P.describe(old)


def test_the_eta_follows_the_recent_updates(monkeypatch):
    """The first update compiles (a minute, say) and a busy machine slows the next ones: the
    ETA uses the last RECENT_UPDATES updates, not every update since the start."""
    clock = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    prog = P.Progress(None, total=1, stream=io.StringIO(), tty=False)
    prog.chunk_started(["a"], updates=1000)
    clock[0] += 60.0  # the compile
    prog.update_rows([{"update": 0}])
    for u in range(1, P.RECENT_UPDATES + 1):
        clock[0] += 2.0
        prog.update_rows([{"update": u}])
    left = 1000 - (P.RECENT_UPDATES + 1)
    assert prog.eta_s() == pytest.approx(2.0 * left)


def test_a_chunks_first_update_is_not_timed(monkeypatch):
    """A chunk's first update compiles the learner (or loads a saved state): the ETA waits for
    the second instead of projecting the compile over the whole run; a chunk started later
    (a resumed one) does not bring its own compile in either."""
    clock = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    prog = P.Progress(None, total=2, stream=io.StringIO(), tty=False)
    prog.chunk_started(["a"], updates=100)
    clock[0] += 40.0
    prog.update_rows([{"update": 0}])
    assert prog.eta_s() != prog.eta_s()  # unknown, not 100 x 40 s
    clock[0] += 10.0
    prog.update_rows([{"update": 1}])
    assert prog.eta_s() == pytest.approx(10.0 * (98 + 100))  # and b, not started
    prog.chunk_started(["b"], updates=100)
    clock[0] += 45.0
    prog.update_rows([{"update": 2}], prog._flight[0])
    prog.update_rows([{"update": 50}], prog._flight[1])  # b's first: resumed at 50
    # a's two timed updates (10 s, 45 s) x its 97 left; b's first, in the same instant, not
    assert prog.eta_s() == pytest.approx((10.0 + 45.0) / 2 * 97)


def test_a_batch_of_first_updates_and_a_retried_chunk_are_not_timed(monkeypatch):
    """A Ray task sends its updates in batches: when its first batch holds several updates,
    none of them is timed (the compile is in the first, the rest arrive at no cost); a chunk
    run again from an earlier update (a lost worker's retry) compiles again, untimed."""
    clock = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    prog = P.Progress(None, total=1, stream=io.StringIO(), tty=False)
    prog.chunk_started(["a"], updates=100)
    clock[0] += 50.0
    for u in (0, 1, 2):  # one batch: the compile and two updates
        prog.update_rows([{"update": u}])
    assert prog.eta_s() != prog.eta_s()  # not 0 s
    clock[0] += 20.0
    for u in (3, 4):  # the next batch: 20 s for two updates
        prog.update_rows([{"update": u}])
    assert prog.eta_s() == pytest.approx(10.0 * 95)
    clock[0] += 300.0  # the worker was lost: the chunk restarts from update 0
    prog.update_rows([{"update": 0}])
    assert prog.eta_s() == pytest.approx(10.0 * 99)  # the restart's 300 s not in it
    clock[0] += 10.0
    prog.update_rows([{"update": 1}])
    assert prog.eta_s() == pytest.approx(10.0 * 98)
