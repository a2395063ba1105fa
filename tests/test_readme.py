"""Every command in README.md works: the CI commands, each ``evorew`` command (its ``--help``,
and a cheap real run on the fake backend in a temp dir), and the Python API block."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
import tomllib
from importlib import import_module
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
#: Cheap settings added to the README's commands that train (the fake backend: milliseconds).
FAKE = ["--set", "backend=fake", "--set", "fake.steps=24"]


def code_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced code block of a Markdown text, in order."""
    return [(m[1], m[2]) for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, re.M | re.S)]


def commands(body: str) -> list[str]:
    """The shell commands of a code block: one per non-empty line, comments removed."""
    out = []
    for line in body.splitlines():
        cmd = line.split(" #")[0].strip()
        if cmd and not cmd.startswith("#"):
            out.append(cmd)
    return out


def evorew_commands() -> list[list[str]]:
    """Argument lists of the README's ``evorew ...`` commands (the Commands block), with
    optional ``[...]`` parts dropped."""
    block = [b for lang, b in code_blocks(README) if lang == "bash" and "evorew status" in b]
    assert len(block) == 1, "README.md needs one bash block listing the evorew commands"
    cmds = [re.sub(r"\[[^\]]*\]", "", c) for c in commands(block[0])]
    assert all(c.startswith("evorew ") for c in cmds), cmds
    return [shlex.split(c)[1:] for c in cmds]


def _evorew() -> Path:
    exe = Path(sys.executable).parent / "evorew"
    assert exe.is_file(), f"the evorew entry point is not installed next to {sys.executable}"
    return exe


def _run(args: list[str], cwd: Path, timeout: float = 180) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [str(_evorew()), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    assert proc.returncode == 0, f"evorew {' '.join(args)} failed:\n{proc.stderr[-3000:]}"
    return proc


def test_first_block_is_what_ci_runs():
    lang, body = code_blocks(README)[0]
    install, test = commands(body)
    assert lang == "bash"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test in ci, f"the README's test command {test!r} is not a line of .ci/run"
    assert install.startswith("python3 -m venv .venv && ") and "python3 -m venv .venv" in ci
    extras = re.findall(r'-e "\.\[([\w,]+)\]"', install)
    assert extras, f"the install command {install!r} installs no extra"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert set(extras[0].split(",")) <= set(project["optional-dependencies"])
    assert install.endswith(".venv/bin/evorew demo")


def test_evorew_entry_point_exists():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, _, func = scripts["evorew"].partition(":")
    assert callable(getattr(import_module(module), func))


def test_readme_lists_every_cli_command():
    from evorew.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    listed = {c[0] for c in evorew_commands()}
    # `record` writes what `review` opens; the README documents it under "Reviewing a run"
    assert listed | {"record"} == set(sub.choices), sorted(set(sub.choices) - listed)


@pytest.mark.slow
@pytest.mark.parametrize("sub", sorted({c[0] for c in evorew_commands()}))
def test_every_readme_command_has_help(sub, tmp_path):
    out = _run([sub, "--help"], tmp_path, timeout=60).stdout
    assert out.startswith("usage: evorew " + sub)


def _add_fake(args: list[str]) -> list[str]:
    """The README command made cheap: training commands run on the fake backend; the demo
    also writes into the temp dir; review only prints the viewer command."""
    sub = args[0]
    if sub in ("grid", "explore"):
        return [*args, *FAKE] + (["--set", "population=3"] if sub == "explore" else [])
    if sub == "demo":
        return [*args, *FAKE]
    if sub == "review":
        return [*args, "--dry-run"]
    if sub in ("play", "atlas") or args[:2] == ["skills", "export"]:
        # the fake backend's policies cannot run in the task: tests/skills exports and plays
        # a tiny real PPO run (tests/atlas trains a tiny atlas); here the help must answer
        return [sub, "--help"]
    return args


@pytest.mark.slow
def test_readme_commands_run(tmp_path):
    """Run the Commands block in order in a temp dir (the profiles linked in), cheaply."""
    (tmp_path / "paper_repro").symlink_to(ROOT / "paper_repro")
    out: dict[str, str] = {}
    for args in evorew_commands():
        if args[:3] == ["pour", "-b", "all"]:
            args = ["pour", "-b", "base_pour"]  # one scripted episode instead of seven
        out[args[0]] = _run(_add_fake(args), tmp_path).stdout
    smoke = tmp_path / "runs" / "smoke"
    assert "4 done" in out["status"] and "0 failed" in out["status"]
    assert (tmp_path / "runs" / "demo" / "report" / "report.html").is_file()
    assert "base_pour" in out["pour"]
    assert (tmp_path / "runs" / "explore" / "candidates.parquet").is_file()
    assert "labelled 4 candidates" in out["label"]
    assert "paper (of 25)" in (smoke / "report" / "report.md").read_text()
    assert "127.0.0.1" in out["review"]  # the viewer command, bound to localhost
    assert "intact" in out["repair"] and "[" in out["skills"]


@pytest.mark.slow
def test_python_api_block_runs(tmp_path):
    (block,) = [b for lang, b in code_blocks(README) if lang == "python" and "zoo" in b]
    assert "n_per_behaviour=2" in block
    code = block.replace("n_per_behaviour=2", "n_per_behaviour=1")  # 7 episodes, not 14
    code += (
        "\nassert len(records) == 7 and len(table) == 7 and len(labels) == 7"
        "\nassert labels['label'].astype(str).str.len().gt(0).all()"
        "\nprint(sorted(set(labels['label'])))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_paths_the_readme_names_exist():
    layout = [b for lang, b in code_blocks(README) if not lang and "evorew/pour/" in b]
    assert len(layout) == 1, "README.md needs its Layout block"
    named = [line.split()[0] for line in layout[0].splitlines() if line and not line[0].isspace()]
    named += re.findall(r"`([\w./-]+\.(?:md|toml|py|yaml))`", README)
    named += re.findall(r"--config ([\w./-]+\.(?:toml|yaml))", README)
    missing = [p for p in named if not (ROOT / p).exists()]
    assert len(named) >= 10 and not missing, f"README.md names missing paths: {missing}"
