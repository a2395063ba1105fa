"""Blind agreement of evorew's automatic labels with an independent rater, on learnt policies.

    python benchmarks/label_agreement.py build --runs runs/agreement_ft runs/agreement_drift \\
        runs/agreement_scratch --quick paper_repro/results/quick-old-task --out BLIND_DIR
    python benchmarks/label_agreement.py compare [--rater benchmarks/label_agreement_rater.csv]
    python benchmarks/label_agreement.py relabel

``build`` labels every done policy of the given run stores as ``evorew label`` does (a label
model fitted per run) and writes the blinded set to ``BLIND_DIR``: one figure per policy named
by an opaque id (``P01.png``, ...; the storyboard of its first evaluation episode above the
end-effector position, orientation and scale force of all its episodes, as the paper's
figures), and ``rubric.md``: the paper's rubric, evorew's measured rubric and what to write.
No label, weight or run name is in the folder. ``--quick`` adds the committed skill panels of
a paper_repro export (the first holder of each label, titles cut off), labelled from the
export's committed features. The key (id -> policy and its automatic label) goes to
``--key`` (default ``benchmarks/label_agreement/key.csv``), never into the folder, and the
episode features of the trained policies to ``episodes.csv`` beside it (one row per evaluation
episode, a ``run`` column naming its run store; ``runs.json`` holds each run's task).

``relabel`` labels the key's policies anew with this evorew's labeller from those committed
features (and the quick export's), as ``build`` did from the records: a model fitted per run,
nothing re-simulated; it rewrites the key's automatic labels. A test checks the committed key
is what the labeller gives.

``compare`` reads the rater's CSV (columns ``id, class, name, reason``; class one of original,
other, none) and prints the agreement with the key: overall, per automatic class, the
confusion matrix, Cohen's kappa, and every disagreement with both explanations.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
KEY = ROOT / "benchmarks" / "label_agreement" / "key.csv"
#: Beside the key: the episode features of its trained policies, and each run's task.
FEATURES, TASKS = "episodes.csv", "runs.json"
#: The paper_repro export whose skill panels the key holds (``build --quick``): the first quick
#: result, learnt on the task before "Make the weights matter", kept for this key.
QUICK = ROOT / "paper_repro" / "results" / "quick-old-task"
RATER = ROOT / "benchmarks" / "label_agreement_rater.csv"
EXPORT = ROOT / "paper_repro" / "export.py"
#: The storyboard of a policy's first episode, kept in its candidate folder.
BOARD = "storyboard_episode0.png"
KEY_COLUMNS = (
    "source",
    "candidate",
    "w_t",
    "w_e",
    "n_episodes",
    "label",
    "label_class",
    "label_explanation",
)
CLASSES = ("original", "other", "none")
#: Words a rater may use for a class, and the class they mean.
CLASS_WORDS = {
    "original": "original",
    "original task": "original",
    "other": "other",
    "potential for other tasks": "other",
    "other task": "other",
    "other tasks": "other",
    "none": "none",
    "no policy": "none",
}
PAPER_RUBRIC = """\
"Each policy was manually classified based on observed behaviour according to the following
rubric:

* Original task: Policy immediately useful for the original pouring task, labelled by the
  characteristic of execution (e.g., task execution speed).
* Potential for other tasks: Policy that failed to complete the original task but demonstrated
  meaningful behaviour patterns for other tasks.
* No policy: Policy could not be linked to the use for any immediately identifiable tasks.

Trials in which the pouring process was still ongoing when the evaluation period ended are
excluded from the analysis, as goal completion could not be conclusively determined [...]."

