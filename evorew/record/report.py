"""A self-contained Markdown (and HTML) report of a run: config, candidates, labels against the
paper's counts, timing, and the paper's figures (PNG embedded as base64; PNG + PDF on disk).

Written to ``RUN/report/report.md``, ``RUN/report/report.html`` and ``RUN/report/figures/``.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evorew.io import atomic_write_bytes
from evorew.pour.episode import EpisodeRecord
from evorew.record import figures, timing
from evorew.record.gallery import gallery
from evorew.record.paper import (
    PAPER_COUNTS,
    PAPER_TIME_TO_TARGET,
    findings_markdown,
    paper_findings,
    seeds_against_weights,
    seeds_markdown,
)
from evorew.record.run_data import RunData, load_run

TABLE_COLUMNS = (
    "candidate",
    "w_t",
    "w_e",
    "seed",
    "status",
    "label",
    "label_class",
    "label_agreement",
    "final_return",
    "poured_mean",
    "spilled_mean",
    "time_to_target_mean",
    "train_seconds",
    "eval_seconds",
)

#: File stem of the weight -> skill map figure under ``RUN/report/figures/``.
WEIGHT_MAP = "weight_map"
#: Resolution of the report's PNG figures (the PDFs are vector graphics).
DPI = 110

Storyboard = Callable[[EpisodeRecord], np.ndarray]


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "NaN" if math.isnan(v) else f"{v:.4g}"
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(df: pd.DataFrame) -> str:
    """``df`` as a GitHub-flavoured Markdown table."""
    cols = list(df.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(out)


def class_counts(candidates: pd.DataFrame) -> pd.DataFrame:
    """Label class counts of the run next to the paper's (16/4/5 of 25) and the paper's
    shares scaled to the number of labelled candidates of the run."""
    klass = candidates.get("label_class", pd.Series(dtype=str)).fillna("").astype(str)
    n = int(klass.isin(list(PAPER_COUNTS)).sum())
    rows = []
    for k, paper in PAPER_COUNTS.items():
        c = int((klass == k).sum())
        rows.append(
            {
                "class": k,
                "run": c,
                "run %": 100 * c / n if n else float("nan"),
                "paper (of 25)": paper,
                "paper %": 100 * paper / 25,
                f"paper scaled to {n}": paper * n / 25,
            }
        )
    return pd.DataFrame(rows)


def pour_speed_table(candidates: pd.DataFrame) -> pd.DataFrame | None:
    """Mean time to target of candidates labelled fast / slow pour vs the paper's ~5.5 s /
    ~7.5 s; None when no label names a fast or a slow pour."""
    if "label" not in candidates or "time_to_target_mean" not in candidates:
        return None
    label = candidates["label"].fillna("").astype(str).str.lower()
    if "label_class" in candidates:  # a near miss ("slow pour, not at rest") is no slow pour
        label = label.where(candidates["label_class"] == "original", "")
    rows = []
    for kind, paper in PAPER_TIME_TO_TARGET.items():
        m = label.str.contains(kind)
        if m.any():
            t = candidates.loc[m, "time_to_target_mean"].astype(float)
            rows.append(
                {
                    "pour": kind,
                    "candidates": int(m.sum()),
                    "time to target [s] (mean)": float(t.mean()),
                    "reached target": int(np.isfinite(t).sum()),
                    "paper [s]": paper,
                }
            )
    return pd.DataFrame(rows) if rows else None


def paper_comparison(candidates: pd.DataFrame, weight_map: str | None = None) -> str:
    """The comparison of a run with the paper, as Markdown: label class counts against the
    paper's 16 / 4 / 5 of 25 (scaled to the run's labelled candidates), the fast vs slow pour
    time to target against ~5.5 s / ~7.5 s (or a line saying the run has no fast or slow
    pour), and where the weight -> skill map figure is (``weight_map``, a path; a line saying
    there is none when None)."""
    md = [markdown_table(class_counts(candidates)), "", "### Fast vs slow pour: time to target", ""]
    speed = pour_speed_table(candidates)
    if speed is None:
        md.append(
            "No candidate is labelled fast or slow pour, so there is nothing to compare with "
            f"the paper's ~{PAPER_TIME_TO_TARGET['fast']:g} s (fast) vs "
            f"~{PAPER_TIME_TO_TARGET['slow']:g} s (slow) time to target."
        )
    else:
        md.append(markdown_table(speed))
    md.append("")
    md.append(
        f"Weight -> skill map (the paper's skill-by-weights figure): `{weight_map}` (PDF next "
        "to it)."
        if weight_map
        else "No weight -> skill map: the candidates have no w_t / w_e columns."
    )
    return "\n".join(md)


def speed_reference(run: RunData) -> str:
    """The line saying what the run's fast / base / slow pours were measured against, from
    ``RUN/labels.json`` (written by ``evorew label``)."""
    data = run.label_rule()
    if data is None:
        return "Speed reference: unknown (no readable labels.json; run `evorew label RUN`)."
    notes = "; ".join(data.get("reference_notes") or [])
    return f"Speed reference (fast / base / slow): {data.get('speed_rule', '?')}." + (
        f" Skipped: {notes}." if notes else ""
    )


def sampling_inputs(run: RunData) -> tuple[dict, dict, dict, tuple[str, ...]] | None:
    """(baseline, sigma, chosen grid values, the weights mutated on a log scale) of the mutated
    weights from run.json's config (``baseline``, ``sigma_t``, ``sigma_e``, ``t_scale``) and
    the grid candidates; None if not a grid."""
    cfg = run.config.get("config", {})
    base, cands = cfg.get("baseline"), run.candidates
    if not isinstance(base, dict) or "sigma_t" not in cfg or "sigma_e" not in cfg:
        return None
    on_grid = cands[cands["grid_i"] >= 0] if "grid_i" in cands else cands
    if len(on_grid) == 0:
        return None
    sigma = {"w_t": float(cfg["sigma_t"]), "w_e": float(cfg["sigma_e"])}
    names = [n for n in ("w_t", "w_e") if sigma[n] > 0]
    chosen = {n: sorted(on_grid[n].astype(float).unique()) for n in names}
    log = ("w_t",) if cfg.get("t_scale") == "log" and "w_t" in names else ()
    return {n: float(base[n]) for n in names}, {n: sigma[n] for n in names}, chosen, log


def _image_md(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f"![{alt}](data:image/png;base64,{data})"


def _skill_examples(run: RunData, limit: int) -> list[tuple[str, str, EpisodeRecord]]:
    """(label, candidate, first episode) for the first candidate of each distinct label."""
    out, seen = [], set()
    cands = run.candidates
    if "label" not in cands:
        return out
    for _, row in cands.iterrows():
        label = str(row["label"]) if pd.notna(row["label"]) else ""
        if not label or label in seen or len(out) >= limit:
            continue
        paths = run.episode_paths(row["candidate"])
        if paths:
            seen.add(label)
            out.append((label, row["candidate"], EpisodeRecord.load(paths[0])))
    return out


def library_entries(run: RunData) -> dict[str, list[Path]]:
    """candidate id -> the skill library folders it was exported to (``RUN/skills.json``,
    written by ``evorew skills export``); {} when none was exported or the file is unreadable."""
    libs = run.skill_links()
    return {
        cid: [Path(lib) / sid for lib, ids in libs.items() for c, sid in ids.items() if c == cid]
        for cid in {c for ids in libs.values() for c in ids}
    }


def _entry_links(entries: list[Path], report_dir: Path) -> str:
    """Markdown links to library entries (their card), relative to the report when possible."""
    out = []
    for e in entries:
        card = e / "card.json"
        try:
            href = os.path.relpath(card, report_dir)
        except ValueError:
            href = str(card)
        out.append(f"[{e.name}]({href})")
    return ", ".join(out)


def write_report(
    run_dir: str | os.PathLike, storyboard: Storyboard | None = None, max_skills: int = 8
) -> Path:
    """Write the report of the run at ``run_dir``; returns the path of ``report.md``.

    Args:
      run_dir: the run store.
      storyboard: optional ``f(record) -> HxWx3 uint8`` image drawn above each skill figure
        (e.g. ``evorew.pour.render.storyboard``).
      max_skills: at most this many per-skill figures (one per distinct label).
    """
    run = load_run(run_dir)
    out = run.path / "report"
    library = library_entries(run)
    tiles, effort = gallery(run, out / "figures", storyboard)
    md = _overview(run)
    md += _labels_section(run)
    md += _noise_section(run.candidates)
    md += _paper_sections(run.candidates, effort)
    md += _timing_section(run)
    md += _figures_section(run, out / "figures", storyboard, max_skills, library)
    md += tiles
    md += _library_section(run, library, out)
    md += _candidates_section(run.candidates)
    md += [
        "## Configuration (run.json)",
        "",
        "```json",
        json.dumps(run.config, indent=2),
        "```",
        "",
    ]
    text = "\n".join(md)
    path = atomic_write_bytes(out / "report.md", text.encode())
    atomic_write_bytes(out / "report.html", markdown_to_html(text, run.path.name).encode())
    return path


def _overview(run: RunData) -> list[str]:
    """The report's title and what the run is: mode, creation time, candidates by status."""
    cands = run.candidates
    md = [
        f"# evorew run report: {run.path.name}",
        "",
        f"- mode: {run.config.get('mode', '?')}",
        f"- created: {run.config.get('created', '?')}",
        f"- candidates: {len(cands)}",
    ]
    if "status" in cands:
        counts = cands["status"].value_counts().items()
        md.append("- status: " + ", ".join(f"{k} {v}" for k, v in counts))
    return md + [""]


