"""``evorew demo``: the main job end to end on a small embedded default.

A reward-mutation grid trained with PPO on the pouring task, then labelled automatically,
recorded to rerun and reported (:func:`evorew.pipeline.run_pipeline`). It resumes if the run
directory already holds a started run.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

PROFILES = ("demo",)


def profile_path(name: str) -> Path:
    """Path of an embedded config profile (``evorew/configs/<name>.toml``)."""
    path = Path(str(resources.files("evorew") / "configs" / f"{name}.toml"))
    if not path.exists():
        known = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise FileNotFoundError(
            f"no embedded profile {name!r}; choose from {known}, "
            "or pass a config file to `evorew grid --config FILE`"
        )
    return path


def run_demo(out: str, profile: str = "demo", overrides: list[str] | tuple = ()) -> int:
    """Run (or resume) the demo into ``out``; prints where the report and recordings are."""
    from evorew.config import ConfigError, load_config
    from evorew.pipeline import renderable, run_pipeline
    from evorew.search.config import SearchConfig

    run_dir = Path(out)
    started = (run_dir / "run.json").exists()
    try:
        config = None if started else load_config(SearchConfig, profile_path(profile), overrides)
    except (ConfigError, FileNotFoundError, ValueError) as e:
        print(f"evorew demo: {e}")
        return 2
    if config is not None and config.init_from and not Path(config.init_from).exists():
        # the embedded profile names the repository's assets/: find them from any directory
        repo = Path(__file__).resolve().parents[1]
        if (repo / config.init_from).exists():
            config = dataclasses.replace(config, init_from=str(repo / config.init_from))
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
