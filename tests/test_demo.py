"""`evorew demo` for real (the README's first command): the embedded 2 x 2 grid fine-tuned from
the shipped baseline pour ends with more than one skill, and says which weights gave which."""

from __future__ import annotations

import pandas as pd
import pytest

from evorew.demo import run_demo


@pytest.mark.slow
def test_the_demo_ends_with_two_or_more_skills(tmp_path, capsys):
    out = tmp_path / "demo"
    assert run_demo(str(out)) == 0
    printed = capsys.readouterr().out
    cands = pd.read_parquet(out / "candidates.parquet")
    assert (cands["status"] == "done").all()
    labels = set(cands["label"])
    assert len(labels) >= 2, f"the demo's weights gave one skill only: {labels}"
    assert "skills found, with the weights each came from" in printed
    for label in labels:
        assert label in printed
    assert "w_t 7" in printed and "w_t 1" in printed
    assert (out / "report" / "report.html").is_file()