def _has_weight_map(cands: pd.DataFrame) -> bool:
    return "w_e" in cands and "w_t" in cands


def _labels_section(run: RunData) -> list[str]:
    """The label classes and pour speeds against the paper's, and the speed reference."""
    cands = run.candidates
    md = ["## Labels against the paper", ""]
    if "label_class" not in cands or not cands["label_class"].isin(list(PAPER_COUNTS)).any():
        md += ["_No candidate is labelled yet: run `evorew label RUN`, then this report._", ""]
    weight_map = f"figures/{WEIGHT_MAP}.png" if _has_weight_map(cands) else None
    return md + [paper_comparison(cands, weight_map), "", speed_reference(run), ""]


#: Fill difference (in target masses) between a policy's mean action and the same policy with
#: its training noise above which the report flags it: the seed-2 w_t = 100 s policy that meets
#: the rubric differs by 0.03, the two that fail by 0.11 and 0.17 (BENCHMARKS.md, session 20).
NOISE_GAP_TOLERANCE = 0.05
_NOISE_COLUMNS = ("poured_mean", "sampled_poured_mean", "eval_return_mean", "sampled_return_mean")


def noise_gaps(cands: pd.DataFrame, tolerance: float = NOISE_GAP_TOLERANCE) -> pd.DataFrame:
    """The done candidates whose mean action fills more than ``tolerance`` (target masses)
    differently from the same policy with its training noise (``SearchConfig.noise_check``),
    largest gap first, with the gap (``sampled - mean``) in ``fill_gap`` and ``return_gap``.
    Empty when no candidate was noise-checked."""
    if not set(_NOISE_COLUMNS) <= set(cands.columns):
        return pd.DataFrame(columns=["candidate", "fill_gap", "return_gap"])
    done = cands[(cands["status"] == "done") & cands["sampled_poured_mean"].notna()].copy()
    done["fill_gap"] = done["sampled_poured_mean"] - done["poured_mean"]
    done["return_gap"] = done["sampled_return_mean"] - done["eval_return_mean"]
    out = done[done["fill_gap"].abs() > tolerance]
    return out.reindex(out["fill_gap"].abs().sort_values(ascending=False).index)


