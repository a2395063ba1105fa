"""Command-line handlers of the search layer: ``evorew grid|explore|resume|status``.

``add_parser(subparsers)`` registers the commands (the main CLI wires it in); each handler
takes the argparse namespace and returns an exit code. ``python -m evorew.search.cli`` runs
them standalone.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evorew.config import ConfigError, apply_overrides, from_dict, load_config, to_dict
from evorew.search.config import BudgetConfig, SearchConfig
from evorew.search.store import RunStore, StoreError

_EXAMPLE = """examples:
  evorew grid --out runs/paper --set seeds=[0,1,2]
  evorew grid --config grid.toml --set backend=fake --set budget.max_trainings=5
  evorew explore --set budget.max_generations=10 --executor ray --address auto
  evorew resume runs/paper --set budget.max_trainings=0
  evorew status runs/paper"""


def _common(p: argparse.ArgumentParser, config: bool = True) -> None:
    if config:
        p.add_argument(
            "--config",
            metavar="FILE",
            help="experiment config (.toml/.yaml) with "
            "SearchConfig keys; sections [budget], [task], [ppo], [fake]",
        )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set ppo.lr=1e-3 (repeatable; values "
        "are TOML literals, else strings)"
        if config
        else "override a budget key, e.g. --set budget.max_trainings=100",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        help="where chunks run (default: the config's executor)",
    )
    p.add_argument("--address", help="Ray cluster address to join (ray executor), e.g. auto")
    live = p.add_mutually_exclusive_group()
    live.add_argument(
        "--viewer",
        action="store_true",
        help="stream the run to a rerun viewer spawned on 127.0.0.1 while it trains",
    )
    live.add_argument(
        "--connect",
        metavar="ADDR",
        help="stream the run to the rerun viewer or gRPC server at ADDR (PORT, HOST:PORT or "
        "rerun+http://HOST:PORT/proxy) while it trains",
    )
    p.add_argument(
        "--no-finish",
        action="store_true",
        help="stop after training and evaluation (skip labelling, rerun recordings and report)",
    )


def add_parser(subparsers: Any) -> None:
    """Register ``grid``, ``explore``, ``resume``, ``repair`` and ``status`` on an argparse
    subparsers."""
    fmt = argparse.RawDescriptionHelpFormatter
    for mode, text in (
        ("grid", "train the paper's structured 5x5 reward-weight grid"),
        ("explore", "open-ended exploration: mutate, train, select over generations"),
    ):
        p = subparsers.add_parser(
            mode, help=text, description=text, epilog=_EXAMPLE, formatter_class=fmt
        )
        _common(p)
        p.add_argument(
            "--out", metavar="RUN", help=f"new run directory (default runs/{mode}-<UTC time>)"
        )
        if mode == "explore":
            p.add_argument(
                "--from-atlas",
                metavar="ATLAS_RUN",
                help="start generation 0 at the label boundaries of a labelled atlas run "
                "(evorew atlas): where neighbouring lattice points differ",
            )
        p.set_defaults(func=cmd_run, mode=mode)
    p = subparsers.add_parser(
        "resume",
        help="continue a killed or budget-stopped run",
        description="continue a run, skipping finished candidates",
        epilog=_EXAMPLE,
        formatter_class=fmt,
    )
    p.add_argument("run", metavar="RUN", help="run directory")
    _common(p, config=False)
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="also train the failed candidates again (a training error, diverged physics, a "
        "chunk lost more often than fault_retries), with their own weights and seeds",
    )
    p.set_defaults(func=cmd_resume)
    p = subparsers.add_parser(
        "repair",
        help="rebuild a missing or corrupt candidates table from the candidate folders",
        description="Rebuild RUN/candidates.parquet (and the label columns) from the candidate "
        "folders when it is missing or corrupt; report what was recovered. Nothing is deleted: "
        "a damaged table is kept beside the new one. `evorew resume` does this by itself.",
    )
    p.add_argument("run", metavar="RUN", help="run directory")
    p.add_argument("--force", action="store_true", help="rebuild even if the table reads fine")
    p.set_defaults(func=cmd_repair)
    p = subparsers.add_parser(
        "status",
        help="progress of a run",
        description="done/running/pending/failed counts, best and most novel candidates so far",
    )
    p.add_argument("run", metavar="RUN", help="run directory")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_status)


def _with_executor(config: SearchConfig, args: argparse.Namespace) -> SearchConfig:
    extra = {}
    if getattr(args, "executor", None):
        extra["executor"] = args.executor
    if getattr(args, "address", None):
        extra["address"] = args.address
    return from_dict(SearchConfig, {**to_dict(config), **extra}) if extra else config


def _live(run_dir: str | Path, args: argparse.Namespace) -> Any:
    """The live stream asked for by ``--viewer`` / ``--connect`` (None without them)."""
    if not (getattr(args, "viewer", False) or getattr(args, "connect", None)):
        return None
    from evorew.record.live import LiveStream

    live = LiveStream.open(run_dir, viewer=args.viewer, connect=args.connect)
    print(f"streaming the run live to {live.url}", file=sys.stderr)
    return live


def _drive(args: argparse.Namespace, run_dir: str, start: Any) -> int:
    """Run ``start(watch) -> RunStore`` with the progress display and the live stream asked for,
    print the status and finish the run; errors of config, store and stream become exit code 2."""
    from evorew.search.progress import Progress, Watchers

    live = progress = None
    try:
        live = _live(run_dir, args)
        progress = Progress(run_dir, total=0)
        store = start(Watchers(progress, live))
        progress.close()
        _print_status(summary(store))
        return _finish(store, args, live)
    except (ConfigError, StoreError, ValueError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a full disk, a lost mount: every write is atomic, the run is whole
        print(
            f"error: {e}; the run is consistent: fix this, then `evorew resume {run_dir}`",
            file=sys.stderr,
        )
        return 2
    finally:
        if progress is not None:
            progress.close()
        if live is not None:
            live.close()


def cmd_run(args: argparse.Namespace) -> int:
    from evorew.search.loop import run_explore, run_grid

    try:
        config = _with_executor(load_config(SearchConfig, args.config, args.overrides), args)
        if getattr(args, "from_atlas", None):
            from evorew.atlas.boundaries import start_weights

            starts = start_weights(args.from_atlas)
            config = from_dict(SearchConfig, {**to_dict(config), "start_weights": starts})
            print(
                f"starting at {len(starts)} label boundaries of {args.from_atlas}", file=sys.stderr
            )
    except (ConfigError, StoreError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = args.out or f"runs/{args.mode}-{_dt.datetime.now(_dt.UTC):%Y%m%d-%H%M%S}"
    print(f"evorew {args.mode}: run directory {out}", file=sys.stderr)
    run = run_grid if args.mode == "grid" else run_explore
    return _drive(args, out, lambda live: run(config, out, live=live))


def _finish(store: RunStore, args: argparse.Namespace, live: Any = None) -> int:
    """Label the run, write its rerun recordings and its report (unless ``--no-finish``)."""
    if getattr(args, "no_finish", False):
        return 0
    from evorew.pipeline import finish_run

    finish_run(store.path, live=live)
    return 0


def cmd_resume(args: argparse.Namespace) -> int:
    from evorew.search.loop import resume

    try:
        store = RunStore.open(args.run, check_table=False)  # resume repairs a damaged table
        if store.meta["mode"] == "atlas":
            return _resume_atlas(args)
        config = SearchConfig.from_saved(store.meta["config"])
        budget = None
        if args.overrides:
            bad = [o for o in args.overrides if not o.strip().startswith("budget.")]
            if bad:
                raise ConfigError(f"resume only changes the budget; not allowed: {bad}")
            d = apply_overrides({"budget": to_dict(config.budget)}, args.overrides)
            budget = from_dict(BudgetConfig, d["budget"], "budget.")
    except (ConfigError, StoreError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    changes = {k: v for k in ("executor", "address") if (v := getattr(args, k, None))}
    retry = args.retry_failed
    return _drive(
        args,
        args.run,
        lambda live: resume(args.run, budget=budget, live=live, retry_failed=retry, **changes),
    )


def _resume_atlas(args: argparse.Namespace) -> int:
    """``evorew resume`` of an atlas run (:mod:`evorew.atlas`): as configured, no changes."""
    from evorew.atlas.finish import finish_atlas
    from evorew.atlas.run import resume_atlas

    if args.overrides or args.retry_failed:
        print("error: an atlas run resumes as it was configured; drop --set", file=sys.stderr)
        return 2
    try:
        resume_atlas(args.run)
    except (ConfigError, StoreError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.no_finish:
        finish_atlas(args.run)
    return 0


def cmd_repair(args: argparse.Namespace) -> int:
    """Handler of ``evorew repair``."""
    from evorew.search.repair import repair

    try:
        report = repair(args.run, force=args.force)
    except StoreError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(report.text())
    return 0


def summary(store: RunStore) -> dict[str, Any]:
    """Progress of a run: status counts, best (task score) and most novel done candidates."""
    from evorew.search.novelty import task_score

    t = store.candidates()
    counts = {s: int((t["status"] == s).sum()) for s in ("done", "running", "pending", "failed")}
    out: dict[str, Any] = {
        "run": str(store.path),
        "mode": store.meta["mode"],
        "total": len(t),
        **counts,
        "last_stop": store.meta.get("last_stop", ""),
        "best": None,
        "most_novel": None,
        "failures": t.loc[t["status"] == "failed", ["candidate", "reason"]]
        .head(5)
        .to_dict("records"),
    }
    out["in_training"] = _saved_chunks(store)
    done = t[t["status"] == "done"]
    if len(done):
        score = task_score(done["poured_mean"], done["spilled_mean"])
        b = done.iloc[int(np.argmax(score))]
        out["best"] = {
            "candidate": b["candidate"],
            "score": float(np.max(score)),
            "w_t": float(b["w_t"]),
            "w_e": float(b["w_e"]),
            "poured_mean": float(b["poured_mean"]),
            "spilled_mean": float(b["spilled_mean"]),
        }
        nv = done["novelty"].to_numpy(float)
        finite = np.where(np.isfinite(nv), nv, -np.inf)
        if np.isfinite(finite).any():
            n = done.iloc[int(np.argmax(finite))]
            out["most_novel"] = {
                "candidate": n["candidate"],
                "novelty": float(n["novelty"]),
                "w_t": float(n["w_t"]),
                "w_e": float(n["w_e"]),
            }
    return out


def _saved_chunks(store: RunStore) -> list[dict[str, Any]]:
    """The training states kept in ``RUN/train_state``, each with the candidates it trains and
    their statuses: where a resume goes on from (a chunk in training, or stopped), or, for a
    chunk lost with its worker or its Ray, where ``--retry-failed`` goes on from."""
    from evorew.ppo.train_state import peek
    from evorew.search.backends import train_state_path
    from evorew.search.loop import planned_chunks

    folder = store.path / "train_state"
    files = sorted(folder.glob("chunk-*.npz"))
    if not files:
        return []
    t = store.candidates()
    status = dict(zip(t["candidate"], t["status"], strict=True))
    size = SearchConfig.from_saved(store.meta["config"]).chunk
    sets = [[c] for c in t["candidate"]]
    for _, gen in t.groupby("generation", sort=True):
        for chunk in planned_chunks(gen, size):  # a chunk, and its lost members retried together
            sets += [chunk, [c for c in chunk if status[c] == "failed"]]
    owner = {train_state_path(folder, s).name: s for s in sets if s}
    out = []
    for path in files:
        if (head := peek(path)) is not None:
            members = owner.get(path.name, [])
            states = sorted({status[c] for c in members})
            out.append({"file": path.name, "candidates": members, "status": states, **head})
    return out


def _print_status(s: dict[str, Any]) -> None:
    print(
        f"{s['run']} ({s['mode']}): {s['done']} done, {s['running']} running, "
        f"{s['pending']} pending, {s['failed']} failed of {s['total']}"
        + (f"; last stop: {s['last_stop']}" if s["last_stop"] else "")
    )
    if s["best"]:
        b = s["best"]
        print(
            f"  best:       {b['candidate']} score {b['score']:.3f} (poured "
            f"{b['poured_mean']:.2f}, spilled {b['spilled_mean']:.2f}; w_t {b['w_t']:.3g}, "
            f"w_e {b['w_e']:.3g})"
        )
    if s["most_novel"]:
        n = s["most_novel"]
        print(
            f"  most novel: {n['candidate']} novelty {n['novelty']:.3f} (w_t {n['w_t']:.3g}, "
            f"w_e {n['w_e']:.3g})"
        )
    for f in s["failures"]:
        print(f"  failed:     {f['candidate']}: {f['reason']}")
    for c in s.get("in_training", []):
        who = f" [{', '.join(c['candidates'])}]" if c.get("candidates") else ""
        if "failed" in c.get("status", []):
            then = "lost with its worker or Ray: a resume with --retry-failed goes on from there"
        else:
            then = "a resume goes on from there"
        print(
            f"  saved:      {c['file']}{who} after update {c['update'] + 1} of {c['updates']} "
            f"({then})"
        )


def cmd_status(args: argparse.Namespace) -> int:
    try:
        s = summary(RunStore.open(Path(args.run)))
    except StoreError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from evorew.search.progress import describe, read_progress

    state = read_progress(args.run) if s["running"] else None
    if state is not None:
        s["progress"] = state
    if args.json:
        print(json.dumps(s, indent=2, default=str))
    else:
        _print_status(s)
        if state is not None:
            print(f"  {describe(state)}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="evorew", description="evorew reward search")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
