"""``evorew atlas``: train the skill atlas, evaluate its lattice, and add points to it.

evorew atlas --config FILE --out RUN [--set KEY=VALUE ...] [--no-finish]
evorew atlas point RUN --w-t S --w-e E     the atlas at fixed weights as a row of the run
                                           (evaluated, labelled): export it with
                                           `evorew skills export RUN --candidate ID`
``evorew resume RUN`` continues a killed atlas run (evorew.search.cli dispatches it to
:func:`evorew.atlas.run.resume_atlas`).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from typing import Any

from evorew.config import ConfigError
from evorew.search.store import StoreError

_EXAMPLE = """examples:
  evorew atlas --config paper_repro/profiles/quick.toml --set ppo.total_env_steps=4000000 \\
      --out runs/atlas
  evorew atlas --set atlas.sampling=box --set atlas.lattice=5 --out runs/atlas-box
  evorew atlas point runs/atlas --w-t 2.2 --w-e 0.3
  evorew resume runs/atlas"""


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "atlas",
        help="train one policy conditioned on the reward weights and map the weight box",
        description="Train the skill atlas (one policy and value with the normalised weights "
        "in their input, each episode under its own drawn weights), evaluate it on a lattice "
        "over the grid's box, label it and draw the filled weight -> skill map. `atlas point "
        "RUN --w-t --w-e` adds the atlas at chosen weights as a row of the run.",
        epilog=_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("what", nargs="*", metavar="point RUN", help="add a point to RUN")
    p.add_argument(
        "--config",
        metavar="FILE",
        help="a search config (.toml/.yaml) with an "
        "optional [atlas] section (evorew.atlas.config.AtlasSettings)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set atlas.lattice=5 or ppo.lr=1e-4",
    )
    p.add_argument("--out", metavar="RUN", help="new run directory (default runs/atlas-<UTC>)")
    p.add_argument(
        "--no-finish",
        action="store_true",
        help="stop after training and evaluation (no labels, recordings, report)",
    )
    p.add_argument("--w-t", type=float, help="point: time weight w_t, seconds")
    p.add_argument("--w-e", type=float, help="point: effort weight w_e")
    p.set_defaults(func=cmd_atlas)


def _error(e: Exception) -> int:
    print(f"error: {e}", file=sys.stderr)
    return 2


def cmd_atlas(args: argparse.Namespace) -> int:
    if args.what:
        return _cmd_point(args)
    from evorew.atlas.config import load_atlas_config
    from evorew.atlas.run import run_atlas

    try:
        config = load_atlas_config(args.config, args.overrides)
    except ConfigError as e:
        return _error(e)
    out = args.out or f"runs/atlas-{_dt.datetime.now(_dt.UTC):%Y%m%d-%H%M%S}"
    print(f"evorew atlas: run directory {out}", file=sys.stderr)
    try:
        run_atlas(config, out)
    except (ConfigError, StoreError, ValueError) as e:
        return _error(e)
    return _finish(out, args)


def _finish(run: str, args: argparse.Namespace) -> int:
    if getattr(args, "no_finish", False):
        return 0
    from evorew.atlas.finish import finish_atlas

    finish_atlas(run)
    return 0


def _cmd_point(args: argparse.Namespace) -> int:
    if len(args.what) != 2 or args.what[0] != "point":
        return _error(
            ValueError(
                f"unknown atlas command {' '.join(args.what)!r}; use "
                "`evorew atlas point RUN --w-t S --w-e E`"
            )
        )
    if args.w_t is None or args.w_e is None:
        return _error(ValueError("atlas point needs --w-t and --w-e"))
    from evorew.atlas.run import add_point
    from evorew.pipeline import label_run
    from evorew.reward import RewardWeights

    run = args.what[1]
    try:
        RewardWeights(1.0, args.w_t, args.w_e)  # the weights' own checks, named
        cid = add_point(run, args.w_t, args.w_e)
        cands, _, _ = label_run(run)
    except (StoreError, ValueError, FileNotFoundError) as e:
        return _error(e)
    row = cands.set_index("candidate").loc[cid]
    print(
        f"{cid}: {row['label']} ({row['label_class']}); export it with "
        f"`evorew skills export {run} --candidate {cid} --out SKILLS`"
    )
    return 0