The task: "The task required the robot to pour a controlled amount of liquid into the container
by coordinating its end-effector position and orientation. The success of the original task
was defined by avoiding spillage, minimising the used energy, and performing the task as
quickly as possible." The paper names original-task policies *slow*, *base* and *fast* pours,
and found three skills for other tasks: *rim cleaning* (the liquid poured on the edge of the
container), *mixing* ("rhythmic shaking movements during liquid transfer", "small but
consistent oscillations" of the position, "a deliberate vibratory motion" layered on the pour,
with which "the liquid entered the container in bursts rather than a continuous stream") and
*watering* (a sweeping, twisting motion that spreads the liquid over a wide area)."""


def rubric_text(n: int, base_s: float | None) -> str:
    """The ``rubric.md`` of a blinded set of ``n`` policies."""
    from evorew.behaviour import rubric as R

    speed = (
        f"The shipped baseline pour reaches the target at about {base_s:.1f} s; fast and "
        "slow are relative to a base pour like it."
        if base_s
        else "Fast and slow are relative to the run's base pours."
    )
    lo, hi = f"{R.ACCURATE[0]:.1f}", f"{R.ACCURATE[1]:.1f}"
    spill, window = f"{100 * R.MAX_SPILL:.0f}", f"{R.REST_WINDOW_S:g}"
    travel, turn = f"{100 * R.REST_TRAVEL_M:.0f}", f"{np.degrees(R.REST_TURN_RAD):.0f}"
    return f"""# Label these {n} policies

Each `Pxx.png` is one learnt policy of a Franka Panda that holds a glass of liquid (small
spheres) over a container on a scale; the target is 60 % of the liquid in the container.

## The paper's rubric (van Buuren et al., Sec. II-D)

{PAPER_RUBRIC}

## The same rubric, measured (evorew)

"Immediately useful for the original pouring task" is a check on each evaluation episode; an
episode that passes all four achieves the original task, and a policy does when most of its
episodes do:

* **accurate** (a controlled amount): the container ends holding {lo}-{hi} x the target;
* **clean** (avoiding spillage): at most {spill} % of the liquid spilled or left on the rim;
* **stopped** (the pour is over): no liquid leaves the glass in the last {window} s;
* **at rest** (the glass under control): in the last {window} s the glass is held still (its
  mouth travels at most {travel} cm and it turns at most {turn} degrees) or is being tipped back
  upright (the hand holding it travels at most {travel} cm and it turns at most {turn} degrees
  other than toward upright).

Whether a policy that misses the original task shows a meaningful behaviour pattern for
another task (class "other") or not (class "none") is for you to judge from the figure.

## What a figure shows

The storyboard of the first evaluation episode (start, the middle of the pour, the end), then
for every evaluation episode of the policy, overlaid (the first drawn thick): the end-effector
position (x, y, z, relative to the start), its orientation (roll: the pour tilt; pitch; yaw)
and the force on the scale (the liquid in the container; impacts make spikes). On the force
plot the dashed line is the target, the shaded band {lo}-{hi} x the target and the dotted line
the time the target came into the container (first episode). The grey stretch on every plot
is the last {window} s. {speed} A few figures show
one episode only, without the band.

## What to write

A CSV file with one row per figure and the header `id,class,name,reason`:

* `id`: the figure's name without `.png` (`P01`);
* `class`: `original`, `other` or `none`;
* `name`: what you would call it (e.g. `base pour`, `slow pour`, `mixing`, `no policy`, or a
  few words for a new skill or for what the policy does);
