"""``evorew demo``: the main job end to end on a small embedded default.

A reward-mutation grid trained with PPO on the pouring task, then labelled automatically,
recorded to rerun and reported (:func:`evorew.pipeline.run_pipeline`). It resumes if the run
directory already holds a started run.
"""

from __future__ import annotations

from pathlib import Path

from evorew import resources

PROFILES = ("demo",)


def profile_path(name: str) -> Path:
    """Path of an embedded config profile (``evorew/configs/<name>.toml``, found through the
    package: :func:`evorew.resources.profile`)."""
    return resources.profile(name)


def run_demo(out: str, profile: str = "demo", overrides: list[str] | tuple = ()) -> int:
    """Run (or resume) the demo into ``out``; prints where the report and recordings are."""
    from evorew.config import ConfigError, load_config
    from evorew.pipeline import renderable, run_pipeline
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
