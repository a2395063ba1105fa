"""``evorew record RUN``, ``evorew review RUN`` and ``evorew report RUN``.

``review`` opens the run's recordings in the rerun viewer (native by default, ``--web`` serves
the web viewer, prints the address that loads the recordings and opens it in the system's
browser when there is one); the viewer binds 127.0.0.1 only and runs with analytics off
(:mod:`evorew.record.viewer`). Logging to files (``record``) never sends anything.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path

from evorew.record.run_data import load_run
from evorew.record.viewer import (
    DEFAULT_PORT,
    LOCALHOST,
    open_in_browser,
    stop_process_group,
    viewer_command,
    viewer_env,
    wait_for_port,
    web_viewer_url,
)
from evorew.search.store import StoreError


def _recordings(run_dir: Path, rewrite: bool, dry_run: bool) -> list[Path]:
    rec_dir = run_dir / "recordings"
    files = sorted(rec_dir.glob("*.rrd")) if rec_dir.is_dir() else []
    if (rewrite or not files) and not dry_run:
        from evorew.record.recordings import write_run_recordings

        print(f"writing recordings of {run_dir} into {rec_dir}")
        files = write_run_recordings(run_dir)
    return files


def cmd_record(args: argparse.Namespace) -> int:
    """Handler of ``evorew record``: write RUN/recordings/*.rrd."""
    from evorew.record.recordings import write_run_recordings

    try:
        write_run_recordings(
            args.run, particle_stride=args.particle_stride, max_episodes=args.max_episodes
        )
    except (StoreError, ValueError) as e:
        print(f"evorew record: {e}", file=sys.stderr)
        return 2
    return 0


def cmd_review(args: argparse.Namespace) -> int:
    """Handler of ``evorew review``: open the run's recordings in the viewer."""
    run_dir = Path(args.run)
    try:
        load_run(run_dir)
        files = _recordings(run_dir, args.rewrite, args.dry_run)
        if args.candidate:
            want = {f"candidate_{c}.rrd" for c in args.candidate} | {"overview.rrd"}
            files = [f for f in files if f.name in want]
        if args.dry_run and not files:
            files = [run_dir / "recordings" / "overview.rrd"]
            print("(dry run: recordings not written yet; `evorew record RUN` writes them)")
        cmd = viewer_command(files, web=args.web, port=args.port, web_port=args.web_port)
    except (StoreError, ValueError) as e:
        print(f"evorew review: {e}", file=sys.stderr)
        return 2
    url = web_viewer_url(args.port, args.web_port)
    what = (
        f"serving the web viewer (HTTP on {LOCALHOST}:{args.web_port}, gRPC on "
        f"{LOCALHOST}:{args.port})"
        if args.web
        else "spawning the native rerun viewer"
    )
    print(f"{what} with {len(files)} recording(s), analytics off:")
    print("  " + " ".join(cmd))
    if args.dry_run:
        if args.web:
            print(f"the recordings would load at {url}")
        return 0
    # its own process group: stopping review (Ctrl-C, SIGTERM) stops the viewer and rerun's
    # server process under it, which the ``rerun_cli`` wrapper would leave running
    proc = subprocess.Popen(cmd, env=viewer_env(), start_new_session=True)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        if args.web:
            if not wait_for_port(args.web_port, proc):
                print("evorew review: the web viewer did not start (see above)", file=sys.stderr)
                return proc.wait() or 1
            opened = not args.no_browser and open_in_browser(url)
            print(
                f"open {url} in a browser to see the recordings"
                + (" (opened in your browser)" if opened else "")
                + "; Ctrl-C stops the viewer",
                flush=True,
            )
        return proc.wait()
    except KeyboardInterrupt:
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop_process_group(proc)


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def cmd_report(args: argparse.Namespace) -> int:
    """Handler of ``evorew report``: write RUN/report/report.md (+ .html and figures)."""
    from evorew.record.report import write_report

    storyboard = None
    if args.storyboards:
        try:
            from evorew.pour.render import storyboard
        except ImportError as e:
            print(f"evorew report: --storyboards needs evorew.pour.render ({e})", file=sys.stderr)
            return 2
    try:
        path = write_report(args.run, storyboard=storyboard, max_skills=args.max_skills)
    except (StoreError, ValueError) as e:
        print(f"evorew report: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path} and {path.with_suffix('.html')} (figures in {path.parent / 'figures'})")
    return 0


def add_parser(subparsers) -> list[argparse.ArgumentParser]:
    """Add the ``record``, ``review`` and ``report`` commands to argparse ``subparsers``."""
    rec = subparsers.add_parser("record", help="write the run's rerun recordings (RUN/recordings)")
    rec.add_argument("run", type=Path, help="run directory")
    rec.add_argument(
        "--particle-stride",
        type=int,
        default=1,
        help="log particles every N control steps (default 1: all)",
    )
    rec.add_argument(
        "--max-episodes",
        type=int,
        default=None,
        help="at most N episodes per candidate (default: all)",
    )
    rec.set_defaults(func=cmd_record)

    rev = subparsers.add_parser("review", help="open the run's recordings in the rerun viewer")
    rev.add_argument("run", type=Path, help="run directory")
    rev.add_argument(
        "--web",
        action="store_true",
        help=f"serve the web viewer on {LOCALHOST} instead of the native viewer",
    )
    rev.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"viewer gRPC port (default {DEFAULT_PORT})"
    )
    rev.add_argument("--web-port", type=int, default=9090, help="web viewer HTTP port (--web)")
    rev.add_argument(
        "--candidate",
        action="append",
        default=[],
        help="open only this candidate's recording (repeatable)",
    )
    rev.add_argument(
        "--no-browser",
        action="store_true",
        help="with --web: print the viewer's address but do not open a browser",
    )
    rev.add_argument("--rewrite", action="store_true", help="rewrite the recordings first")
    rev.add_argument(
        "--dry-run", action="store_true", help="print the viewer command without running it"
    )
    rev.set_defaults(func=cmd_review)

    rep = subparsers.add_parser("report", help="write the run's Markdown/HTML report")
    rep.add_argument("run", type=Path, help="run directory")
    rep.add_argument(
        "--storyboards",
        action="store_true",
        help="draw a rendered storyboard above each skill figure",
    )
    rep.add_argument("--max-skills", type=int, default=8, help="most per-skill figures")
    rep.set_defaults(func=cmd_report)
    return [rec, rev, rep]
