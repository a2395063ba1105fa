"""The report's gallery: one tile per policy (storyboard and scale curve, label, explanation,
weights), in the HTML and checked in headless Chromium: every tile loads, no image is blank."""

from __future__ import annotations

import base64
import io
import time

import numpy as np
import pandas as pd
import pytest

from evorew.record.gallery import tile_html, tile_stem
from evorew.record.report import write_report
from tests.record import chromium
from tests.record.fake_run import CANDIDATES, make_run

#: Reads every tile of the page: its candidate, label, texts, and its image's state and place.
_TILES_JS = """(() => [...document.querySelectorAll('.tile')].map(t => {
  const img = t.querySelector('img'); const r = img ? img.getBoundingClientRect() : null;
  return {candidate: t.dataset.candidate, label: t.dataset.label, text: t.innerText,
          loaded: !!img && img.complete && img.naturalWidth > 0,
          rect: r && {x: r.x + window.scrollX, y: r.y + window.scrollY, w: r.width, h: r.height}};
}))()"""


def _board(record) -> np.ndarray:
    """A stand-in storyboard (the fake run's records are not a scene that renders): three
    coloured frames, one per storyboard step."""
    img = np.zeros((60, 240, 3), np.uint8)
    for k, c in enumerate(((200, 60, 60), (60, 200, 60), (60, 60, 200))):
        img[:, 80 * k : 80 * (k + 1)] = c
    return img


def test_tile_html_escapes_and_says_everything():
    row = pd.Series(
        dict(candidate="c<1>", w_t=2.5, w_e=0.25, seed=1, label="mixing & co", label_class="other",
             label_agreement=0.7, label_explanation='shakes "hard" <3')
    )  # fmt: skip
    tile = tile_html(row, "figures/tile_c_1_.png")
    assert tile.startswith('<div class="tile" id="tile-c&lt;1&gt;"') and tile.endswith("</div>")
    assert "<b>mixing &amp; co</b> (other, 70% of episodes)" in tile
    assert "w_t 2.5 s, w_e 0.25, seed 1" in tile and "shakes &quot;hard&quot; &lt;3" in tile
    assert 'src="figures/tile_c_1_.png"' in tile and "\n" not in tile
    assert tile_stem("c<1>") == "tile_c_1_"
    bare = tile_html(
        pd.concat([row.drop(["label_agreement"]), pd.Series({"status": "done"})]), None
    )
    assert "no episodes" in bare and "<img" not in bare and "n/a of episodes" in bare


def _tile_pixels(browser: chromium.Browser, rect: dict) -> np.ndarray:
    from PIL import Image

    clip = {"x": rect["x"], "y": rect["y"], "width": rect["w"], "height": rect["h"], "scale": 1}
    shot = browser.call(
        "Page.captureScreenshot", format="png", clip=clip, captureBeyondViewport=True
    )
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"))


@pytest.mark.slow
@pytest.mark.skipif(chromium.chromium() is None, reason="no Chromium installed")
def test_every_tile_loads_and_shows_its_policy_in_chromium(tmp_path):
    run = make_run(tmp_path, n_episodes=2, T=40, P=4)
    write_report(run, storyboard=_board)
    page = run / "report" / "report.html"
    with chromium.Browser() as browser:
        browser.navigate(page.as_uri())
        end = time.monotonic() + 30
        while time.monotonic() < end:
            if browser.evaluate("document.readyState") == "complete":
                tiles = browser.evaluate(_TILES_JS)
                if tiles and all(t["loaded"] for t in tiles):
                    break
            time.sleep(0.2)
        assert [t["candidate"] for t in tiles] == [c for c, *_ in CANDIDATES]
        for t, (cid, w_t, w_e, label, klass) in zip(tiles, CANDIDATES, strict=True):
            assert t["loaded"], f"{cid}: its image did not load"
            assert t["label"] == label and f"{label} ({klass}" in t["text"]
            assert f"w_t {w_t:g} s, w_e {w_e:g}" in t["text"]
            assert f"{label} because of synthetic data" in t["text"]  # the explanation
            px = _tile_pixels(browser, t["rect"])
            assert px.shape[0] > 100 and px.shape[1] > 200, (cid, px.shape)
            inked = (px < 200).any(axis=2).mean()  # not a white (blank) image
            colours = len(np.unique(px.reshape(-1, 3) // 32, axis=0))
            assert inked > 0.02 and colours >= 4, (cid, inked, colours)
            # the storyboard's three frames show in the image's top part
            top = px[: px.shape[0] // 3].reshape(-1, 3).astype(int)
            for c in ((200, 60, 60), (60, 200, 60), (60, 60, 200)):
                assert (np.abs(top - c).sum(1) < 60).mean() > 0.01, (cid, c)
