"""Reproduce the paper's experiment with evorew, at one of three scales (profiles).

    python paper_repro/run.py --profile smoke --out runs/smoke
    python paper_repro/run.py --profile paper --out runs/paper --executor ray --address HOST:6379

Profiles (``paper_repro/profiles/<name>.toml``, :class:`evorew.search.config.SearchConfig`):

* ``smoke``: a 2 x 2 grid, 1 seed, a tiny PPO budget, 2 evaluation episodes (minutes; CI);
* ``quick``: all 25 configurations, 1 seed, a reduced budget;
* ``paper``: 25 configurations x 3 seeds x 10 evaluation episodes, the default PPO budget.

The run goes grid -> labels -> rerun recordings -> report
(:func:`evorew.pipeline.run_pipeline`). If ``OUT/run.json`` exists the run is resumed (run the
same command again): finished candidates are kept, and only ``budget.*`` and where the run
executes (``--executor``, ``--address``) may differ from the saved config. It ends by printing
the comparison with the paper (class counts against 16 / 4 / 5 of 25, fast vs slow time to
target against ~5.5 s / ~7.5 s, where the weight -> skill map is), which is also in
``OUT/report/report.md``.

Every invocation is recorded as a slice in ``OUT/paper_repro_slices.json`` (command, commit,
machine, wall time, phase times, how it stopped; :mod:`slices`), which ``export.py`` writes into
the result's README. ``--estimate FROM`` projects the profile's wall time from a measured run
(a run directory or an export folder) instead of running anything.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from evorew.config import ConfigError, apply_overrides, from_dict, load_config, to_dict
from evorew.search.config import BudgetConfig, SearchConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import slices  # noqa: E402  (paper_repro/slices.py, beside this script)

PROFILES_DIR = Path(__file__).resolve().parent / "profiles"
PROFILES = ("smoke", "quick", "paper")


def profile_path(name: str) -> Path:
    """The TOML file of profile ``name`` (one of :data:`PROFILES`, or a path to a file)."""
    path = PROFILES_DIR / f"{name}.toml" if name in PROFILES else Path(name)
    if not path.is_file():
        raise ConfigError(f"no profile {name!r}: choose one of {PROFILES} or give a .toml path")
    return path


def build_config(
    profile: str, overrides: list[str], executor: str | None = None, address: str | None = None
) -> SearchConfig:
    """The config of a new run: the profile, then ``overrides`` (``key=value``), then the
    executor and Ray address when given."""
    extra = [f"executor={executor}"] * bool(executor) + [f'address="{address}"'] * bool(address)
    return load_config(SearchConfig, profile_path(profile), [*overrides, *extra])


def _diff(a: dict, b: dict, where: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts."""
    out = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _diff(x, y, f"{where}{k}.")
        elif x != y:
            out.append(f"{where}{k}")
    return out


def resume_kwargs(
    run_dir: Path,
    profile: str | None,
    overrides: list[str],
    executor: str | None = None,
    address: str | None = None,
) -> dict:
    """Arguments of :func:`evorew.search.loop.resume` for the started run at ``run_dir``.

    The profile (when given) and ``overrides`` are compared with the run's saved config, so the
    command that started a run resumes it unchanged. Only ``budget.*`` and where the run
    executes (:data:`evorew.search.loop.RESUME_CHANGES`, ``--executor``, ``--address``) may
    differ; any other difference is a :class:`ConfigError` naming the keys.
    """
    from evorew.search.loop import RESUME_CHANGES
    from evorew.search.store import RunStore

    saved = to_dict(from_dict(SearchConfig, RunStore.open(run_dir).meta["config"]))
    base = to_dict(load_config(SearchConfig, profile_path(profile))) if profile else saved
    extra = [f"executor={executor}"] * bool(executor) + [f'address="{address}"'] * bool(address)
    wanted = to_dict(from_dict(SearchConfig, apply_overrides(base, [*overrides, *extra])))
    changed = _diff(saved, wanted)
    bad = [k for k in changed if not k.startswith("budget.") and k not in RESUME_CHANGES]
    if bad:
        raise ConfigError(
            f"{run_dir} holds a run started with another config ({', '.join(bad)} differ); "
            "a resumed run keeps its config except budget.* and where it runs "
            f"({', '.join(RESUME_CHANGES)}). Use a new --out to start afresh."
        )
    out: dict = {k: wanted[k] for k in changed if k in RESUME_CHANGES}
    if any(k.startswith("budget.") for k in changed):
        out["budget"] = from_dict(BudgetConfig, wanted["budget"], "budget.")
    return out


def comparison(run_dir: Path) -> str:
    """The comparison of the run with the paper (the same text as in the report), with the
    absolute path of the weight -> skill map figure."""
    from evorew.record.report import WEIGHT_MAP, paper_comparison

    cands = pd.read_parquet(run_dir / "candidates.parquet")
    fig = (run_dir / "report" / "figures" / f"{WEIGHT_MAP}.png").resolve()
    return paper_comparison(cands, str(fig) if fig.is_file() else None)


