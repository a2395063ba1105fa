"""``evorew skills RUN``, ``evorew skills export RUN --out DIR`` and ``evorew play SKILL_DIR``."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

from evorew.skills.catalog import SkillError

_EPILOG = """examples:
  evorew skills runs/demo                           list the run's skills, best policy first
  evorew skills export runs/demo --out skills/      write (or merge into) a skill library
  evorew play skills/fast-pour--demo--grid_t0_e1_s0 --episodes 3 --video fast.mp4"""


def add_parser(subparsers) -> None:
    """Register ``skills`` and ``play`` on an argparse subparsers object."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "skills",
        help="list a run's skills, or export them into a skill library",
        description="`evorew skills RUN` lists the skills a run found (one entry per label, its "
        "policies best first); `evorew skills export RUN --out DIR` writes each skill's "
        "checkpoint, card, storyboard, video and rerun recording into the library DIR, merging "
        "with what is there (nothing is overwritten).",
        epilog=_EPILOG,
        formatter_class=fmt,
    )
    p.add_argument("what", nargs="+", metavar="RUN | export RUN", help="a run, or export RUN")
    p.add_argument("--json", action="store_true", help="list as JSON")
    p.add_argument("--out", type=Path, help="export: the skill library folder")
    p.add_argument("--label", action="append", default=[], help="export: only this label")
    p.add_argument("--candidate", action="append", default=[], help="export: this policy")
    p.add_argument(
        "--per-label", type=int, default=1, help="export: best N policies per label (0: all)"
    )
    p.add_argument(
        "--include-none",
        action="store_true",
        help="export: also policies labelled 'no policy' (to inspect what failed)",
    )
    p.set_defaults(func=cmd_skills)

    q = subparsers.add_parser(
        "play",
        help="run an exported skill in the task and show what it does",
        description="Run an exported skill in its task, print what it measured next to its "
        "card, and optionally write a video or stream the episodes to rerun.",
        epilog=_EPILOG,
        formatter_class=fmt,
    )
    q.add_argument("skill", type=Path, metavar="SKILL_DIR", help="a skill folder of a library")
    q.add_argument("--episodes", type=int, default=1, help="episodes to run (default 1)")
    q.add_argument("--seed", type=int, default=0, help="seed of the initial poses")
    q.add_argument("--video", type=Path, help="write the episodes to this MP4")
    view = q.add_mutually_exclusive_group()
    view.add_argument("--viewer", action="store_true", help="show them in a spawned rerun viewer")
    view.add_argument("--connect", metavar="ADDR", help="stream them to the rerun viewer at ADDR")
    q.add_argument(
        "--allow-mismatch",
        action="store_true",
        help="run even if the library versions or the task differ (with a warning)",
    )
    q.set_defaults(func=cmd_play)


def cmd_skills(args: argparse.Namespace) -> int:
    """Handler of ``evorew skills``."""
    from evorew.search.store import StoreError
    from evorew.skills.catalog import format_skills, run_skills
    from evorew.skills.export import export_skills

    what = args.what
    try:
        if len(what) == 2 and what[0] == "export":
            if args.out is None:
                raise SkillError("skills export needs --out DIR (the skill library)")
            rep = export_skills(
                what[1], args.out, args.label, args.candidate, args.per_label, args.include_none
            )
            for sid in rep.added:
                print(f"added {args.out / sid}")
            for sid in rep.kept:
                print(f"kept  {args.out / sid} (already in the library)")
            print(f"library index: {rep.index}")
            _refresh_report(Path(what[1]))
            return 0
        if len(what) != 1:
            raise SkillError(f"expected RUN or export RUN, got {' '.join(what)}")
        skills = run_skills(what[0])
    except (SkillError, StoreError, FileNotFoundError) as e:
        print(f"evorew skills: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(skills.to_dict("records"), indent=2, default=str))
    else:
        print(format_skills(skills))
    return 0


def _refresh_report(run: Path) -> None:
    """Rewrite the run's report (when it has one) so that it links the library entries."""
    if not (run / "report" / "report.md").is_file():
        return
    from evorew.pipeline import renderable
    from evorew.pour.render import storyboard
    from evorew.record.report import write_report

    path = write_report(run, storyboard=storyboard if renderable(run) else None)
    print(f"report updated with the library links: {path.with_suffix('.html')}")


def _fmt(v: float, unit: str = "") -> str:
    return "-" if not math.isfinite(v) else f"{v:.2f}{unit}"


def cmd_play(args: argparse.Namespace) -> int:
    """Handler of ``evorew play``."""
    from evorew.skills.play import SkillMismatchWarning, load, summary

    try:
        if args.episodes < 1:
            raise SkillError(f"--episodes must be >= 1, got {args.episodes}")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SkillMismatchWarning)
            skill = load(args.skill, allow_mismatch=args.allow_mismatch)
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
    except SkillError as e:
        print(f"evorew play: {e}", file=sys.stderr)
        return 2
    card = skill.card
    print(f"{card['id']}: {card['label']} [{card['class']}] - {card['explanation']}")
    records = skill.evaluate(args.episodes, args.seed)
    got, want = summary(records), card["figures"]
    print(f"{'':16s}{'this run':>10s}{'card':>10s}")
    for name, key, unit in (
        ("poured", "poured", ""),
        ("spilled", "spilled", ""),
        ("time to target", "time_to_target_s", " s"),
    ):
        print(f"{name:16s}{_fmt(got[key], unit):>10s}{_fmt(want[key], unit):>10s}")
    if args.video:
        from evorew.pour.video import write_video

        print(f"wrote {write_video(records, args.video)}")
    if args.viewer or args.connect:
        from evorew.record.live import LiveStream

        try:
            live = LiveStream.open(skill.path, viewer=args.viewer, connect=args.connect)
        except (ValueError, RuntimeError) as e:
            print(f"evorew play: {e}", file=sys.stderr)
            return 2
        live.evaluated(card["provenance"]["candidate"], records)
        live.close()
        print(f"sent {len(records)} episode(s) to {live.url}")
    return 0
