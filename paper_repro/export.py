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
  return; seeds against weights and the findings next to the paper's,
  :mod:`evorew.record.paper`; where the wall time went, :mod:`evorew.record.timing`), and for
  every slice of the run (``RUN/paper_repro_slices.json``, written by ``run.py``; a run in
  slices has several) the exact command, the commit it ran on, the machine, the wall time;
* ``report.html``: the report as a page, with the gallery of every policy (its tiles' images
  are ``figures/tile_<candidate>.png``).

``--refresh EXPORT`` recomputes the findings, README, weight -> skill map and the report's
findings sections of a committed export from its CSVs (labels kept as they are).

``tests/test_paper_repro.py`` checks that a committed export agrees with itself: the findings
recomputed from the CSVs, the report's class counts from the labels.
"""

from __future__ import annotations

import argparse
import base64
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.record import paper, timing
from evorew.record.paper import PAPER_COUNTS
from evorew.record.paper import PAPER_TIME_TO_TARGET as PAPER_TIMES

sys.path.insert(0, str(Path(__file__).resolve().parent))
import slices  # noqa: E402  (paper_repro/slices.py, beside this script)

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
    *timing.SPLIT_COLUMNS,
)


def findings(
    cands: pd.DataFrame,
    metrics: dict[str, pd.DataFrame] | None = None,
    episodes: pd.DataFrame | None = None,
) -> dict:
    """What a labelled candidates table shows (see the module docstring); ``metrics`` (training
    curves per candidate) adds the reward terms at the end of training, ``episodes`` (the
    episode features, for their ``mean_effort``) the effort in the paper's findings."""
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
        m = label.str.startswith(kind) & (klass == "original")  # not "slow pour, not at rest"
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
    effort = None
    if episodes is not None and "mean_effort" in episodes:
        effort = paper.policy_effort(episodes).to_dict()
    out["seeds_against_weights"] = paper.seeds_against_weights(cands)
    out["paper_findings"] = paper.paper_findings(cands, effort)
    if {"train_seconds", "eval_seconds"} <= set(cands.columns):
        out["wall_time_s"] = timing.time_breakdown(cands)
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


machine = slices.machine


def export(run: Path, out: Path, command: str | None, wall_s: float | None) -> dict:
    """Write the export of ``run`` to ``out`` (see the module docstring); returns findings.
    ``command`` and ``wall_s`` describe a run without recorded slices (one slice made of
    them); a run with slices may give neither."""
    cands = pd.read_parquet(run / "candidates.parquet")
    if "label" not in cands:
        raise SystemExit(f"{run} is not labelled: run `evorew label {run}` first")
    meta = json.loads((run / "run.json").read_text())
    recorded = slices.read(run)
    if not recorded and not command:
        raise SystemExit(
            f"{run} has no {slices.FILE} (it was not made by paper_repro/run.py): give "
            "--command (and --wall-s) to say how it was made"
        )
    metrics = {
        p.parent.name: pd.read_parquet(p) for p in (run / "candidates").glob("*/metrics.parquet")
    }
    cands = cands.join(timing.split_training(cands, metrics), on="candidate")
    out.mkdir(parents=True, exist_ok=True)
    cols = [c for c in CANDIDATE_COLUMNS if c in cands]
    cands[cols].to_csv(out / "candidates.csv", index=False)
    episodes = _episodes(run)
    episodes.to_csv(out / "episodes.csv", index=False)
    report = run / "report"
    (out / "figures").mkdir(exist_ok=True)
    for stale in (out / "figures").glob("*.png"):  # an earlier export's (other labels, tiles)
        stale.unlink()
    md = (report / "report.md").read_text()
    for png in sorted((report / "figures").glob("*.png")):
        shutil.copyfile(png, out / "figures" / png.name)
        # the run's report embeds its figures; the export links the copied files instead
        data = base64.b64encode(png.read_bytes()).decode()
        md = md.replace(f"(data:image/png;base64,{data})", f"(figures/{png.name})")
    _write_report(out, with_paper_sections(md, cands[cols], episodes), run.name)
    found = findings(cands[cols], metrics, episodes)
    versions = meta.get("versions", {})
    if not recorded:
        recorded = [
            {
                "command": command,
                "commit": meta.get("commit") or "unknown",
                "machine": machine(),
                "started": meta.get("created"),
                "ended": None,
                "wall_s": wall_s,
                "phases_s": {},
                "stop": meta.get("last_stop", "?"),
                "recorded": False,
            }
        ]
    found["provenance"] = {
        "command": recorded[0]["command"] if command is None else command,
        "commit": meta.get("commit") or "unknown",
        "machine": recorded[-1]["machine"],
        "wall_s": slices.total_wall_s(recorded) if wall_s is None else wall_s,
        "created": meta.get("created"),
        "slices": recorded,
        "versions": versions,
        "task": meta.get("config", {}).get("task"),
        "labels": _labels_made(run),
    }
    (out / "findings.json").write_text(json.dumps(found, indent=1, default=str) + "\n")
    (out / "README.md").write_text(readme(found, out.name))
    return found