def _noise_section(cands: pd.DataFrame) -> list[str]:
    """Where a policy's mean action (what the labels describe) is not the noisy policy PPO
    optimised; nothing for a run without the noise check."""
    if "sampled_poured_mean" not in cands or not cands["sampled_poured_mean"].notna().any():
        return []
    checked = int(((cands["status"] == "done") & cands["sampled_poured_mean"].notna()).sum())
    gaps = noise_gaps(cands)
    md = [
        "## The mean action against the trained policy",
        "",
        "PPO optimises each policy with its exploration noise; evaluation, the labels and the "
        "recordings use its mean action. Every policy was also run with its training noise over "
        f"the same episodes. **{len(gaps)} of {checked}** fill more than "
        f"{NOISE_GAP_TOLERANCE:g} of the target differently with the noise than without"
        + (
            ": their label describes a behaviour that training did not score (on the pour: slow "
            "pours held at the lip, where a dithered glass pours more than a still one)."
            if len(gaps)
            else "; every label describes the behaviour training scored."
        ),
        "",
    ]
    if len(gaps):
        cols = [c for c in ("candidate", "w_t", "w_e", "seed", "label") if c in gaps]
        table = gaps[cols + list(_NOISE_COLUMNS) + ["fill_gap", "return_gap"]].rename(
            columns={
                "poured_mean": "fill (mean)",
                "sampled_poured_mean": "fill (noise)",
                "eval_return_mean": "return (mean)",
                "sampled_return_mean": "return (noise)",
            }
        )
        md += [markdown_table(table), ""]
    return md


