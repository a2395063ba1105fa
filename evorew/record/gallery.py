"""The report's gallery: one tile per policy (its storyboard and scale curve, its label, the
label's explanation and its weights), so that a reader can agree or disagree with each label at
a glance.

Each tile's image is ``RUN/report/figures/tile_<candidate>.png``; the tiles are raw HTML in
the report's Markdown (GitHub renders it, :func:`evorew.record.report.markdown_to_html` passes
it through), linked to the image files rather than embedded, so that a report of 75 policies
stays small. Reads the records of the run store, never re-simulates.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.pour.episode import EpisodeRecord
from evorew.record import figures
from evorew.record.run_data import RunData

#: Resolution of the tile images (a tile is 4.8 inches wide: 384 pixels).
TILE_DPI = 80

Storyboard = Callable[[EpisodeRecord], np.ndarray]


def tile_stem(candidate: str) -> str:
    """The file stem of a candidate's tile image."""
    return "tile_" + "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(candidate))


def _num(v: object, fmt: str = "{:g}") -> str:
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "?"
    return fmt.format(x) if math.isfinite(x) else "n/a"


def tile_html(row: pd.Series, image: str | None) -> str:
    """One tile, as one line of HTML: the image (``image``: its path relative to the report;
    None: a tile saying the policy has no episodes), the label and class with the episodes'
    agreement, the weights and seed, and the explanation. Every text is escaped."""
    e = lambda v: html.escape("" if v is None or v != v else str(v), quote=True)  # noqa: E731
    cid, label = str(row["candidate"]), row.get("label", "")
    agree = row.get("label_agreement", float("nan"))
    img = (
        f'<img src="{e(image)}" alt="{e(cid)}: storyboard and scale force" width="384">'
        if image
        else f"<p><i>no episodes ({e(row.get('status', '?'))}: {e(row.get('reason', ''))})</i></p>"
    )
    return (
        f'<div class="tile" id="tile-{e(cid)}" data-candidate="{e(cid)}" '
        f'data-label="{e(label)}">{img}'
        f'<p class="tile-label"><b>{e(label) or "unlabelled"}</b> ({e(row.get("label_class", ""))}'
        f", {_num(agree, '{:.0%}')} of episodes)</p>"
        f'<p class="tile-weights">w_t {_num(row.get("w_t"))} s, w_e {_num(row.get("w_e"))}, '
        f"seed {e(row.get('seed', '?'))}: {e(cid)}</p>"
        f'<p class="tile-why">{e(row.get("label_explanation", ""))}</p></div>'
    )


def gallery(
    run: RunData, fig_dir: Path, storyboard: Storyboard | None = None
) -> tuple[list[str], dict[str, float]]:
    """(the gallery section's Markdown lines, candidate -> mean effort over its episodes).

    Writes one tile image per finished candidate with episodes to ``fig_dir`` (its first
    episode's storyboard when ``storyboard`` is given, every episode's scale force); the
    efforts come from the same records, read once (``EpisodeRecord.effort``, the per-step
    effort term, averaged over each episode and then over the episodes)."""
    cands = run.candidates
    md = [
        "## Gallery: every policy",
        "",
        "One tile per policy: the storyboard of its first evaluation episode (start, middle of "
        "the pour, end) and the scale force of every episode (the first thick; target force "
        "dashed, the first episode's time to target dotted), its label, the label's "
        "explanation, its weights.",
        "",
        '<div class="gallery">',
    ]
    effort: dict[str, float] = {}
    for _, row in cands[cands["status"] == "done"].iterrows():
        cid = str(row["candidate"])
        records = run.episodes(cid)
        if not records:
            md.append(tile_html(row, None))
            continue
        effort[cid] = float(np.mean([np.mean(r.effort) for r in records]))
        board = storyboard(records[0]) if storyboard is not None else None
        fig = figures.tile_figure(records, board)
        png = figures.save_figure(fig, fig_dir / tile_stem(cid), ("png",), dpi=TILE_DPI)[0]
        md.append(tile_html(row, f"{fig_dir.name}/{png.name}"))
    md.append("</div>")
    left = cands[cands["status"] != "done"]
    if len(left):
        md += ["", f"Not shown: {len(left)} candidates not done ({', '.join(left['candidate'])})."]
    return md + [""], effort
