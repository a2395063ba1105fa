"""What an atlas run finishes with: labels, the filled map, recordings and the report.

As :func:`evorew.pipeline.finish_run`, with the filled weight -> skill map drawn between the
labels and the report (``RUN/atlas/atlas_map.png`` and ``.pdf``; the report shows it).
"""

from __future__ import annotations

import os
from pathlib import Path

from evorew.atlas.figure import atlas_map_figure
from evorew.atlas.run import atlas_dir, config_of
from evorew.atlas.weights import grid_points
from evorew.search.store import RunStore

MAP = "atlas_map"


def draw_map(run: str | os.PathLike) -> list[Path]:
    """Draw the filled map of the labelled run at ``run``; returns the PNG and PDF paths."""
    from evorew.record.figures import save_figure

    store = RunStore.open(run)
    points = [(w.w_t, w.w_e) for _, _, w in grid_points(config_of(store).search)]
    fig = atlas_map_figure(store.candidates(), grid_points=points)
    return save_figure(fig, atlas_dir(run) / MAP)


def finish_atlas(run: str | os.PathLike, storyboards: bool | None = None) -> None:
    """Label the run's points, draw the map, write the recordings and the report."""
    from evorew.behaviour.labelling import summary
    from evorew.pipeline import label_run, renderable
    from evorew.pour.render import storyboard
    from evorew.record.recordings import write_run_recordings
    from evorew.record.report import write_report

    run = Path(run)
    cands, episodes, _ = label_run(run)
    print(summary(cands, episodes))
    draw_map(run)
    write_run_recordings(run, verbose=False)
    boards = renderable(run) if storyboards is None else storyboards
    report = write_report(run, storyboard=storyboard if boards else None)
    print(f"report: {report.with_suffix('.html')} | atlas map: {atlas_dir(run) / MAP}.png")
