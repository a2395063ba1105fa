"""Does the atlas steer the search? ``evorew explore --from-atlas`` against ``evorew explore``
(issue 19, item 4), at the same env-step budget, seed and config.

    python benchmarks/atlas_steers.py --atlas ATLAS_RUN --runs DIR [--population 3]
        [--generations 1] [--seed 0] [--profile quick] [--grid paper_repro/results/quick]
        [--only plain|atlas | --analyse-only] [--out paper_repro/results/atlas/steered]
        [--set KEY=VALUE ...]

It trains (or resumes, or leaves alone when finished) two explore runs that differ only in
where generation 0 starts, after the baseline:

* ``DIR/explore_plain``: Gaussian mutations of the baseline (``evorew explore``);
* ``DIR/explore_atlas``: the labelled atlas's label boundaries, rarest labels first
  (``evorew explore --from-atlas ATLAS_RUN``: :func:`evorew.atlas.boundaries.start_weights`).

Both train ``--population`` children per generation for ``--generations`` generations (later
generations fine-tune novelty-selected parents, as explore does), so their env steps are equal
by construction. ``--only`` trains one of them, so that two processes (one per core) can train
them side by side; the analysis is written when both have finished (``--analyse-only``: from
the runs as they are, counting the finished policies within the steps both have spent).

For each run it counts, in its planning order, the distinct labels and the distinct skills (a
label of the original or other-task class; ``paper_repro/compare_explore.py``'s counting), the
skills per million env steps and the env steps until each label was first found, under two
rulers:

* ``own``: the run's own labeller (``evorew label RUN``, fitted on its few policies);
* ``grid``: the grid's label model (fitted on the grid's episodes, as
  ``benchmarks/atlas_vs_grid.py`` labels the atlas), one ruler for both runs and the atlas.

The steered run's skills per env step are given twice: for its own steps, and with the atlas's
training steps added (what steering costs when the atlas is trained for it alone).

Writes ``--out``: ``steered.json`` (everything), ``steered.csv`` (per run and ruler) and
``README.md`` (the command, commit, machine, wall time and the verdict).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_repro"))
sys.path.insert(0, str(ROOT / "benchmarks"))
import atlas_vs_grid  # noqa: E402  (the grid's label model)
import compare_explore  # noqa: E402  (the counting of skills)
import run as paper_run  # noqa: E402  (profiles, config diffs)

from evorew.config import ConfigError, from_dict, to_dict  # noqa: E402
from evorew.search.config import BudgetConfig, SearchConfig  # noqa: E402

METHODS = ("plain", "atlas")
RULERS = ("own", "grid")


def method_configs(
    base: SearchConfig, starts: tuple, population: int, generations: int, seed: int
) -> dict[str, SearchConfig]:
    """The two runs' configs: ``base`` with explore's population, generations and seed; the
    atlas's run also starts at ``starts``."""
    plain = dataclasses.replace(
        base,
        seed=seed,
        population=population,
        chunk_size=0,
        selection="novelty",
        start_weights=(),
        budget=BudgetConfig(max_generations=generations, max_wall_s=base.budget.max_wall_s),
    )
    return {"plain": plain, "atlas": dataclasses.replace(plain, start_weights=starts)}


def train(run_dir: Path, config: SearchConfig) -> str:
    """Start, resume or leave alone (finished) the explore run at ``run_dir``; label it.
    A started run with another config (but for where it runs and its budget) is an error."""
    from evorew.pipeline import label_run
    from evorew.search import loop
    from evorew.search.store import RunStore

    if (run_dir / "run.json").exists():
        store = RunStore.open(run_dir)
        saved = to_dict(from_dict(SearchConfig, store.meta["config"]))
        bad = [
            k
            for k in paper_run._diff(saved, to_dict(config))
            if k not in loop.RESUME_CHANGES and not k.startswith("budget.")
        ]
        if bad:
            raise ConfigError(f"{run_dir} holds a run with another config ({', '.join(bad)})")
        t = store.candidates()
        gens = int(t["generation"].max()) + 1 if len(t) else 0
        pending = (~t["status"].isin(["done", "failed"])).any()
        if gens >= config.budget.max_generations and not pending:
            if not (t["label"].astype(str) != "").any():
                label_run(run_dir)
            return "finished"
        what = "resumed"
    else:
        what = "started"
    compare_explore.drive(run_dir, config, "explore", resume=what == "resumed")
    return what


