"""``evorew demo``: the main job end to end on a small embedded default.

A reward-mutation grid trained with PPO on the pouring task, then labelled automatically,
recorded to rerun and reported. It resumes if the run directory already holds a started run.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from evorew import resources

PROFILES = ("demo",)


def profile_path(name: str) -> Path:
    """Path of an embedded config profile (``evorew/configs/<name>.toml``, found through the
    package: :func:`evorew.resources.profile`)."""
    return resources.profile(name)


def finish_run(run_dir: str | Path, storyboards: bool | None = None, live=None) -> dict:
    """Label a run's policies, write its rerun recordings and its report; returns timings (s).

    Every step reads the run store only (episode records, metrics), never re-simulates.
    ``storyboards``: draw a rendered storyboard above each skill figure of the report (default:
    when the run's records come from the real task, see :func:`renderable`). ``live`` (an
    :class:`evorew.record.live.LiveStream`) receives the labels.
    """
    from evorew.behaviour.cli import label_run, summary
    from evorew.pour.render import storyboard
    from evorew.record.recordings import write_run_recordings
    from evorew.record.report import write_report

    run_dir = Path(run_dir)
    if storyboards is None:
        storyboards = renderable(run_dir)
    times = {}
    t0 = time.perf_counter()
    cands, episodes, _ = label_run(run_dir)
    print(summary(cands, episodes))
    if live is not None:
        live.labels(cands)
    times["label"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_run_recordings(run_dir, verbose=False)
    times["record"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = write_report(run_dir, storyboard=storyboard if storyboards else None)
    times["report"] = time.perf_counter() - t0
    print(f"report: {report.with_suffix('.html')} | recordings: {run_dir / 'recordings'}/")
    return times


def run_pipeline(
    run_dir: Path, config=None, resume: bool = False, storyboards: bool = True, **resume_kwargs
) -> dict:
    """Search (grid) -> label -> recordings -> report for ``run_dir``; returns timings (s).

    Args:
      run_dir: the run directory.
      config: the ``SearchConfig`` of a new grid run (ignored when resuming).
      resume: continue the run already in ``run_dir`` (:func:`evorew.search.loop.resume`).
      storyboards: draw a rendered storyboard above each skill figure of the report (needs
        records of the real task; the fake backend's records cannot be rendered).
      resume_kwargs: passed to :func:`evorew.search.loop.resume` (``budget``, ``executor``,
        ``address``, ...).
    """
    from evorew.search import loop
    from evorew.search.progress import Progress

    t0 = time.perf_counter()
    progress = Progress(run_dir, total=0)
    try:
        if resume:
            store = loop.resume(run_dir, live=progress, **resume_kwargs)
        else:
            store = loop.run_grid(config, run_dir, live=progress)
    finally:
        progress.close()
    times = {"search": time.perf_counter() - t0}
    stop = store.meta.get("last_stop", "complete")
    if stop != "complete":
        print(f"stopped ({stop}): {progress.line()}; run the same command again to go on")
    times.update(finish_run(run_dir, storyboards))
    return times


def renderable(run_dir: Path, config=None) -> bool:
    """Whether the run's episodes can be rendered as storyboards: not for the fake backend
    (its records are synthetic). ``config`` is a new run's config; else run.json's is read."""
    if config is not None:
        return config.backend != "fake"
    meta = json.loads((Path(run_dir) / "run.json").read_text())
    return meta.get("config", {}).get("backend", "ppo") != "fake"


def run_demo(out: str, profile: str = "demo", overrides: list[str] | tuple = ()) -> int:
    """Run (or resume) the demo into ``out``; prints where the report and recordings are."""
    from evorew.config import ConfigError, load_config
    from evorew.search.config import SearchConfig
    from evorew.search.loop import resolve_init_from

    run_dir = Path(out)
    started = (run_dir / "run.json").exists()
    try:
        config = None if started else load_config(SearchConfig, profile_path(profile), overrides)
        # the profile's init_from (assets/baseline_pour.npz) is the shipped policy, from any cwd
        config = config and resolve_init_from(config)
    except (ConfigError, FileNotFoundError, ValueError) as e:
        print(f"evorew demo: {e}")
        return 2
    if started:
        print(f"{run_dir} holds a started run: resuming it (delete it to start afresh)")
    times = run_pipeline(run_dir, config, resume=started, storyboards=renderable(run_dir, config))
    print("\n" + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()))
    if renderable(run_dir):
        from evorew.skills.catalog import format_skills, run_skills

        print("\nskills found, with the weights each came from (w_t, w_e):")
        print(format_skills(run_skills(run_dir)))
    print(f"report:     {run_dir / 'report' / 'report.html'} (and report.md)")
    print(f"recordings: {run_dir / 'recordings'}/*.rrd")
    print(f"review:     evorew review {run_dir}    (rerun viewer; --web for the browser)")
    print(
        f"skills:     evorew skills {run_dir}    (then `evorew skills export {run_dir} --out DIR`)"
    )
    return 0
