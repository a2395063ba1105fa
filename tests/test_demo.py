"""`evorew demo` for real (the README's first command): the embedded 2 x 2 grid fine-tuned from
the shipped baseline pour runs end to end, says which weights gave which skill, and ends with
three labels, a fast or a slow pour among them."""

from __future__ import annotations

import pandas as pd
import pytest

from evorew.demo import run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = run_demo(str(out))
    return code, out, buf.getvalue()


@pytest.mark.slow
def test_the_demo_runs_end_to_end_and_names_the_weights_of_each_skill(demo):
    code, out, printed = demo
    assert code == 0, printed[-2000:]
    cands = pd.read_parquet(out / "candidates.parquet")
    assert (cands["status"] == "done").all()
    assert "skills found, with the weights each came from" in printed
    for label in set(cands["label"]):
        assert label in printed
    assert "w_t 100" in printed and "w_t 1" in printed
    assert (out / "report" / "report.html").is_file()


@pytest.mark.slow
def test_the_demo_ends_with_three_labels_a_fast_or_slow_pour_among_them(demo):
    """The issue's bar for the demo: >= 3 labels, a fast or a slow pour among them (a failed
    pour, 'no policy', counts as a label, as the paper counts it, but is not a pour). Measured
    (2026-12-18, BENCHMARKS.md "Session 18"): base, slow (w_t 100, w_e 0: 2.75 s against the
    baseline's 1.76 s) and no policy."""
    _, out, _ = demo
    labels = set(pd.read_parquet(out / "candidates.parquet")["label"])
    assert len(labels) >= 3, f"the demo's weights gave fewer than three labels: {labels}"
    assert any(lab.startswith(("fast pour", "slow pour")) for lab in labels), labels