def _paper_sections(cands: pd.DataFrame, effort: dict[str, float]) -> list[str]:
    """Seeds against weights and the findings next to the paper's (:mod:`evorew.record.paper`);
    nothing for a run without weights, seeds or labels."""
    if not {"w_t", "w_e", "seed", "label", "label_class"} <= set(cands.columns):
        return []
    if not (cands["status"] == "done").any():
        return []
    seeds = seeds_markdown(seeds_against_weights(cands))
    return seeds + findings_markdown(paper_findings(cands, effort))


def _timing_section(run: RunData) -> list[str]:
    """Total and mean training and evaluation seconds, and where the time went
    (:func:`evorew.record.timing.time_breakdown`)."""
    cands = run.candidates
    rows = [
        {
            "phase": k,
            "total [s]": float(cands[c].sum()),
            "mean per candidate [s]": float(cands[c].mean()),
        }
        for k, c in (("train", "train_seconds"), ("eval", "eval_seconds"))
        if c in cands
    ]
    md = ["## Timing", "", markdown_table(pd.DataFrame(rows)) if rows else "no timing columns"]
    if rows and "status" in cands:
        done = cands[cands["status"].isin(["done", "failed"])]["candidate"]
        split = timing.split_training(cands, {c: run.metrics(c) for c in done})
        phases = timing.time_breakdown(cands.join(split, on="candidate"))
        md += ["", "Where the time went:", "", markdown_table(timing.breakdown_rows(phases))]
    return md + [""]


def _figures_section(
    run: RunData,
    fig_dir: Path,
    storyboard: Storyboard | None,
    max_skills: int,
    library: dict[str, list[Path]],
) -> list[str]:
    """The paper's figures (written to ``fig_dir`` as PNG and PDF, embedded as PNG): the
    Gaussian sampling of the weights, the weight -> skill map and one figure per skill."""
    cands = run.candidates
    md = ["## Figures", ""]
    sampling = sampling_inputs(run)
    if sampling is not None:
        fig = figures.gaussian_sampling_figure(*sampling)
        png = figures.save_figure(fig, fig_dir / "gaussian_sampling", dpi=DPI)[0]
        md += ["### Gaussian sampling of the reward weights", "", _image_md(png, "sampling"), ""]
    if _has_weight_map(cands):
        fig = figures.weight_skill_map_figure(cands)
        png = figures.save_figure(fig, fig_dir / WEIGHT_MAP, dpi=DPI)[0]
        md += ["### Weight -> skill map", "", _image_md(png, "weight map"), ""]
    atlas_map = run.path / "atlas" / "atlas_map.png"  # drawn by evorew.atlas.finish
    if atlas_map.is_file():
        md += ["### Atlas: filled weight -> skill map", "", _image_md(atlas_map, "atlas"), ""]
    for label, cid, rec in _skill_examples(run, max_skills):
        board = storyboard(rec) if storyboard is not None else None
        fig = figures.skill_figure(rec, f"{label} ({cid}, episode 0)", board)
        stem = "skill_" + "".join(ch if ch.isalnum() else "_" for ch in label)
        png = figures.save_figure(fig, fig_dir / stem, dpi=DPI)[0]
        md += [f"### Skill: {label}", "", _image_md(png, label), ""]
        if cid in library:
            md += [f"Library entry of {cid}: {_entry_links(library[cid], fig_dir.parent)}", ""]
    return md


