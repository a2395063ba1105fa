"""`evorew demo` for real (the README's first command): the embedded 2 x 2 grid fine-tuned from
the shipped baseline pour runs end to end, says which weights gave which skill, and (the aim)
ends with more than one skill."""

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
@pytest.mark.xfail(
    strict=True,
    reason="issue 17, open: on the new task the demo's 64k-step fine-tunes of the shipped "
    "baseline all stay base pours at 1.5-1.6 s (measured); the weights need a baseline that "
    "meets the bar and the trade-off PPO has not yet been shown to follow",
)
def test_the_demo_ends_with_two_or_more_skills(demo):
    _, out, _ = demo
    labels = set(pd.read_parquet(out / "candidates.parquet")["label"])
    assert len(labels) >= 2, f"the demo's weights gave one skill only: {labels}"