def grid_ruler(run_dir: Path, model) -> pd.DataFrame:
    """The run's candidates table with its labels made by ``model`` (the run is not changed)."""
    from evorew.behaviour.labelling import label_episodes, policy_columns
    from evorew.pipeline import run_features

    cands, feats, _ = run_features(run_dir)
    episodes, _ = label_episodes(feats, model)
    cols = policy_columns(cands["candidate"], episodes)
    out = cands.copy()
    for c in ("label", "label_class"):
        out[c] = [cols[cid][c] for cid in out["candidate"]]
    return out


def analyse(runs: Path, model, atlas_steps: int) -> dict:
    """Per run and ruler: compare_explore's counts within the runs' common env steps."""
    tables = {m: pd.read_parquet(runs / f"explore_{m}" / "candidates.parquet") for m in METHODS}
    budget = min(int(t["train_env_steps"].sum()) for t in tables.values())
    per, firsts = [], []
    for m in METHODS:
        for ruler in RULERS:
            t = tables[m] if ruler == "own" else grid_ruler(runs / f"explore_{m}", model)
            first, summary = compare_explore.found(t, budget)
            row = {"method": m, "ruler": ruler, **summary}
            if m == "atlas":
                steps = summary["env_steps"] + atlas_steps
                row["skills_per_million_env_steps_with_atlas"] = summary["distinct_skills"] / (
                    steps / 1e6
                )
            per.append(row)
            firsts.append(first.assign(method=m, ruler=ruler))
    by = {(r["method"], r["ruler"]): r for r in per}
    ratios = {}
    for ruler in RULERS:
        p = by[("plain", ruler)]["skills_per_million_env_steps"]
        a = by[("atlas", ruler)]["skills_per_million_env_steps"]
        ratios[ruler] = a / p if p and p > 0 else (math.inf if a and a > 0 else math.nan)
    weights = {  # of the finished policies, in planning order
        m: [
            (round(float(r.w_t), 3), round(float(r.w_e), 3))
            for r in t.itertuples()
            if r.status in ("done", "failed")
        ]
        for m, t in tables.items()
    }
    return {
        "budget_env_steps": budget,
        "atlas_env_steps": atlas_steps,
        "ratio_atlas_over_plain": ratios,
        "more_skills_per_env_step": {k: bool(v > 1) for k, v in ratios.items() if v == v},
        "weights": weights,
        "per_run": per,
        "_first": pd.concat(firsts, ignore_index=True),
    }


def statement(result: dict) -> str:
    """The verdict in one sentence, with the numbers."""
    by = {(r["method"], r["ruler"]): r for r in result["per_run"]}
    ratio = result["ratio_atlas_over_plain"]
    parts = []
    for ruler in RULERS:
        a, p = by[("atlas", ruler)], by[("plain", ruler)]
        parts.append(
            f"{ruler} labeller: from the atlas {a['distinct_skills']} skills "
            f"({', '.join(a['skills']) or 'none'}), without {p['distinct_skills']} "
            f"({', '.join(p['skills']) or 'none'}), ratio {ratio[ruler]:.2f}"
        )
    with_atlas = by[("atlas", "grid")]["skills_per_million_env_steps_with_atlas"]
    plain = by[("plain", "grid")]["skills_per_million_env_steps"]
    return (
        f"At {result['budget_env_steps']:,} env steps each: " + "; ".join(parts) + ". With the "
        f"atlas's {result['atlas_env_steps']:,} training steps counted, the steered search finds "
        f"{with_atlas:.3f} skills per million env steps (grid labeller), against {plain:.3f}"
    )


