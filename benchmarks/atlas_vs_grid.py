"""Does the skill atlas agree with the independently trained grid, at a fifth of its cost?

Trains the atlas (``evorew atlas``) at a budget of ``--fraction`` (default 1/5) of the grid
run's env steps, evaluates its lattice and, exactly, the grid's own points (``evorew atlas
point``), labels it, and compares it with the grid run at the grid's points.

The atlas is labelled by the grid's labeller (``--labeller grid``, the default): the label
model fitted on the grid's own episodes (as ``evorew label`` fitted it on the grid run; from an
exported result, its ``episodes.csv``), applied to the atlas's episodes, so that one ruler
names both (its speed boundaries, in paired times against each run's own baseline point, and
its clusters). ``--labeller own`` fits a model on the atlas's own episodes instead, as
``evorew label ATLAS`` does; a dense lattice is a continuum of paces with no gap for the speed
rule to split at, so that labeller calls nearly every point a base pour. Both agreements are
recorded; the run is left labelled by the one chosen.

* label agreement: the share of grid points where the atlas's label equals the grid policy's
  (aim >= 80 %), and the same for the label class;
* time to target: the median over grid points, where both reach the target, of
  ``|t_atlas - t_grid| / t_grid`` (aim <= 15 %);
* env steps: the atlas's training steps against the grid's (sum of ``train_env_steps``).

The grid run is a run directory or an exported result folder (default: the committed quick
profile, ``paper_repro/results/quick/``: its ``candidates.csv``). Writes to ``--out`` (default
``paper_repro/results/atlas/``): ``findings.json`` (the numbers, per point, and where they
disagree), ``atlas_map.png``/``.pdf`` (the filled map with the grid's policies overlaid in
their labels' colours) and ``README.md`` (command, commit, machine, wall time). A run killed
part way goes on where it stopped when the same command is given again (``--run``).

    python benchmarks/atlas_vs_grid.py [--grid paper_repro/results/quick]
        [--config paper_repro/profiles/quick.toml] [--fraction 0.2] [--run runs/atlas-bench]
        [--out paper_repro/results/atlas] [--set KEY=VALUE ...]

Compare like with like: the grid must have been trained on the task (and commit) the atlas
is trained on now; the README records both commits.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.atlas.config import load_atlas_config
from evorew.atlas.figure import atlas_map_figure
from evorew.atlas.run import MODE, add_point, resume_atlas, run_atlas
from evorew.behaviour.labelling import label_episodes
from evorew.behaviour.model import LabelModel
from evorew.io import atomic_write_bytes
from evorew.pipeline import label_run, run_features
from evorew.record.figures import save_figure
from evorew.search.store import RunStore
from evorew.versions import source_commit

AIMS = {"label_agreement": 0.80, "ttt_median_rel_diff": 0.15, "env_step_fraction": 0.20}
LABELLERS = {
    "grid": "the grid's label model (fitted on the grid's episodes)",
    "own": "a label model fitted on the atlas's own episodes",
}
GRID_COLUMNS = ("candidate", "w_t", "w_e", "label", "label_class", "time_to_target_mean")


def read_grid(path: Path) -> tuple[pd.DataFrame, dict]:
    """(the grid's done policies, what the grid run was): a run directory or a result folder
    with ``candidates.csv`` (and a README/run.json naming its commit)."""
    if (path / "candidates.csv").is_file():
        t = pd.read_csv(path / "candidates.csv", keep_default_na=False, na_values=[""])
        info = {"path": str(path)}
        readme = path / "README.md"
        if readme.is_file():
            for line in readme.read_text().splitlines():
                if line.startswith("- commit:"):
                    info["commit"] = line.split("`")[1] if "`" in line else line[9:].strip()
    elif (path / "run.json").is_file():
        store = RunStore.open(path)
        t, info = store.candidates(), {"path": str(path), "commit": store.meta.get("commit")}
    else:
        raise SystemExit(
            f"error: {path} is neither a run directory nor a result folder (candidates.csv)"
        )
    missing = [c for c in (*GRID_COLUMNS, "train_env_steps", "status") if c not in t]
    if missing:
        raise SystemExit(f"error: the grid at {path} lacks columns {missing}")
    info["env_steps"] = int(t["train_env_steps"].sum())
    done = t[t["status"] == "done"].copy()
    done["label"] = done["label"].fillna("").astype(str)
    if (done["label"] == "").any():
        raise SystemExit(f"error: the grid at {path} is not labelled (evorew label RUN)")
    return done.reset_index(drop=True), info


def grid_label_model(path: Path) -> LabelModel:
    """The label model fitted on the grid's own episodes: those of a run directory, or an
    exported result's ``episodes.csv`` (its features as exported; the model refitted on them
    gives the result's labels: ``tests/atlas/test_benchmark.py``)."""
    if (path / "episodes.csv").is_file():
        feats = pd.read_csv(path / "episodes.csv")
        feats = feats.drop(columns=[c for c in ("label", "label_class") if c in feats])
        found = path / "findings.json"
        task = json.loads(found.read_text())["provenance"].get("task") if found.is_file() else None
        feats.attrs["task"] = task
    elif (path / "run.json").is_file():
        feats = run_features(path)[1]
    else:
        raise SystemExit(f"error: {path} has no episodes (episodes.csv or a run directory)")
    model = label_episodes(feats)[1]
    if model is None:
        raise SystemExit(f"error: every episode of the grid at {path} is still pouring")
    return model


def check_same_grid(grid: pd.DataFrame, search) -> None:
    """Exit with an error unless the grid's w_t and w_e are the grid of ``search`` (the atlas's
    config): an atlas drawn over another box is not comparable."""
    g = search.grid()
    for name, want in (("w_t", g.w_t), ("w_e", g.w_e)):
        have = np.unique(grid[name].astype(float))
        if not all(np.isclose(want, h, rtol=1e-6).any() for h in have):
            raise SystemExit(
                f"error: the grid's {name} {have.round(4).tolist()} are not the atlas config's "
                f"grid {np.round(want, 4).tolist()}: give the config the grid was run with "
                "(--config its profile, and --set the overrides its README's commands name, "
                "e.g. baseline.w_t=10 for a quick run made before the grid was centred at 31.6 s)"
            )


def compare(atlas: pd.DataFrame, grid: pd.DataFrame) -> dict:
    """The findings at the grid's points (``atlas``: the atlas's rows at exactly those weights,
    in the grid's order)."""
    per = []
    for (_, g), (_, a) in zip(grid.iterrows(), atlas.iterrows(), strict=True):
        tg, ta = float(g["time_to_target_mean"]), float(a["time_to_target_mean"])
        rel = abs(ta - tg) / tg if np.isfinite(tg) and np.isfinite(ta) and tg > 0 else None
        per.append(
            {
                "w_t": float(g["w_t"]),
                "w_e": float(g["w_e"]),
                "grid": str(g["label"]),
                "atlas": str(a["label"]),
                "grid_class": str(g["label_class"]),
                "atlas_class": str(a["label_class"]),
                "ttt_grid": tg if np.isfinite(tg) else None,
                "ttt_atlas": ta if np.isfinite(ta) else None,
                "ttt_rel_diff": rel,
                "atlas_candidate": str(a["candidate"]),
            }
        )
    same = [p["grid"] == p["atlas"] for p in per]
    rels = [p["ttt_rel_diff"] for p in per if p["ttt_rel_diff"] is not None]
    both_none = sum(p["ttt_grid"] is None and p["ttt_atlas"] is None for p in per)
    return {
        "points": len(per),
        "label_agreement": float(np.mean(same)),
        "class_agreement": float(np.mean([p["grid_class"] == p["atlas_class"] for p in per])),
        "ttt_median_rel_diff": float(np.median(rels)) if rels else None,
        "ttt_compared": len(rels),
        "ttt_neither_reaches": both_none,
        "ttt_only_one_reaches": len(per) - len(rels) - both_none,
        "disagreements": [p for p, s in zip(per, same, strict=True) if not s],
        "per_point": per,
    }


def _grid_rows(store: RunStore, grid: pd.DataFrame, run: Path) -> list[str]:
    """Ids of the atlas's rows at the grid's weights: a lattice point at the same weights, else an
    added point (:func:`evorew.atlas.run.add_point`)."""
    ids = []
    for _, g in grid.iterrows():
        t = store.candidates()
        same = t[np.isclose(t["w_t"], g["w_t"]) & np.isclose(t["w_e"], g["w_e"])]
        ids.append(
            str(same["candidate"].iloc[0])
            if len(same)
            else add_point(run, float(g["w_t"]), float(g["w_e"]))
        )
    return ids


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", type=Path, default=Path("paper_repro/results/quick"))
    p.add_argument(
        "--config",
        default="paper_repro/profiles/quick.toml",
        help="the atlas's config: the grid's profile, with an optional [atlas]",
    )
    p.add_argument(
        "--fraction",
        type=float,
        default=0.2,
        help="the atlas's env steps as a share of the grid's (default 0.2)",
    )
    p.add_argument(
        "--run",
        type=Path,
        default=Path("runs/atlas-bench"),
        help="the atlas run directory (given again: resumed)",
    )
    p.add_argument("--out", type=Path, default=Path("paper_repro/results/atlas"))
    p.add_argument(
        "--labeller",
        choices=("grid", "own"),
        default="grid",
        help="label the atlas with the grid's fitted label model (default) or fit its own",
    )
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if not 0 < args.fraction <= 1:
        p.error(f"--fraction must be in (0, 1], got {args.fraction}")
    t0 = time.perf_counter()
    grid, info = read_grid(args.grid)
    config = load_atlas_config(args.config, args.overrides)
    batch = config.search.ppo.batch_size
    steps = max(batch, int(args.fraction * info["env_steps"]) // batch * batch)
    config = load_atlas_config(args.config, [*args.overrides, f"ppo.total_env_steps={steps}"])
    check_same_grid(grid, config.search)
    if (args.run / "run.json").is_file():
        if RunStore.open(args.run).meta["mode"] != MODE:
            raise SystemExit(f"error: {args.run} holds a run that is not an atlas")
        print(f"resuming {args.run}", file=sys.stderr)
        resume_atlas(args.run)
    else:
        run_atlas(config, args.run)
    store = RunStore.open(args.run)
    ids = _grid_rows(store, grid, args.run)
    # the labeller not chosen first (for the record), the chosen one last (the run keeps it);
    # the grid's is skipped when it is not chosen and the grid has no episodes
    other = "own" if args.labeller == "grid" else "grid"
    has_episodes = (args.grid / "episodes.csv").is_file() or (args.grid / "run.json").is_file()
    model = grid_label_model(args.grid) if args.labeller == "grid" or has_episodes else None
    both = {}
    for name in (other, args.labeller):
        if name == "grid" and model is None:
            continue
        cands, _, used = label_run(args.run, model=model if name == "grid" else None)
        at = cands.set_index("candidate").loc[ids].reset_index()
        both[name] = {**compare(at, grid), "speed": used.speed.describe() if used else None}
    findings = both[args.labeller]
    keys = ("label_agreement", "class_agreement", "speed")
    findings.update(
        labeller=args.labeller,
        other_labeller={"labeller": other, **{k: both[other][k] for k in keys}}
        if other in both
        else None,
    )
    meta = RunStore.open(args.run).meta
    findings.update(
        grid=info,
        atlas_run=str(args.run),
        atlas_env_steps=int(meta["atlas_env_steps"]),
        env_step_fraction=meta["atlas_env_steps"] / max(info["env_steps"], 1),
        lattice=int(meta["atlas"].get("lattice", 11)),
        aims=AIMS,
    )
    findings["meets"] = {
        "label_agreement": findings["label_agreement"] >= AIMS["label_agreement"],
        "ttt_median_rel_diff": findings["ttt_median_rel_diff"] is not None
        and findings["ttt_median_rel_diff"] <= AIMS["ttt_median_rel_diff"],
        "env_step_fraction": findings["env_step_fraction"] <= AIMS["env_step_fraction"] + 1e-9,
    }
    wall = time.perf_counter() - t0
    evaluated = RunStore.open(args.run).candidates()["eval_seconds"]
    findings.update(
        wall_s=wall,  # this invocation (a resumed run: only what was left)
        atlas_train_s=float(meta.get("atlas_train_seconds", 0.0)),  # over all invocations
        atlas_eval_s=float(evaluated.fillna(0).sum()),
    )
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(findings, indent=1, default=float) + "\n"
    atomic_write_bytes(args.out / "findings.json", text.encode())
    fig = atlas_map_figure(cands, grid=grid, title="atlas (cells) against the grid (circles)")
    save_figure(fig, args.out / "atlas_map")
    atomic_write_bytes(args.out / "README.md", readme(findings, argv, wall).encode())
    print(summary(findings))
    return 0


def summary(f: dict) -> str:
    ttt = f["ttt_median_rel_diff"]
    return (
        f"label agreement {f['label_agreement']:.0%} at {f['points']} grid points (aim >= 80 %),"
        f" classes {f['class_agreement']:.0%}; time to target: median relative difference "
        + (f"{ttt:.1%}" if ttt is not None else "n/a")
        + f" over {f['ttt_compared']} points (aim <= 15 %); env steps {f['atlas_env_steps']:,}"
        f" = {f['env_step_fraction']:.1%} of the grid's {f['grid']['env_steps']:,} (aim <= 20 %)"
    )


def _s(t: float | None) -> str:
    return "never reaches the target" if t is None else f"{t:.2f} s"


def _other_line(o: dict | None) -> list[str]:
    if not o:
        return []
    return [
        f"- labelled by {LABELLERS[o['labeller']]} instead: label agreement "
        f"{o['label_agreement']:.0%}, classes {o['class_agreement']:.0%} ({o['speed']})"
    ]


def readme(f: dict, argv: list[str] | None, wall: float) -> str:
    cmd = "python benchmarks/atlas_vs_grid.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    lines = [
        "# The skill atlas against the grid",
        "",
        "Made by `benchmarks/atlas_vs_grid.py`; nothing here is edited by hand.",
        "",
        f"- command: `{cmd.strip()}`",
        f"- commit: `{source_commit()}` (the grid's: `{f['grid'].get('commit', '?')}`)",
        f"- machine: {os.cpu_count()} CPU cores, {platform.machine()}, {platform.system()}",
        f"- wall time: {wall / 60:.1f} min for this command; the atlas trained for "
        f"{f['atlas_train_s'] / 60:.1f} min and evaluated its points in "
        f"{f['atlas_eval_s'] / 60:.1f} min over all the commands that made it",
        "",
        "## Result",
        "",
        f"- {summary(f)}",
        f"- meets: {', '.join(f'{k} {v}' for k, v in f['meets'].items())}",
        f"- labelled by {LABELLERS[f['labeller']]}: {f['speed']}",
        *_other_line(f.get("other_labeller")),
        "",
        "## Where they disagree",
        "",
    ]
    if f["disagreements"]:
        lines += ["Each with its time to target (mean over the episodes that reach it):", ""]
    else:
        lines.append("Nowhere: every grid point has the grid's label.")
    for d in f["disagreements"]:
        lines.append(
            f"- w_t {d['w_t']:g}, w_e {d['w_e']:g}: grid `{d['grid']}` ({_s(d['ttt_grid'])}), "
            f"atlas `{d['atlas']}` ({_s(d['ttt_atlas'])})"
        )
    lines += ["", "Files: `findings.json`, `atlas_map.png` / `.pdf`.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