def _library_section(run: RunData, library: dict[str, list[Path]], out: Path) -> list[str]:
    """Links to the skill library entries exported from the run, or how to export them."""
    cands = run.candidates
    md = ["## Skill library", ""]
    if library:
        labels = cands.set_index("candidate")["label"] if "label" in cands else pd.Series()
        md += [
            f"- **{_fmt(labels.get(cid, ''))}** ({cid}): {_entry_links(entries, out)}"
            for cid, entries in sorted(library.items())
        ]
    else:
        md.append(
            f"_No skill exported yet: `evorew skills export {run.path} --out DIR` writes the "
            "library (checkpoint, card, storyboard, video and recording per skill)._"
        )
    return md + [""]


def _candidates_section(cands: pd.DataFrame) -> list[str]:
    """The candidates table and every label's explanation."""
    cols = [c for c in TABLE_COLUMNS if c in cands]
    md = ["## Candidates", "", markdown_table(cands[cols]), ""]
    if "label_explanation" in cands:
        md += ["### Label explanations", ""]
        md += [
            f"- **{r.candidate}** ({_fmt(r.label)}): {_fmt(r.label_explanation)}"
            for r in cands.itertuples()
        ]
        md.append("")
    return md


_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def _inline(text: str) -> str:
    """Escaped ``text`` with Markdown links and bold as HTML."""
    out, last = [], 0
    for m in _LINK.finditer(text):
        out.append(_BOLD.sub(r"<b>\1</b>", html.escape(text[last : m.start()])))
        href, label = html.escape(m.group(2), quote=True), html.escape(m.group(1))
        out.append(f'<a href="{href}">{label}</a>')
        last = m.end()
    out.append(_BOLD.sub(r"<b>\1</b>", html.escape(text[last:])))
    return "".join(out)


def markdown_to_html(text: str, title: str) -> str:
    """A minimal converter for the report's own Markdown (headings, lists, tables, images,
    code blocks, paragraphs); enough for a self-contained HTML copy without dependencies."""
    body, in_code, in_table, in_list = [], False, False, False
    for line in text.split("\n"):
        if line.startswith("```"):
            body.append("<pre>" if not in_code else "</pre>")
            in_code = not in_code
            continue
        if in_code:
            body.append(html.escape(line))
            continue
        if in_table and not line.startswith("|"):
            body.append("</table>")
            in_table = False
        if in_list and not line.startswith("- "):
            body.append("</ul>")
            in_list = False
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line[level:].strip())}</h{level}>")
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            if set("".join(cells)) <= set("-|"):
                continue
            tag = "th" if not in_table else "td"
            body.append("<table>" if not in_table else "")
            body.append(
                "<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells) + "</tr>"
            )
            in_table = True
        elif line.startswith(("<div", "</div>")):  # the gallery's tiles: HTML already
            body.append(line)
        elif line.startswith("!["):
            alt, src = line[2:].split("](", 1)
            body.append(f'<p><img alt="{html.escape(alt)}" src="{src[:-1]}"></p>')
        elif line.startswith("- "):
            body.append(("<ul>" if not in_list else "") + f"<li>{_inline(line[2:])}</li>")
            in_list = True
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
    body.append("</table>" if in_table else "")
    body.append("</ul>" if in_list else "")
    style = (
        "body{font-family:sans-serif;max-width:80em;margin:auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px}img{max-width:100%}"
        ".gallery{display:flex;flex-wrap:wrap;gap:8px}.tile{width:392px;border:1px solid #ccc;"
        "padding:4px;font-size:12px}.tile p{margin:2px 0}"
    )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
