"""The ``evorew`` command line: wires each layer's commands into one parser.

evorew demo                 the main job on a small embedded default (grid, labels, report)
evorew pour                 run scripted reference behaviours and print what was measured
evorew grid | explore       reward-mutation search (the paper's grid, open-ended evolution)
evorew atlas                one policy conditioned on the weights, mapped over the weight box
evorew resume | status RUN  continue an interrupted run, show its progress
evorew repair RUN           rebuild a damaged candidates table from the candidate folders
evorew label RUN            label a run's policies automatically
evorew record | review RUN  write rerun recordings, open them in the viewer
evorew report RUN           write the run's report (Markdown + HTML)
evorew skills [export] RUN  list a run's skills, export them into a skill library
evorew play SKILL_DIR       run an exported skill in the task
evorew --version            evorew's version and those of the libraries that change results
"""

from __future__ import annotations

import argparse
import sys


def _pour_parser(subparsers) -> None:
    from evorew.pour import zoo

    p = subparsers.add_parser(
        "pour",
        help="run scripted reference behaviours and print what the task measured",
        description="Run scripted reference behaviours of the skill zoo side by side, print the "
        "scale, spill and timing each produced, and optionally save records and storyboards.",
    )
    p.add_argument(
        "--behaviour",
        "-b",
        nargs="+",
        default=["base_pour"],
        choices=[*zoo.BEHAVIOURS, "all"],
        help="behaviours to run (default base_pour)",
    )
    p.add_argument("--variants", type=int, default=1, help="variants of each behaviour")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="directory for episode records and storyboards")
    p.set_defaults(func=_cmd_pour)


def _cmd_pour(args) -> int:
    from evorew.pour import demo, zoo

    behaviours = list(zoo.BEHAVIOURS) if "all" in args.behaviour else args.behaviour
    demo.print_scripted(behaviours, args.variants, args.seed, args.out)
    return 0


def _demo_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the main job on a small embedded default, end to end",
        description="A small reward-mutation grid trained with PPO on the pouring task, labelled, "
        "recorded to rerun and reported, in a few minutes on a 2-core machine.",
    )
    p.add_argument("--out", default="runs/demo", help="run directory (default runs/demo)")
    p.add_argument("--profile", default="demo", help="embedded config profile (default demo)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set ppo.total_env_steps=20000",
    )
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args) -> int:
    from evorew import demo

    return demo.run_demo(args.out, args.profile, args.set)


class _VersionAction(argparse.Action):
    """``--version``: :func:`evorew.versions.version_text` (read only when asked for)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from evorew.versions import version_text

        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="evorew", description="Evolutionary reward search with automatic behaviour labelling."
    )
    parser.add_argument(
        "--version",
        action=_VersionAction,
        help="print evorew's version and those of the libraries that change results, and exit",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _demo_parser(sub)
    _pour_parser(sub)
    from evorew.atlas import cli as atlas_cli
    from evorew.behaviour import cli as behaviour_cli
    from evorew.record import cli as record_cli
    from evorew.search import cli as search_cli
    from evorew.skills import cli as skills_cli

    search_cli.add_parser(sub)
    behaviour_cli.add_parser(sub)
    record_cli.add_parser(sub)
    skills_cli.add_parser(sub)
    atlas_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:  # answered before building the parser imports mujoco and jax
        from evorew.versions import version_text

        print(version_text())
        return 0
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; finished work is saved (evorew resume RUN continues)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
