"""Export a finished paper_repro run into a small folder that can be committed, with its findings.

    python paper_repro/export.py RUN --out paper_repro/results/quick \\
        --command "python paper_repro/run.py --profile quick --out runs/quick" --wall-s 3600

Writes, from the run store only (nothing is re-simulated or edited):

* ``candidates.csv``: one row per trained policy: weights, seed, status, label, label class,
  agreement, explanation, the task figures and the training cost;
* ``episodes.csv``: one row per evaluation episode: its features (``evorew.behaviour``), the
  rubric's measurements and verdicts, and its label;
* ``report.md`` and ``figures/*.png``: the run's report (its embedded figures linked to the
  copied files instead) and figures (weight -> skill map, one panel per skill);
* ``findings.json`` and ``README.md``: what the result shows, measured from those tables (distinct
  labels, the class counts next to the paper's 16 / 4 / 5, the time to target against w_t with
  its Spearman rank correlation, fast vs slow pour times, which reward term dominates the
  return), the exact command, the commit it ran on, the machine, the wall time.

``tests/test_paper_repro.py`` checks that a committed export agrees with itself: the findings
recomputed from the CSVs, the report's class counts from the labels.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import platform
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.record.report import PAPER_COUNTS
from evorew.record.report import PAPER_TIME_TO_TARGET as PAPER_TIMES

CANDIDATE_COLUMNS = (
    "candidate",
    "w_a",
    "w_t",
    "w_e",
    "seed",
    "status",
    "reason",
    "label",
    "label_class",
    "label_agreement",
    "label_explanation",
    "time_to_target_mean",
    "poured_mean",
    "spilled_mean",
    "final_return",
    "train_env_steps",
    "train_seconds",
    "eval_seconds",
)


def findings(cands: pd.DataFrame, metrics: dict[str, pd.DataFrame] | None = None) -> dict:
    """What a labelled candidates table shows (see the module docstring); ``metrics`` (training
    curves per candidate) adds the reward terms at the end of training."""
    done = cands[cands["status"] == "done"]
    klass = done["label_class"].fillna("none").astype(str)
    counts = {k: int((klass == k).sum()) for k in PAPER_COUNTS}
    original = done[klass == "original"]
    ttt = original["time_to_target_mean"].astype(float)
    ok = np.isfinite(ttt)
    rho = (
        float(original.loc[ok, "w_t"].corr(ttt[ok], method="spearman"))
        if ok.sum() >= 3 and original.loc[ok, "w_t"].nunique() > 1
        else float("nan")
    )
    label = done["label"].fillna("").astype(str)
    speeds = {}
    for kind in PAPER_TIMES:
        m = label.str.startswith(kind)
        t = done.loc[m, "time_to_target_mean"].astype(float)
        speeds[kind] = {
            "policies": int(m.sum()),
            "time_to_target_s": float(t.mean()) if m.any() else float("nan"),
        }
    by_wt = (
        done.assign(original=klass == "original")
        .groupby("w_t")
        .agg(policies=("candidate", "size"), original=("original", "sum"))
    )
    out = {
        "policies": int(len(done)),
        "failed": int((cands["status"] == "failed").sum()),
        "distinct_labels": sorted(label.unique().tolist()),
        "class_counts": counts,
        "paper_counts": PAPER_COUNTS,
        "spearman_w_t_time_to_target": rho,
        "original_policies_with_time": int(ok.sum()),
        "pour_speeds": speeds,
        "paper_pour_times_s": PAPER_TIMES,
        "original_by_w_t": {
            f"{w:g}": {"policies": int(r["policies"]), "original": int(r["original"])}
            for w, r in by_wt.iterrows()
        },
    }
    if metrics:
        out["reward_terms"] = reward_terms(metrics)
    return out


def reward_terms(metrics: dict[str, pd.DataFrame]) -> dict:
    """Mean per-episode accuracy part and effort part of the return over each policy's last
    10 % of training, summarised over the policies: which term dominates the return."""
    acc, eff = [], []
    for m in metrics.values():
        m = m[np.isfinite(m["return"].astype(float))]
        tail = m.tail(max(1, len(m) // 10))
        acc.append(float(tail["accuracy"].mean()))
        eff.append(float(tail["effort"].mean()))
    acc, eff = np.array(acc), np.array(eff)
    share = np.abs(eff) / np.maximum(np.abs(acc) + np.abs(eff), 1e-12)
    return {
        "accuracy_part_median": float(np.median(acc)),
        "effort_part_median": float(np.median(eff)),
        "effort_share_median": float(np.median(share)),
        "effort_share_max": float(np.max(share)),
    }


def machine() -> str:
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{os.cpu_count()} CPU cores{mem}, {platform.machine()}, {platform.system()}"


def export(run: Path, out: Path, command: str, wall_s: float | None) -> dict:
    """Write the export of ``run`` to ``out`` (see the module docstring); returns findings."""
    cands = pd.read_parquet(run / "candidates.parquet")
    if "label" not in cands:
        raise SystemExit(f"{run} is not labelled: run `evorew label {run}` first")
    meta = json.loads((run / "run.json").read_text())
    out.mkdir(parents=True, exist_ok=True)
    cols = [c for c in CANDIDATE_COLUMNS if c in cands]
    cands[cols].to_csv(out / "candidates.csv", index=False)
    episodes = _episodes(run)
    episodes.to_csv(out / "episodes.csv", index=False)
    report = run / "report"
    (out / "figures").mkdir(exist_ok=True)
    md = (report / "report.md").read_text()
    for png in sorted((report / "figures").glob("*.png")):
        shutil.copyfile(png, out / "figures" / png.name)
        # the run's report embeds its figures; the export links the copied files instead
        data = base64.b64encode(png.read_bytes()).decode()
        md = md.replace(f"(data:image/png;base64,{data})", f"(figures/{png.name})")
    (out / "report.md").write_text(md)
    metrics = {
        p.parent.name: pd.read_parquet(p) for p in (run / "candidates").glob("*/metrics.parquet")
    }
    found = findings(cands[cols], metrics)
    versions = meta.get("versions", {})
    found["provenance"] = {
        "command": command,
        "commit": meta.get("commit") or "unknown",
        "machine": machine(),
        "wall_s": wall_s,
        "created": meta.get("created"),
        "versions": versions,
        "task": meta.get("config", {}).get("task"),
    }
    (out / "findings.json").write_text(json.dumps(found, indent=1, default=str) + "\n")
    (out / "README.md").write_text(readme(found, out.name))
    return found


def _episodes(run: Path) -> pd.DataFrame:
    """Episode features (with the rubric's columns) joined with the episode labels."""
    from evorew.pipeline import run_features

    _, feats, _ = run_features(run)
    labels_path = run / "labels.parquet"
    if labels_path.is_file():
        labels = pd.read_parquet(labels_path)
        keep = [c for c in ("candidate", "episode", "label", "label_class") if c in labels]
        feats = feats.merge(labels[keep], on=["candidate", "episode"], how="left")
    return feats


def _fmt(x: float, unit: str = "") -> str:
    return f"{x:.2f}{unit}" if isinstance(x, (int, float)) and np.isfinite(x) else "n/a"


def readme(f: dict, name: str) -> str:
    """The README of an export named ``name``: how it was made and what it shows."""
    p = f["provenance"]
    c, pc = f["class_counts"], f["paper_counts"]
    n = max(1, sum(c.values()))
    wall = f"{p['wall_s'] / 60:.0f} min" if p.get("wall_s") else "not recorded"
    speeds = f["pour_speeds"]
    lines = [
        f"# paper_repro result: the `{name}` profile",
        "",
        "Made by `paper_repro/export.py` from the run store; nothing here is edited by hand.",
        "",
        f"- command: `{p['command']}`",
        f"- commit: `{p['commit']}`",
        f"- machine: {p['machine']}",
        f"- wall time: {wall}",
        f"- run created: {p['created']}",
        f"- versions: {', '.join(f'{k} {v}' for k, v in sorted(p['versions'].items()))}",
        "",
        "## What it shows",
        "",
        f"- **Distinct labels**: {len(f['distinct_labels'])} "
        f"({', '.join(f['distinct_labels'])}) among {f['policies']} policies "
        f"({f['failed']} failed).",
        f"- **Classes** (run, and the paper's 16 / 4 / 5 of 25 scaled to {n}): original task "
        f"{c['original']} ({pc['original'] * n / 25:.1f}), other tasks {c['other']} "
        f"({pc['other'] * n / 25:.1f}), no policy {c['none']} ({pc['none'] * n / 25:.1f}).",
        f"- **Time to target against w_t** (original-task policies with a time, "
        f"{f['original_policies_with_time']}): Spearman rank correlation "
        f"{_fmt(f['spearman_w_t_time_to_target'])} (aim >= 0.5).",
        f"- **Fast vs slow pours**: fast {speeds['fast']['policies']} policies at "
        f"{_fmt(speeds['fast']['time_to_target_s'], ' s')} (paper ~5.5 s), slow "
        f"{speeds['slow']['policies']} at {_fmt(speeds['slow']['time_to_target_s'], ' s')} "
        "(paper ~7.5 s).",
        "- **Original-task policies per w_t**: "
        + ", ".join(
            f"w_t {w}: {r['original']}/{r['policies']}" for w, r in f["original_by_w_t"].items()
        )
        + ".",
    ]
    if "reward_terms" in f:
        r = f["reward_terms"]
        lines.append(
            f"- **Reward terms** (per episode, last 10 % of training, median over policies): "
            f"accuracy part {_fmt(r['accuracy_part_median'])}, effort part "
            f"{_fmt(r['effort_part_median'])}; effort's share of the return "
            f"{_fmt(100 * r['effort_share_median'])} % (at most "
            f"{_fmt(100 * r['effort_share_max'])} %)."
        )
    lines += [
        "",
        "Files: `candidates.csv` (one row per policy), `episodes.csv` (one row per evaluation "
        "episode: features, the rubric's checks, its label), `report.md` and `figures/` (the "
        "weight -> skill map and one panel per skill), `findings.json` (the numbers above).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--command", required=True, help="the command that made the run")
    ap.add_argument("--wall-s", type=float, default=None, help="its wall time, seconds")
    args = ap.parse_args(argv)
    f = export(args.run, args.out, args.command, args.wall_s)
    print(json.dumps({k: v for k, v in f.items() if k != "provenance"}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