* `reason`: one sentence: what you see that decides it.
"""


def labelled_policies(feats: pd.DataFrame, task) -> pd.DataFrame:
    """Policy labels (indexed by candidate) of one run's episode features, by a label model
    fitted on them as ``evorew label`` fits one per run; policies whose every episode was still
    pouring at the end are left out, as the paper leaves such trials out."""
    from evorew.behaviour.model import fit_label_model, policy_labels
    from evorew.behaviour.naming import EXCLUDED

    feats = feats.drop(columns=[c for c in ("label", "label_class", "run") if c in feats])
    pol = policy_labels(fit_label_model(feats, task=task).apply(feats)).set_index("candidate")
    return pol[pol["label"] != EXCLUDED]


def policies_of_run(run: Path) -> list[dict]:
    """The done policies of a run store with their records, episode features (``features``,
    a ``run`` column added) and automatic labels (:func:`labelled_policies`)."""
    from evorew.pipeline import run_features
    from evorew.pour.episode import load_records

    cands, feats, _ = run_features(run)
    if len(feats) == 0:
        raise SystemExit(f"{run}: no done candidate with evaluation episodes")
    task = feats.attrs.get("task")
    pol = labelled_policies(feats, task)
    weights = cands.set_index("candidate")
    out = []
    for cid, row in pol.iterrows():
        out.append(
            {
                "source": run.name,
                "candidate": cid,
                "w_t": float(weights.at[cid, "w_t"]),
                "w_e": float(weights.at[cid, "w_e"]),
                "n_episodes": int(row["n_episodes"]),
                "label": row["label"],
                "label_class": row["label_class"],
                "label_explanation": row["label_explanation"],
                "records": load_records(run / "candidates" / cid / "episodes"),
                "folder": run / "candidates" / cid,
                "features": feats[feats["candidate"] == cid].assign(run=run.name),
                "task": task,
            }
        )
    return out


def policies_of_export(export: Path) -> list[dict]:
    """The policies of a paper_repro export that have a committed skill panel (the first
    holder of each label shown in its report), labelled from the export's committed episode
    features by a label model fitted on them."""
    from evorew.behaviour.model import fit_label_model, policy_labels

    cands = pd.read_csv(export / "candidates.csv")
    feats = pd.read_csv(export / "episodes.csv")
    report = (export / "report.md").read_text()
    task = json.loads((export / "findings.json").read_text())["provenance"].get("task")
    feats = feats.drop(columns=[c for c in ("label", "label_class") if c in feats])
    pol = policy_labels(fit_label_model(feats, task=task).apply(feats)).set_index("candidate")
    first = _export_module().first_holders(cands)
    out = []
    for title in sorted(set(_panel_titles(report))):
        png = export / "figures" / f"{_export_module().panel_stem(title)}.png"
        if title not in first or not png.is_file():
            continue
        cid = first[title]  # the report's panel of a label is its first holder's first episode
        row, w = pol.loc[cid], cands.set_index("candidate").loc[cid]
        out.append(
            {
                "source": export.name,
                "candidate": cid,
                "w_t": float(w["w_t"]),
                "w_e": float(w["w_e"]),
                "n_episodes": int(row["n_episodes"]),
                "label": row["label"],
                "label_class": row["label_class"],
                "label_explanation": row["label_explanation"],
                "panel": png,
            }
        )
    return out


def _panel_titles(report: str) -> list[str]:
    return [
        ln[len("### Skill: ") :].strip()
        for ln in report.splitlines()
        if ln.startswith("### Skill: ")
    ]


def _export_module():
    """``paper_repro/export.py`` (not a package) as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("paper_repro_export", EXPORT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def build(runs: list[Path], exports: list[Path], out: Path, key: Path, seed: int) -> pd.DataFrame:
    """Write the blinded set to ``out`` and its key to ``key``; returns the key."""
    import matplotlib.image as mpimg

    from evorew.behaviour import rubric
    from evorew.pour.render import storyboard
    from evorew.record.figures import policy_figure, save_figure

    policies = [p for r in runs for p in policies_of_run(r)]
    policies += [p for e in exports for p in policies_of_export(e)]
    if not policies:
        raise SystemExit("no policies: give --runs and/or --quick")
    policies.sort(key=lambda p: (p["source"], p["candidate"]))
    order = np.random.default_rng(seed).permutation(len(policies))
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("P*.png"):
        old.unlink()
    rows = []
    for k, i in enumerate(order):
        p = policies[i]
        pid = f"P{k + 1:02d}"
        if "records" in p:
            recs, board = p["records"], p["folder"] / BOARD
            if not board.is_file():  # rendered once per policy, kept in the run store
                storyboard(recs[0], board)
            fig = policy_figure(recs, pid, board, rubric.ACCURATE, rubric.REST_WINDOW_S)
            save_figure(fig, out / pid, formats=("png",), dpi=110)
        else:
            mpimg.imsave(out / f"{pid}.png", _export_module().untitled(p["panel"]))
        (out / f"{pid}.png").chmod(0o644)  # the rater may read as another user
        rows.append({"id": pid, **{c: v for c, v in p.items() if c in KEY_COLUMNS}})
    table = pd.DataFrame(rows).sort_values("id").reset_index(drop=True)
    base = _shipped_time()
    (out / "rubric.md").write_text(rubric_text(len(table), base))
    key.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(key, index=False)
    trained = [p for p in policies if "features" in p]
    if trained:
        feats = pd.concat([p["features"] for p in trained], ignore_index=True)
        feats.to_csv(key.parent / FEATURES, index=False)
        tasks = {p["source"]: p["task"] for p in trained}
        (key.parent / TASKS).write_text(json.dumps(tasks, indent=1, default=str) + "\n")
    return table


def relabel(key: pd.DataFrame, folder: Path, exports: list[Path]) -> pd.DataFrame:
    """The key with its automatic labels made anew by this evorew's labeller: the trained
    policies' from the committed episode features in ``folder`` (:data:`FEATURES`, a model
    fitted per run with its task from :data:`TASKS`), the export policies' from the exports'
    committed features, as ``build`` labels them. SystemExit when a policy of the key is
    missing from them or is now excluded."""
    feats = pd.read_csv(folder / FEATURES)
    tasks = json.loads((folder / TASKS).read_text())
    labels = {}
    for run, f in feats.groupby("run", sort=True):
        for cid, row in labelled_policies(f.reset_index(drop=True), tasks.get(run)).iterrows():
            labels[(run, cid)] = row
    for export in exports:
        for p in policies_of_export(export):
            labels[(export.name, p["candidate"])] = p
    out = key.copy()
    cols = ("label", "label_class", "label_explanation", "n_episodes")
    for i, r in key.iterrows():
        got = labels.get((r["source"], r["candidate"]))
        if got is None:
            raise SystemExit(
                f"{r['id']} ({r['source']} {r['candidate']}): not in {folder / FEATURES} or the "
                "exports, or excluded now; rebuild the set with `build`"
            )
        for c in cols:
            out.at[i, c] = got[c]
    return out


def _shipped_time() -> float | None:
    path = ROOT / "assets" / "baseline_pour.json"
    return float(json.loads(path.read_text())["time_to_target_s"]) if path.is_file() else None


def read_rater(path: Path, ids: list[str]) -> pd.DataFrame:
    """The rater's CSV, checked: the columns, one row per id of the key, known classes."""
    if not path.is_file():
        raise SystemExit(f"no rater labels at {path}: the rater writes them (see rubric.md)")
    df = pd.read_csv(path, dtype=str, skipinitialspace=True).fillna("")
    missing = [c for c in ("id", "class", "name", "reason") if c not in df]
    if missing:
        raise SystemExit(f"{path} lacks the columns {missing}; the header is id,class,name,reason")
    df["id"] = df["id"].str.strip().str.upper().str.removesuffix(".PNG")
    df["class"] = df["class"].str.strip().str.lower().map(CLASS_WORDS)
    bad = df.loc[df["class"].isna(), "id"].tolist()
    if bad:
        raise SystemExit(f"{path}: rows {bad} have a class other than {CLASSES}")
    dup = df.loc[df["id"].duplicated(), "id"].tolist()
    lost, extra = sorted(set(ids) - set(df["id"])), sorted(set(df["id"]) - set(ids))
    if dup or lost or extra:
        raise SystemExit(f"{path}: ids duplicated {dup}, missing {lost}, unknown {extra}")
    return df.set_index("id").loc[ids].reset_index()


def kappa(a: pd.Series, b: pd.Series) -> float:
    """Cohen's kappa of two label series (NaN when chance agreement is 1)."""
    p_o = float((a.to_numpy() == b.to_numpy()).mean())
    p_e = sum(float((a == c).mean() * (b == c).mean()) for c in CLASSES)
    return (p_o - p_e) / (1 - p_e) if p_e < 1 else float("nan")


def compare(key: pd.DataFrame, rater: pd.DataFrame) -> str:
    """The agreement report (see the module docstring)."""
    auto, human = key["label_class"], rater["class"]
    same = auto.to_numpy() == human.to_numpy()
    lines = [
        f"{len(key)} policies; class agreement {same.mean():.1%} ({same.sum()}/{len(key)}), "
        f"Cohen's kappa {kappa(auto, human):.3f}",
        "per automatic class (agreed / policies):",
    ]
    for c in CLASSES:
        m = (auto == c).to_numpy()
        if m.any():
            lines.append(f"  {c:<9} {same[m].sum()}/{m.sum()} ({same[m].mean():.0%})")
    lines.append("confusion (rows: automatic, columns: rater):")
    lines.append(
        pd.crosstab(auto, human).reindex(index=CLASSES, columns=CLASSES, fill_value=0).to_string()
    )
    name = key["label"].str.lower().str.split(",").str[0].str.strip()
    said = rater["name"].str.lower().str.strip()
    head = np.array([n in s or s in n for n, s in zip(name, said, strict=True)])
    lines.append(
        f"names: the automatic name's head in the rater's name (or back) {head.mean():.1%}"
    )
    differ = key.loc[~same].assign(rater_class=human[~same], rater_name=rater["name"][~same])
    if len(differ):
        lines.append("disagreements:")
        for i, r in differ.iterrows():
            lines.append(
                f"  {r['id']} ({r['source']} {r['candidate']}): automatic {r['label_class']} "
                f"'{r['label']}', rater {r['rater_class']} '{r['rater_name']}'"
            )
            lines.append(f"      automatic: {r['label_explanation']}")
            lines.append(f"      rater: {rater.at[i, 'reason']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="write the blinded set and its key")
    b.add_argument("--runs", type=Path, nargs="*", default=[], help="run stores of learnt policies")
    b.add_argument("--quick", type=Path, nargs="*", default=[], help="paper_repro exports")
    b.add_argument("--out", type=Path, required=True, help="the blinded folder (for the rater)")
    b.add_argument("--key", type=Path, default=KEY, help="where the key goes (not in --out)")
    b.add_argument("--seed", type=int, default=0, help="seed of the order of the ids")
    c = sub.add_parser("compare", help="compare the rater's labels with the key")
    c.add_argument("--key", type=Path, default=KEY)
    c.add_argument("--rater", type=Path, default=RATER)
    r = sub.add_parser("relabel", help="label the key anew from the committed features")
    r.add_argument("--key", type=Path, default=KEY, help="the key (features beside it)")
    r.add_argument("--quick", type=Path, nargs="*", default=[QUICK], help="paper_repro exports")
    args = ap.parse_args(argv)
    if args.cmd == "build":
        if args.key.resolve().is_relative_to(args.out.resolve()):
            raise SystemExit("--key must not be inside --out: the rater sees --out")
        table = build(args.runs, args.quick, args.out, args.key, args.seed)
        counts = table["label_class"].value_counts().reindex(CLASSES, fill_value=0)
        print(f"{len(table)} policies -> {args.out} (key: {args.key})")
        print("automatic classes: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        return 0
    key = pd.read_csv(args.key)
    if args.cmd == "relabel":
        new = relabel(key, args.key.parent, args.quick)
        moved = new[new["label"] != key["label"]]
        new.to_csv(args.key, index=False)
        print(f"relabelled {len(new)} policies -> {args.key}; {len(moved)} changed label:")
        for i, row in moved.iterrows():
            print(f"  {row['id']}: {key.at[i, 'label']!r} -> {row['label']!r}")
        return 0
    print(compare(key, read_rater(args.rater, key["id"].tolist())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