def write(out: Path, result: dict, argv: list[str], wall: float) -> None:
    from evorew.io import atomic_write_bytes
    from evorew.versions import source_commit

    out.mkdir(parents=True, exist_ok=True)
    first = result.pop("_first")
    cols = ["method", "ruler", "policies", "env_steps", "distinct_labels", "distinct_skills"]
    cols += ["skills_per_million_env_steps", "skills_per_million_env_steps_with_atlas"]
    table = pd.DataFrame(result["per_run"])
    csv = table[[c for c in cols if c in table]].assign(
        labels=table["labels"].map("; ".join), skills=table["skills"].map("; ".join)
    )
    atomic_write_bytes(out / "steered.csv", csv.to_csv(index=False).encode())
    atomic_write_bytes(out / "first_found.csv", first.to_csv(index=False).encode())
    result["statement"] = statement(result)
    text = json.dumps(result, indent=1, default=str) + "\n"
    atomic_write_bytes(out / "steered.json", text.encode())
    from evorew.record.report import markdown_table

    md = [
        "# Does the atlas steer the search?",
        "",
        "Made by `benchmarks/atlas_steers.py`; nothing here is edited by hand.",
        "",
        f"- command: `python benchmarks/atlas_steers.py {shlex.join(argv)}`",
        f"- commit: `{source_commit()}`",
        f"- machine: {os.cpu_count()} CPU cores, {platform.machine()}, {platform.system()}",
        f"- wall time of this command: {wall / 60:.1f} min (training included only where this "
        "invocation trained; `train_seconds` of each run's table has every policy's)",
        "",
        f"**{result['statement']}.**",
        "",
        markdown_table(csv),
        "",
        "Weights (w_t, w_e) of the finished policies, in the order they were planned:",
        "",
        *(f"- {m}: {w}" for m, w in result["weights"].items()),
        "",
        "Files: `steered.json`, `steered.csv`, `first_found.csv` (env steps until each label "
        "was first found, per run and ruler).",
        "",
    ]
    atomic_write_bytes(out / "README.md", "\n".join(md).encode())


def main(argv: list[str] | None = None) -> int:
    from evorew.atlas.boundaries import start_weights
    from evorew.search.store import RunStore, StoreError

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--atlas", type=Path, required=True, help="a labelled atlas run")
    p.add_argument("--runs", type=Path, required=True, help="folder of the two explore runs")
    p.add_argument("--profile", default="quick", help="profile or .toml (default quick)")
    p.add_argument("--grid", type=Path, default=ROOT / "paper_repro/results/quick")
    p.add_argument("--population", type=int, default=3)
    p.add_argument("--generations", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", choices=METHODS, help="train only this run (then no analysis)")
    p.add_argument(
        "--analyse-only", action="store_true", help="write the outputs from the runs as they are"
    )
    p.add_argument("--out", type=Path, default=ROOT / "paper_repro/results/atlas/steered")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if args.population < 2 or args.generations < 1:
        p.error("--population must be >= 2 (the baseline and a start) and --generations >= 1")
    t0 = time.perf_counter()
    try:
        base = paper_run.build_config(args.profile, args.overrides)
        starts = start_weights(args.atlas)
        configs = method_configs(base, starts, args.population, args.generations, args.seed)
        for m in [] if args.analyse_only else [args.only] if args.only else METHODS:
            print(f"{m}: {args.runs / f'explore_{m}'}", flush=True)
            print(f"  {train(args.runs / f'explore_{m}', configs[m])}", flush=True)
    except (ConfigError, StoreError, ValueError) as e:
        print(f"benchmarks/atlas_steers.py: {e}", file=sys.stderr)
        return 2
    if args.only and not args.analyse_only:
        return 0
    missing = [m for m in METHODS if not (args.runs / f"explore_{m}/candidates.parquet").is_file()]
    if missing:
        print(
            f"benchmarks/atlas_steers.py: no run of {', '.join(missing)} under {args.runs} to "
            "compare: train it first (drop --analyse-only, or --only it)",
            file=sys.stderr,
        )
        return 2
    model = atlas_vs_grid.grid_label_model(args.grid)
    atlas_steps = int(RunStore.open(args.atlas).meta.get("atlas_env_steps", 0))
    result = analyse(args.runs, model, atlas_steps)
    argv = list(sys.argv[1:] if argv is None else argv)
    write(args.out, result, argv, time.perf_counter() - t0)
    print(result["statement"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