def _measured(source: Path) -> pd.DataFrame:
    """The candidates table of a measured run (``candidates.parquet``) or export
    (``candidates.csv``)."""
    for name, read in (("candidates.parquet", pd.read_parquet), ("candidates.csv", pd.read_csv)):
        if (source / name).is_file():
            return read(source / name)
    raise ValueError(f"{source} holds neither candidates.parquet nor candidates.csv")


def estimate(config: SearchConfig, source: Path, concurrent: int | None = None) -> dict:
    """The wall time ``config`` would take on the machine that made ``source``, projected
    from its finished candidates: training seconds per member env step (the lockstep share,
    ``train_seconds / train_env_steps``) and evaluation seconds per episode give a chunk's
    time; the chunks run in waves of ``concurrent`` at once (:func:`chunks_at_once` when not
    given). The per-step cost is the source's average: a chunk beside another on the same
    cores is slower than one alone (the quick result of 2026-12-25: 73 min alone, 83 min two
    at once), so project with the concurrency the source ran at. ``total_s`` is the sum over
    the chunks, one after another at that cost. Labelling, recordings and the report (seconds
    to minutes) are not in it; the source's population should be the config's chunk, since
    lockstep members share the machine."""
    from evorew.search.plan import plan_grid

    cands = _measured(source)
    done = cands[(cands["status"] == "done") & (cands["train_env_steps"] > 0)]
    if not len(done):
        raise ValueError(f"{source} has no finished candidate with env steps to measure")
    train_per_step = float(done["train_seconds"].sum() / done["train_env_steps"].sum())
    episodes = float(done["eval_seconds"].sum())
    n_eval = len(done) * _episodes_per_policy(source, done)
    eval_per_episode = episodes / n_eval
    policies = len(plan_grid(config)[0])
    train_s = policies * config.ppo.total_env_steps * train_per_step
    eval_s = policies * config.eval_episodes * eval_per_episode
    at_once = chunks_at_once(config) if concurrent is None else concurrent
    if at_once < 1:
        raise ValueError(f"chunks at once must be >= 1, got {at_once}")
    chunks = -(-policies // config.chunk)
    waves = -(-chunks // at_once)
    chunk_s = (train_s + eval_s) / policies * min(config.chunk, policies)
    return {
        "source": str(source),
        "task_differs": _task_differs(source, config),
        "source_policies": int(len(done)),
        "train_s_per_member_env_step": train_per_step,
        "eval_s_per_episode": eval_per_episode,
        "policies": policies,
        "env_steps_per_policy": config.ppo.total_env_steps,
        "eval_episodes": config.eval_episodes,
        "train_s": train_s,
        "eval_s": eval_s,
        "total_s": train_s + eval_s,
        "chunks": chunks,
        "chunks_at_once": at_once,
        "waves": waves,
        "chunk_s": chunk_s,
        "wall_s": waves * chunk_s,
    }


def chunks_at_once(config: SearchConfig) -> int:
    """How many chunks ``config`` trains at once on this machine: one with the local executor;
    with a locally started Ray, as many as its CPUs fit (``ray_num_cpus //
    ray_cpus_per_task``, at most ``max_in_flight``), as :class:`~evorew.search.ray_executor.
    RayExecutor` submits them. A cluster's size is not known here: one, unless told."""
    if config.executor != "ray" or config.address:
        return 1
    fits = max(1, int(config.ray_num_cpus // max(config.ray_cpus_per_task, 1e-9)))
    return min(fits, config.max_in_flight) if config.max_in_flight else fits


def _episodes_per_policy(source: Path, done: pd.DataFrame) -> float:
    """Evaluation episodes per policy of a measured run or export."""
    if (source / "episodes.csv").is_file():
        eps = pd.read_csv(source / "episodes.csv", usecols=["candidate"])
        return float(eps["candidate"].isin(done["candidate"]).sum() / len(done))
    return float(
        from_dict(
            SearchConfig, json.loads((source / "run.json").read_text())["config"]
        ).eval_episodes
    )


def _task_differs(source: Path, config: SearchConfig) -> list[str] | None:
    """The task keys in which the measured run's task (its run.json, or an export's
    findings.json) differs from ``config``'s; None when the source does not say."""
    task = None
    if (source / "run.json").is_file():
        task = json.loads((source / "run.json").read_text()).get("config", {}).get("task")
    elif (source / "findings.json").is_file():
        task = json.loads((source / "findings.json").read_text())["provenance"].get("task")
    if not isinstance(task, dict):
        return None
    return _diff(task, to_dict(config.task))


def estimate_text(e: dict) -> str:
    """The projection of :func:`estimate`, in words."""
    differs = e.get("task_differs")
    warn = (
        f"\nwarning: measured on another task ({', '.join(differs)} differ): re-measure on "
        "this one (e.g. a --profile quick run) for a projection that holds"
        if differs
        else ""
    )
    return (
        f"projected from {e['source']} ({e['source_policies']} policies): "
        f"{e['train_s_per_member_env_step'] * 1e6:.0f} s of training per million member env "
        f"steps, {e['eval_s_per_episode']:.2f} s per evaluation episode\n"
        f"{e['policies']} policies x {e['env_steps_per_policy']:,} env steps: training "
        f"{e['train_s'] / 3600:.2f} h; x {e['eval_episodes']} episodes: evaluation "
        f"{e['eval_s'] / 3600:.2f} h; {e['total_s'] / 3600:.2f} h of chunks, one after "
        f"another\n{e['chunks']} chunks of {e['chunk_s'] / 60:.0f} min, {e['chunks_at_once']} "
        f"at once ({e['waves']} waves): {e['wall_s'] / 3600:.2f} h wall time on that machine "
        "(labels, recordings and the report not included; --concurrent N, or --executor ray, "
        "for chunks side by side)" + warn
    )


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="paper_repro/run.py",
        description=__doc__.split("\n\n")[0],
        epilog="See paper_repro/README.md for what each profile costs.",
    )
    p.add_argument(
        "--profile",
        help=f"one of {PROFILES} or a .toml path (default smoke; when resuming, checked "
        "against the run's saved config)",
    )
    p.add_argument("--out", type=Path, help="run directory (resumed if started)")
    p.add_argument(
        "--estimate",
        type=Path,
        metavar="FROM",
        help="print the profile's projected wall time from the measured run FROM (a run "
        "directory or an export folder with candidates.csv) and exit",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set ppo.total_env_steps=2048 (repeatable)",
    )
    p.add_argument(
        "--concurrent",
        type=int,
        metavar="N",
        help="with --estimate: chunks that train at once (default: what --executor and the "
        "profile give on this machine; a Ray cluster's is not known: say it)",
    )
    p.add_argument("--executor", choices=("local", "ray"), help="where chunks train")
    p.add_argument("--address", help="Ray cluster to join, e.g. HOST:6379 (with --executor ray)")
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="when resuming, train the failed policies again (a chunk lost with its worker "
        "goes on from its saved training state, where it kept one); without it they stay "
        "failed",
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    from evorew.pipeline import renderable, run_pipeline
    from evorew.search.store import StoreError

    args = parse_args(argv)
    if args.estimate is not None:
        try:
            config = build_config(
                args.profile or "paper", args.overrides, args.executor, args.address
            )
            print(estimate_text(estimate(config, args.estimate, args.concurrent)))
        except (ConfigError, OSError, ValueError) as e:
            print(f"paper_repro/run.py: {e}", file=sys.stderr)
            return 2
        return 0
    if args.out is None:
        print("paper_repro/run.py: --out RUN is needed (or --estimate FROM)", file=sys.stderr)
        return 2
    run_dir: Path = args.out
    started = (run_dir / "run.json").exists()
    try:
        if started:
            print(f"{run_dir} holds a started run: resuming it (finished candidates are kept)")
            kwargs = resume_kwargs(
                run_dir, args.profile, args.overrides, args.executor, args.address
            )
            kwargs["retry_failed"] = args.retry_failed
            config = None
        else:
            if args.retry_failed:
                raise ConfigError(f"--retry-failed resumes a run, and {run_dir} holds none")
            profile = args.profile or "smoke"
            config = build_config(profile, args.overrides, args.executor, args.address)
            kwargs = {}
            print(f"profile {profile}: {run_dir}")
    except (ConfigError, StoreError) as e:
        print(f"paper_repro/run.py: {e}", file=sys.stderr)
        return 2
    record = slices.Slice(
        run_dir,
        slices.command_line("paper_repro/run.py", list(sys.argv[1:] if argv is None else argv)),
    )
    try:
        times = run_pipeline(
            run_dir, config, resume=started, storyboards=renderable(run_dir, config), **kwargs
        )
    except StoreError as e:
        record.end(f"error: {e}")
        print(f"paper_repro/run.py: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        record.end("interrupted")
        print(f"interrupted; run the same command again to resume {run_dir}", file=sys.stderr)
        return 130
    from evorew.search.store import RunStore

    record.end(RunStore.open(run_dir).meta.get("last_stop", "complete"), times)
    print("\n" + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()))
    print("\n## Comparison with the paper\n")
    print(comparison(run_dir))
    print(f"\nreport:     {run_dir / 'report' / 'report.md'} (and report.html)")
    print(f"recordings: {run_dir / 'recordings'}/*.rrd  (evorew review {run_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