def _labels_made(run: Path) -> dict | None:
    """When and by which commit the run's labels were made (``labels.json``), or None for a
    labelling that predates the record."""
    try:
        rule = json.loads((run / "labels.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rule, dict) or not rule.get("labelled"):
        return None
    return {"labelled": rule["labelled"], "commit": rule.get("commit") or "unknown"}


def _write_report(out: Path, md: str, title: str) -> None:
    """``report.md`` and its page ``report.html`` (the gallery's tiles link ``figures/``)."""
    from evorew.record.report import markdown_to_html

    (out / "report.md").write_text(md)
    (out / "report.html").write_text(markdown_to_html(md, title))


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
        f"- wall time: {wall}{_slices_text(p.get('slices', []))}",
        f"- run created: {p['created']}",
        *(
            [
                f"- labels: made by `evorew label` at {p['labels']['labelled']} with the "
                f"labeller of commit `{p['labels']['commit']}`"
            ]
            if p.get("labels")
            else []
        ),
        f"- versions: {', '.join(f'{k} {v}' for k, v in sorted(p['versions'].items()))}",
        "",
        "### Slices",
        "",
        *slices.markdown(p.get("slices", [])),
        "",
        "## What it shows",
        "",
        f"- **Distinct labels**: {len(f['distinct_labels'])} "
        f"({'; '.join(f['distinct_labels'])}) among {f['policies']} policies "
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
    lines.append("")
    if "seeds_against_weights" in f:
        lines += paper.seeds_markdown(f["seeds_against_weights"])
    if "paper_findings" in f:
        lines += paper.findings_markdown(f["paper_findings"])
    if "wall_time_s" in f:
        lines += ["## Where the wall time went", ""] + wall_time_markdown(f)
    lines += [
        "",
        "Files: `candidates.csv` (one row per policy), `episodes.csv` (one row per evaluation "
        "episode: features, the rubric's checks, its label), `report.md`, `report.html` (with "
        "the gallery of every policy where the run's report has one) and `figures/` (the "
        "weight -> skill map, one panel per skill, one tile per policy in the gallery), "
        "`findings.json` (the numbers above).",
        "",
    ]
    return "\n".join(lines)


def _slices_text(recorded: list[dict]) -> str:
    """`` in 3 slices``; with slices that did not end, how many ended and how long the others
    ran (:func:`slices.killed_text`)."""
    # a slice made of --command / --wall-s (no slices file) was not recorded: nothing to bound
    killed = slices.killed_text([s for s in recorded if s.get("recorded", True)])
    if not killed:
        return f" in {len(recorded)} slices" if len(recorded) > 1 else ""
    ended = sum(s.get("wall_s") is not None for s in recorded)
    if not ended:
        return f" ({killed})"
    return f" in the {ended} slice{'s' * (ended != 1)} that ended; {killed}"


def wall_time_markdown(f: dict) -> list[str]:
    """The phases of the run's wall time: training split into physics, policy inference,
    learner and setup (where recorded), evaluation, and labelling, recordings and report
    summed over the slices; what is left of the slices' wall time is "other"."""
    from evorew.record.report import markdown_table

    sl = f["provenance"].get("slices", [])
    extra: dict[str, float] = {}
    for s in sl:
        for k, v in (s.get("phases_s") or {}).items():
            if k != "search":
                extra[k] = extra.get(k, 0.0) + float(v)
    phases = dict(f["wall_time_s"])
    total = slices.total_wall_s(sl)
    if total is not None:
        extra["other (store, planning, start-up)"] = max(
            0.0, total - sum(phases.values()) - sum(extra.values())
        )
    rows = timing.breakdown_rows(phases, extra)
    md = [markdown_table(rows.round(2)), ""]
    if not phases.get("physics") and phases.get("training (not split)"):
        md += ["Training is not split into physics / inference / learner: the run's training "
               "curves predate the per-update split (`physics_s`, `learn_s`).", ""]  # fmt: skip
    return md


def panel_stem(label: str) -> str:
    """The file stem of a skill panel (as ``evorew.record.report`` names them)."""
    return "skill_" + "".join(ch if ch.isalnum() else "_" for ch in label)


def first_holders(cands: pd.DataFrame) -> dict[str, str]:
    """label -> the first candidate in table order that holds it: the one whose first episode
    the report shows as the label's skill panel."""
    out: dict[str, str] = {}
    for cid, lab in zip(cands["candidate"], cands["label"].fillna(""), strict=True):
        if lab:
            out.setdefault(str(lab), str(cid))
    return out


def _section(md: str, heading: str, body: list[str]) -> str:
    """``md`` with the section under ``heading`` (up to the next heading of its level or
    above) replaced by ``body``."""
    lines = md.splitlines()
    level = len(heading) - len(heading.lstrip("#"))
    start = lines.index(heading)
    end = next(
        (
            i
            for i in range(start + 1, len(lines))
            if lines[i].startswith("#") and len(lines[i]) - len(lines[i].lstrip("#")) <= level
        ),
        len(lines),
    )
    return "\n".join(lines[: start + 1] + ["", *body] + lines[end:]) + "\n"


def relabel(out: Path) -> dict:
    """Label a committed export anew from its committed episode features, with this evorew's
    labeller (a label model fitted on the features, as ``evorew label`` fits one per run):
    rewrites the labels of ``episodes.csv`` and ``candidates.csv``, the findings and README,
    and the report's label sections, weight -> skill map and skill panels (the run's panels,
    re-titled with the label their candidate holds now; a label whose first holder had no
    panel gets none, nothing is re-simulated). Returns the findings."""
    from evorew.behaviour.model import fit_label_model, policy_labels
    from evorew.record import figures
    from evorew.record.report import TABLE_COLUMNS, markdown_table, paper_comparison
    from evorew.versions import source_commit

    commit = source_commit() or "unknown"  # before the export's own files change
    cands = pd.read_csv(out / "candidates.csv")
    episodes = pd.read_csv(out / "episodes.csv")
    saved = json.loads((out / "findings.json").read_text())
    report = (out / "report.md").read_text()
    feats = episodes.drop(columns=[c for c in ("label", "label_class") if c in episodes])
    model = fit_label_model(feats, task=saved["provenance"].get("task"))
    labels = model.apply(feats)
    episodes["label"], episodes["label_class"] = labels["label"], labels["label_class"]
    pol = policy_labels(labels).set_index("candidate")
    old_panels = {
        cid: out / "figures" / f"{panel_stem(lab)}.png" for lab, cid in first_holders(cands).items()
    }
    old_panels = {cid: png for cid, png in old_panels.items() if png.is_file()}
    for col in ("label", "label_class", "label_agreement", "label_explanation"):
        cands[col] = [pol.at[c, col] if c in pol.index else np.nan for c in cands["candidate"]]
    images = {cid: untitled(png) for cid, png in old_panels.items()}
    for png in old_panels.values():
        png.unlink()
    sections = []
    for lab, cid in first_holders(cands).items():
        if cid not in images:
            sections += [f"### Skill: {lab}", "", f"_No panel: {cid} had none in the run._", ""]
            continue
        fig = figures._new_figure(6.4, 6.4 * images[cid].shape[0] / images[cid].shape[1] + 0.3)
        ax = fig.subplots()
        ax.imshow(images[cid])
        ax.set_axis_off()
        fig.suptitle(f"{lab} ({cid}, episode 0)")
        png = figures.save_figure(fig, out / "figures" / panel_stem(lab), ("png",), dpi=110)[0]
        sections += [f"### Skill: {lab}", "", f"![{lab}](figures/{png.name})", ""]
    figures.save_figure(
        figures.weight_skill_map_figure(cands), out / "figures" / "weight_map", formats=("png",)
    )
    note = relabel_note(out, commit)
    md = report.split("\n## Figures\n")[0]
    md = _section(md, "## Labels against the paper", [
        note, "", paper_comparison(cands, "figures/weight_map.png"), "",
        f"Speed reference (fast / base / slow): {model.speed.describe()}.", "",
    ])  # fmt: skip
    figs = "## Figures\n" + report.split("\n## Figures\n", 1)[1]
    keep = figs.split("\n### Skill: ")[0].rstrip("\n").splitlines()
    rest = figs[figs.index("\n## Skill library") :].lstrip("\n")
    md = md.rstrip("\n") + "\n\n" + "\n".join(keep + [""] + sections) + "\n" + rest
    cols = [c for c in TABLE_COLUMNS if c in cands]
    table = markdown_table(cands[cols])
    why = [f"- **{r.candidate}** ({r.label}): {r.label_explanation}" for r in cands.itertuples()]
    md = _section(md, "## Candidates", [table, "", "### Label explanations", "", *why, ""])
    cands.to_csv(out / "candidates.csv", index=False)
    episodes.to_csv(out / "episodes.csv", index=False)
    _write_report(out, with_paper_sections(md, cands, episodes), out.name)
    found = {**saved, **findings(cands, episodes=episodes)}
    found["relabelled"] = {"commit": commit, "speed": model.speed.describe()}
    (out / "findings.json").write_text(json.dumps(found, indent=1, default=str) + "\n")
    (out / "README.md").write_text(readme(found, out.name) + "\n" + note + "\n")
    return found


def relabel_note(out: Path, commit: str) -> str:
    """The line saying that an export's labels were re-made by :func:`relabel`."""
    return (
        f"Labels re-made from the committed episode features by `python paper_repro/export.py "
        f"--relabel {out}` with the labeller of commit `{commit}`; the skill panels are the "
        "run's, re-titled."
    )


#: The report's sections that :func:`with_paper_sections` writes, in order.
PAPER_SECTIONS = ("## Seeds against weights", "## Findings next to the paper's")


def with_paper_sections(md: str, cands: pd.DataFrame, episodes: pd.DataFrame) -> str:
    """``md`` (a report) with its seeds-against-weights and findings sections made from the
    tables: replaced where the report has them, else put after its labels section."""
    effort = paper.policy_effort(episodes).to_dict() if "mean_effort" in episodes else None
    bodies = [
        paper.seeds_markdown(paper.seeds_against_weights(cands)),
        paper.findings_markdown(paper.paper_findings(cands, effort)),
    ]
    for heading, body in zip(PAPER_SECTIONS, bodies, strict=True):
        if heading in md.splitlines():
            md = _section(md, heading, body[2:])
            continue
        lines = md.splitlines()
        at = next(
            (i for i, ln in enumerate(lines) if ln.startswith("## Timing") or ln == "## Figures"),
            len(lines),
        )
        md = "\n".join(lines[:at] + body + lines[at:]) + "\n"
    return md


def refresh(out: Path) -> dict:
    """Recompute a committed export's findings.json, README, weight -> skill map, report
    sections and report.html from its CSVs, keeping its labels, provenance and the findings
    that need the run (the reward terms). A provenance without slices gets one, made of its
    command, commit, machine and wall time. Returns the findings."""
    from evorew.record import figures

    cands = pd.read_csv(out / "candidates.csv")
    episodes = pd.read_csv(out / "episodes.csv")
    saved = json.loads((out / "findings.json").read_text())
    found = {**saved, **findings(cands, episodes=episodes)}
    p = found["provenance"]
    if not p.get("slices"):
        p["slices"] = [
            {
                "command": p["command"],
                "commit": p["commit"],
                "machine": p["machine"],
                "started": p.get("created"),
                "ended": None,
                "wall_s": p.get("wall_s"),
                "phases_s": {},
                "stop": "complete",
            }
        ]
    figures.save_figure(
        figures.weight_skill_map_figure(cands), out / "figures" / "weight_map", formats=("png",)
    )
    md = with_paper_sections((out / "report.md").read_text(), cands, episodes)
    _write_report(out, md, out.name)
    (out / "findings.json").write_text(json.dumps(found, indent=1, default=str) + "\n")
    note = found.get("relabelled")
    tail = "\n" + relabel_note(out, note["commit"]) + "\n" if note else ""
    (out / "README.md").write_text(readme(found, out.name) + tail)
    return found


def untitled(png: Path) -> np.ndarray:
    """A figure's image without its title: everything above the first blank band of rows under
    the title's text is cut."""
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    ink = (img < 0.9).any(axis=(1, 2))
    rows = np.flatnonzero(ink)
    after = np.flatnonzero(~ink[rows[0] :]) if len(rows) else []
    if not len(after):
        raise ValueError(f"{png}: no title above a blank band to cut")
    return img[rows[0] + after[0] :]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the run store (with --relabel: the export)")
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--command",
        help="the command that made the run (only for a run without paper_repro_slices.json)",
    )
    ap.add_argument("--wall-s", type=float, default=None, help="its wall time, seconds")
    ap.add_argument(
        "--relabel", action="store_true", help="label a committed export anew (see relabel)"
    )
    ap.add_argument(
        "--refresh",
        action="store_true",
        help="recompute a committed export's findings, README and report from its CSVs",
    )
    args = ap.parse_args(argv)
    if args.relabel:
        f = relabel(args.run)
    elif args.refresh:
        f = refresh(args.run)
    elif args.out is None:
        ap.error("--out is needed to export a run (or give --relabel / --refresh EXPORT)")
    else:
        f = export(args.run, args.out, args.command, args.wall_s)
    print(json.dumps({k: v for k, v in f.items() if k != "provenance"}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
