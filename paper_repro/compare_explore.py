"""Open-ended search against the grid: `evorew explore` (policy inheritance, novelty selection)
and the paper's grid, at the same env-step budget on the same task, N seeds each.

    python paper_repro/compare_explore.py --profile paper --seeds 0 1 \\
        --runs runs/compare_explore --out paper_repro/results/explore

For each seed s it runs (in ``RUNS/grid_s{s}`` and ``RUNS/explore_s{s}``, labelled like any run):

* the grid: every configuration of the profile once, trained with seed s: its budget B is the
  configurations x the env steps of one policy (``ppo.total_env_steps`` in whole updates);
* explore: master seed s, ``--explore-population`` children per generation (generation 0 is
  the baseline and random mutations of it, trained from scratch; later children fine-tune
  their parent with probability ``inherit_prob``), parents by novelty, stopped by
  ``budget.max_env_steps = B``.

**Resumable**: each run directory resumes (finished policies are kept, ``evorew resume``'s
machinery); run the same command again after a stop or a kill. ``--set budget.max_wall_s=S``
stops a run (and the invocation) cleanly between chunks once it has run S seconds. Every
invocation is recorded as a slice in ``RUNS/paper_repro_slices.json``.

It writes to ``--out`` (all from the run stores, nothing re-simulated):

* ``explore_vs_grid.csv``: per method and seed: policies trained within B, env steps, the
  distinct labels, the distinct skills (labels of the original or other-task class: a
  ``no policy`` or a near-miss pour is no skill) and skills per million env steps;
* ``first_found.csv``: per method, seed and label, the env steps until it was first found;
* ``explore_vs_grid.json``: the above, the means over seeds, their ratio and whether explore
  reaches the aim (>= 1.5 x the grid's distinct skills per env step), facts that explain the
  ratio, the config, the slices;
* ``skills_vs_env_steps.png``: distinct skills found against env steps, both methods;
* ``README.md``: what it shows and how it was made.

``--grid-from RUN`` takes the grid's side from a finished grid run of the same config with
those training seeds among its seeds (the paper profile's ``runs/paper``: seeds 0, 1, 2), so
that only explore trains.

Env steps are counted in the run's planning order (a policy's steps count when it finishes;
the members of a chunk train in lockstep, so within a chunk this order is a convention). Only
policies whose cumulative steps stay within B count, so a last explore chunk that went past B
(the budget is checked between chunks) adds nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.config import ConfigError, from_dict, to_dict
from evorew.search.config import BudgetConfig, SearchConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as paper_run  # noqa: E402  (paper_repro/run.py: profiles, config diffs)
import slices  # noqa: E402

METHODS = ("grid", "explore")
#: The aim of the issue: explore finds this many times the grid's distinct skills per env step.
AIM = 1.5
SKILL_CLASSES = ("original", "other")


def budget_steps(config: SearchConfig) -> int:
    """The grid's env-step budget with one seed: its configurations x the env steps a policy
    trains from scratch (``ppo.num_updates`` x ``ppo.batch_size``: ``ppo.total_env_steps``
    rounded down to whole updates)."""
    from evorew.search.plan import plan_grid

    one = dataclasses.replace(config, seeds=(config.seeds[0],))
    return len(plan_grid(one)[0]) * config.ppo.num_updates * config.ppo.batch_size


def method_configs(config: SearchConfig, seed: int, population: int) -> dict[str, SearchConfig]:
    """The grid's and explore's config for ``seed`` (see the module docstring)."""
    budget = budget_steps(config)
    if config.inherit_prob <= 0:
        raise ConfigError("explore must inherit: inherit_prob must be > 0 (it is 0)")
    cheapest = population * config.ppo.scaled(config.finetune_fraction).total_env_steps
    generations = int(math.ceil(budget / max(1, cheapest))) + 2
    wall = config.budget.max_wall_s  # a slice's limit, per run
    grid = dataclasses.replace(config, seeds=(seed,), budget=BudgetConfig(max_wall_s=wall))
    explore = dataclasses.replace(
        config,
        seed=seed,
        population=population,
        chunk_size=0,
        selection="novelty",
        budget=BudgetConfig(max_env_steps=budget, max_generations=generations, max_wall_s=wall),
    )
    return {"grid": grid, "explore": explore}


def finished(stop: str) -> bool:
    """Whether a run that stopped for ``stop`` (run.json's ``last_stop``) has done its part:
    the grid when complete, explore when its env-step budget is spent (or its generations)."""
    return stop == "complete" or stop.startswith("env-step budget")


def run_method(run_dir: Path, config: SearchConfig, mode: str) -> str:
    """Run (or resume, or leave alone when complete) one method's run and label it; returns
    what was done. A started run with another config is an error naming the keys."""
    from evorew.search import loop
    from evorew.search.store import RunStore

    if (run_dir / "run.json").exists():
        saved = to_dict(from_dict(SearchConfig, RunStore.open(run_dir).meta["config"]))
        wanted = to_dict(config)
        free = (*loop.RESUME_CHANGES, "budget.max_wall_s")
        bad = [k for k in paper_run._diff(saved, wanted) if k not in free]
        if bad:
            raise ConfigError(
                f"{run_dir} holds a run with another config ({', '.join(bad)} differ); use "
                "another --runs folder to start afresh"
            )
        store = RunStore.open(run_dir)
        labelled = (store.candidates()["label"] != "").any()
        if finished(store.meta.get("last_stop", "")) and labelled:
            return "complete"
        what = "resumed"
    else:
        what = "started"
    drive(run_dir, config, mode, resume=what == "resumed")
    stop = RunStore.open(run_dir).meta.get("last_stop", "complete")
    return what if finished(stop) else f"{what}, stopped: {stop}"


def drive(run_dir: Path, config: SearchConfig, mode: str, resume: bool) -> None:
    """Start the ``mode`` run of ``config`` at ``run_dir``, or resume it under ``config``'s
    budget, with a progress line; then label it."""
    from evorew.pipeline import label_run
    from evorew.search import loop
    from evorew.search.progress import Progress

    progress = Progress(run_dir, total=0)
    try:
        if resume:
            loop.resume(run_dir, live=progress, budget=config.budget)
        elif mode == "grid":
            loop.run_grid(config, run_dir, live=progress)
        else:
            loop.run_explore(config, run_dir, live=progress)
    finally:
        progress.close()
    label_run(run_dir)


def found(cands: pd.DataFrame, budget: int) -> tuple[pd.DataFrame, dict]:
    """(first_found rows, summary) of one run's candidates table within ``budget`` env steps."""
    fin = cands[cands["status"].isin(["done", "failed"])].copy()
    fin["cum_steps"] = fin["train_env_steps"].astype(np.int64).cumsum()
    within = fin[fin["cum_steps"] <= budget]
    done = within[within["status"] == "done"]
    label = done["label"].fillna("").astype(str)
    klass = done["label_class"].fillna("none").astype(str)
    rows = []
    for lab in dict.fromkeys(label[label != ""]):
        first = done[label == lab].iloc[0]
        rows.append(
            {
                "label": lab,
                "label_class": str(first["label_class"]),
                "skill": str(first["label_class"]) in SKILL_CLASSES,
                "env_steps": int(first["cum_steps"]),
                "candidate": str(first["candidate"]),
                "policies_trained": int((within["cum_steps"] <= first["cum_steps"]).sum()),
            }
        )
    first = pd.DataFrame(
        rows,
        columns=["label", "label_class", "skill", "env_steps", "candidate", "policies_trained"],
    )
    steps = int(within["cum_steps"].iloc[-1]) if len(within) else 0
    skills = sorted(label[klass.isin(SKILL_CLASSES)].unique())
    inherited = (within["init"].fillna("").astype(str) != "").sum() if "init" in within else 0
    summary = {
        "policies": int(len(within)),
        "failed": int((within["status"] == "failed").sum()),
        "inherited": int(inherited),
        "beyond_budget": int(len(fin) - len(within)),
        "env_steps": steps,
        "distinct_labels": int(label[label != ""].nunique()),
        "labels": sorted(label[label != ""].unique()),
        "distinct_skills": len(skills),
        "skills": skills,
        "skills_per_million_env_steps": len(skills) / (steps / 1e6) if steps else math.nan,
        "no_policy_share": float((klass == "none").mean()) if len(done) else math.nan,
    }
    return first, summary


def grid_from(run_dir: Path, config: SearchConfig, seed: int) -> pd.DataFrame:
    """The grid policies of training seed ``seed`` in the finished, labelled grid run at
    ``run_dir`` (e.g. the paper profile's), in its planning order; its config must be the
    grid's but for the seeds (and budget, and where it ran). A policy's result depends only on
    its weights and seed, not on the other members of its chunk, so these are the policies a
    one-seed grid would train."""
    from evorew.search import loop
    from evorew.search.plan import FINISHED
    from evorew.search.store import RunStore

    store = RunStore.open(run_dir)
    saved = from_dict(SearchConfig, store.meta["config"])
    if store.meta.get("mode") != "grid" or seed not in saved.seeds:
        raise ConfigError(f"{run_dir} is no grid run with training seed {seed}")
    free = (*loop.RESUME_CHANGES, "seeds")
    bad = [
        k
        for k in paper_run._diff(to_dict(saved), to_dict(config))
        if k not in free and not k.startswith("budget.")
    ]
    if bad:
        raise ConfigError(f"{run_dir} ran another config than the grid's ({', '.join(bad)})")
    cands = store.candidates()
    cands = cands[cands["seed"] == seed]
    if not cands["status"].isin(FINISHED).all() or not (cands["label"] != "").any():
        raise ConfigError(
            f"{run_dir} has unfinished or unlabelled policies of seed {seed}: finish it first "
            f"(python paper_repro/run.py --out {run_dir})"
        )
    return cands.reset_index(drop=True)


def analyse(
    runs: Path,
    seeds: list[int],
    budget: int,
    grids: dict[int, tuple[str, pd.DataFrame]] | None = None,
) -> dict:
    """The comparison of the runs present under ``runs`` (see the module docstring);
    ``grids``: seed -> (where, candidates) of grid policies taken from another run."""
    per, firsts = [], []
    for method in METHODS:
        for s in seeds:
            path = runs / f"{method}_s{s}"
            if method == "grid" and grids and s in grids:
                where, cands = grids[s]
            elif (path / "candidates.parquet").is_file():
                where, cands = str(path), pd.read_parquet(path / "candidates.parquet")
            else:
                continue
            first, summary = found(cands, budget)
            per.append({"method": method, "seed": s, "run": where, **summary})
            firsts.append(first.assign(method=method, seed=s))
    table = pd.DataFrame(per)
    first = pd.concat(firsts, ignore_index=True) if firsts else pd.DataFrame()
    means = {}
    for method in METHODS:
        m = table[table["method"] == method] if len(table) else table
        means[method] = {
            "seeds": [int(s) for s in m["seed"]] if len(m) else [],
            "distinct_skills_mean": float(m["distinct_skills"].mean()) if len(m) else math.nan,
            "distinct_labels_mean": float(m["distinct_labels"].mean()) if len(m) else math.nan,
            "skills_per_million_env_steps_mean": (
                float(m["skills_per_million_env_steps"].mean()) if len(m) else math.nan
            ),
        }
    g = means["grid"]["skills_per_million_env_steps_mean"]
    e = means["explore"]["skills_per_million_env_steps_mean"]
    ratio = e / g if g and math.isfinite(g) and g > 0 else (math.inf if e and e > 0 else math.nan)
    return {
        "budget_env_steps": budget,
        "aim_ratio": AIM,
        "methods": means,
        "ratio_explore_over_grid": ratio,
        "reaches_aim": bool(math.isfinite(e) and ratio >= AIM) if ratio == ratio else False,
        "per_run": per,
        "_table": table,
        "_first": first,
    }


def statement(result: dict) -> str:
    """Whether explore reaches the aim, in one sentence, with the numbers."""
    m, r = result["methods"], result["ratio_explore_over_grid"]
    g, e = m["grid"], m["explore"]
    if not g["seeds"] or not e["seeds"]:
        return "Not measured: a method has no finished run yet (run the same command again)."
    nums = (
        f"explore {e['skills_per_million_env_steps_mean']:.2f} and the grid "
        f"{g['skills_per_million_env_steps_mean']:.2f} distinct skills per million env steps "
        f"(means over seeds {e['seeds']} and {g['seeds']})"
    )
    if r != r:
        return f"Neither method found a skill within the budget: {nums}."
    verdict = "reaches" if result["reaches_aim"] else "does not reach"
    return f"Explore {verdict} the aim of {AIM:g}x: {r:.2f}x, {nums}."


def diagnosis(result: dict) -> list[str]:
    """Facts that explain the ratio: policies trained per budget, inherited ones, the share
    of policies without a skill, labels only one method found."""
    t = result["_table"]
    if not len(t):
        return []
    out = []
    for method in METHODS:
        m = t[t["method"] == method]
        if len(m):
            labels = sorted(set().union(*m["labels"]))
            out.append(
                f"{method}: {m['policies'].mean():.1f} policies within the budget per seed "
                f"({m['inherited'].mean():.1f} inherited), no-policy share "
                f"{100 * m['no_policy_share'].mean():.0f} %, labels {labels}"
            )
    by = {k: set().union(*t.loc[t["method"] == k, "skills"]) for k in METHODS}
    for a, b in (("explore", "grid"), ("grid", "explore")):
        only = sorted(by[a] - by[b])
        if only:
            out.append(f"skills only {a} found: {only}")
    return out


def skills_figure(first: pd.DataFrame, budget: int):
    """Distinct skills found against env steps: one step curve per method and seed."""
    from evorew.record import figures

    fig = figures._new_figure(6.0, 4.0)
    ax = fig.subplots()
    colors = {"grid": "tab:blue", "explore": "tab:orange"}
    styles = ["-", "--", ":", "-."]
    for (method, seed), g in first.groupby(["method", "seed"], sort=True) if len(first) else []:
        steps = np.sort(g.loc[g["skill"].astype(bool), "env_steps"].to_numpy(float))
        x = np.concatenate([[0.0], steps, [budget]]) / 1e6
        y = np.concatenate([[0], np.arange(1, len(steps) + 1), [len(steps)]])
        ax.step(
            x,
            y,
            where="post",
            color=colors[method],
            ls=styles[int(seed) % len(styles)],
            label=f"{method}, seed {seed}",
        )
    ax.axvline(budget / 1e6, color="0.5", ls=":", lw=1, label="budget")
    ax.set_xlabel("env steps [millions]")
    ax.set_ylabel("distinct skills found")
    ax.set_title("open-ended search against the grid")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def write_outputs(
    out: Path, result: dict, config: SearchConfig, runs: Path, population: int
) -> dict:
    """The CSVs, JSON, figure and README of the comparison (see the module docstring)."""
    from evorew.io import atomic_write_bytes
    from evorew.record import figures
    from evorew.record.report import markdown_table

    out.mkdir(parents=True, exist_ok=True)
    table, first = result.pop("_table"), result.pop("_first")
    cols = ["method", "seed", "policies", "failed", "inherited", "env_steps", "distinct_labels"]
    cols += ["distinct_skills", "skills_per_million_env_steps", "beyond_budget"]
    csv = table[cols].assign(
        labels=table["labels"].map("; ".join), skills=table["skills"].map("; ".join)
    ) if len(table) else pd.DataFrame(columns=cols)  # fmt: skip
    atomic_write_bytes(out / "explore_vs_grid.csv", csv.to_csv(index=False).encode())
    atomic_write_bytes(out / "first_found.csv", first.to_csv(index=False).encode())
    figures.save_figure(
        skills_figure(first, result["budget_env_steps"]), out / "skills_vs_env_steps", ("png",)
    )
    recorded = slices.read(runs)
    result.update(
        statement=statement(result),
        diagnosis=diagnosis({**result, "_table": table}),
        config={
            "grid": "every configuration of the profile, one training seed per run",
            "explore_population": population,
            "explore_selection": "novelty",
            "task": to_dict(config.task),
            "ppo_total_env_steps": config.ppo.total_env_steps,
            "inherit_prob": config.inherit_prob,
            "finetune_fraction": config.finetune_fraction,
        },
        slices=recorded,
    )
    text = json.dumps(result, indent=1, default=str) + "\n"
    atomic_write_bytes(out / "explore_vs_grid.json", text.encode())
    md = [
        "# Open-ended search against the grid",
        "",
        "Made by `paper_repro/compare_explore.py` from the run stores; nothing here is edited "
        "by hand.",
        "",
        f"**{result['statement']}**",
        "",
        f"Budget per run: {result['budget_env_steps']:,} env steps (the grid's configurations "
        f"x {config.ppo.num_updates * config.ppo.batch_size:,} per policy).",
        "",
        markdown_table(csv) if len(csv) else "_No run has finished yet._",
        "",
        "![distinct skills against env steps](skills_vs_env_steps.png)",
        "",
        "## What explains the ratio",
        "",
        *(f"- {d}" for d in result["diagnosis"]),
        "",
        "## Slices",
        "",
        *slices.markdown(recorded),
        "",
        "Files: `explore_vs_grid.csv`, `first_found.csv` (env steps until each label was first "
        "found), `explore_vs_grid.json`, `skills_vs_env_steps.png`.",
        "",
    ]
    atomic_write_bytes(out / "README.md", "\n".join(md).encode())
    return result


def _population(value: str) -> int:
    n = int(value)
    if n < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return n


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="paper_repro/compare_explore.py", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--profile", default="paper", help="profile or .toml path (default paper)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="seeds (default 0 1)")
    p.add_argument(
        "--runs", type=Path, default=Path("runs/compare_explore"), help="run directories"
    )
    p.add_argument(
        "--out", type=Path, default=Path("paper_repro/results/explore"), help="result folder"
    )
    p.add_argument(
        "--explore-population",
        type=_population,
        default=5,
        help="explore's children per generation (default 5: a fifth of the grid's 25, so "
        "that generations after the first fit in the budget)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key of both methods, e.g. --set ppo.total_env_steps=2048",
    )
    p.add_argument(
        "--grid-from",
        type=Path,
        metavar="RUN",
        help="take the grid's policies of each seed from this finished grid run (e.g. the "
        "paper profile's runs/paper) instead of training them",
    )
    p.add_argument(
        "--analyse-only", action="store_true", help="write the outputs from the runs as they are"
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    from evorew.search.store import StoreError

    args = parse_args(argv)
    try:
        config = paper_run.build_config(args.profile, args.overrides)
        plans = {s: method_configs(config, s, args.explore_population) for s in args.seeds}
        per_policy = config.ppo.num_updates * config.ppo.batch_size
        if args.explore_population * per_policy >= budget_steps(config):
            raise ConfigError(
                f"--explore-population {args.explore_population} spends the whole budget in "
                "generation 0 (from scratch, before any inheritance); give a smaller one"
            )
    except (ConfigError, ValueError) as e:
        print(f"paper_repro/compare_explore.py: {e}", file=sys.stderr)
        return 2
    try:
        grids = {
            s: (f"{args.grid_from} (seed {s})", grid_from(args.grid_from, config, s))
            for s in (args.seeds if args.grid_from else [])
        }
    except (ConfigError, StoreError) as e:
        print(f"paper_repro/compare_explore.py: {e}", file=sys.stderr)
        return 2
    argv = list(sys.argv[1:] if argv is None else argv)
    record = slices.Slice(args.runs, slices.command_line("paper_repro/compare_explore.py", argv))
    stop, phases = "complete", {}
    try:
        for s in [] if args.analyse_only else args.seeds:
            for method in [m for m in METHODS if not (m == "grid" and s in grids)]:
                run_dir = args.runs / f"{method}_s{s}"
                print(f"{method}, seed {s}: {run_dir}", flush=True)
                t0 = time.monotonic()
                what = run_method(run_dir, plans[s][method], method)
                phases[f"{method}_s{s}"] = time.monotonic() - t0
                print(f"  {what}", flush=True)
                if "stopped" in what:  # a wall-time budget: this slice ends here
                    stop = what
                    break
            if stop != "complete":
                break
    except (ConfigError, StoreError) as e:
        record.end(f"error: {e}", phases)
        print(f"paper_repro/compare_explore.py: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        record.end("interrupted", phases)
        print("interrupted; run the same command again to go on", file=sys.stderr)
        return 130
    record.end(stop, phases)
    result = analyse(args.runs, args.seeds, budget_steps(config), grids)
    result = write_outputs(args.out, result, config, args.runs, args.explore_population)
    print(result["statement"])
    print(f"results: {args.out}/ (README.md, explore_vs_grid.csv/json, first_found.csv, figure)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
