"""evorew as an installed package: the sdist and the wheel carry the shipped assets and the
config profiles, :mod:`evorew.resources` finds them through the package from any directory (a
user's explicit path still wins), and ``evorew --version`` names the libraries every run
records."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from evorew import resources
from evorew.behaviour.reference import SHIPPED_POLICY, load_shipped
from evorew.cli import build_parser, main
from evorew.pour.config import TaskConfig
from evorew.search.config import SearchConfig
from evorew.search.loop import resolve_init_from
from evorew.versions import PINNED

ROOT = Path(__file__).resolve().parents[1]
#: What a checkout may hold besides its sources (not copied to build the wheel from).
BUILD_OUTPUTS = (".git", ".venv", "venv", "build", "dist", "*.egg-info", "runs", "__pycache__")


def _shipped() -> list[Path]:
    """The files of the repository's assets/ (the single source of the shipped assets)."""
    return sorted(p for p in (ROOT / "assets").rglob("*") if p.is_file())


def test_the_checkout_resolves_its_own_assets_and_profiles(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no assets/ here: found through the package, not the cwd
    assert resources.assets_dir() == ROOT / "assets"
    shipped = resources.resolve("assets/baseline_pour.npz")
    assert shipped == ROOT / "assets" / "baseline_pour.npz"
    assert resources.profile("demo") == ROOT / "evorew" / "configs" / "demo.toml"
    assert {"baseline_pour.npz", "baseline_pour.json"} <= set(resources.shipped_assets())


def test_an_explicit_path_wins_over_the_shipped_asset(tmp_path, monkeypatch):
    own = tmp_path / "assets" / "baseline_pour.npz"
    own.parent.mkdir()
    own.write_bytes(b"mine")
    monkeypatch.chdir(tmp_path)
    assert resources.resolve("assets/baseline_pour.npz") == own
    assert resources.resolve(own) == own
    other = tmp_path / "elsewhere.npz"
    other.write_bytes(b"x")
    assert resources.resolve("elsewhere.npz") == other


def test_a_missing_file_names_every_place_looked_and_the_fix(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError) as e:
        resources.resolve("assets/nope.npz", "init_from")
    msg = str(e.value)
    assert msg.startswith("init_from: no file at ")
    assert str(tmp_path / "assets" / "nope.npz") in msg
    assert str(ROOT / "assets" / "nope.npz") in msg
    assert "reinstall evorew" in msg and "baseline_pour.npz" in msg
    with pytest.raises(FileNotFoundError, match=r"no file at .*other\.npz; give the path of"):
        resources.resolve("other.npz")
    with pytest.raises(FileNotFoundError, match=r"no embedded profile 'nope'.*\['demo'"):
        resources.profile("nope")


def test_init_from_names_the_shipped_policy_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = SearchConfig(init_from="assets/baseline_pour.npz", backend="fake")
    assert resolve_init_from(config).init_from == str(ROOT / "assets" / "baseline_pour.npz")
    with pytest.raises(ValueError, match="init_from: no file at .*a policy checkpoint"):
        resolve_init_from(SearchConfig(init_from="assets/missing.npz", backend="fake"))


def _version_lines(text: str) -> dict[str, str]:
    first, *rest = text.strip().splitlines()
    assert first == f"evorew {metadata.version('evorew')}"
    return dict(line.split(None, 1) for line in rest)


def test_version_names_every_pinned_library(capsys):
    assert main(["--version"]) == 0
    shown = _version_lines(capsys.readouterr().out)
    for name in PINNED[1:]:
        assert shown[name] == metadata.version(name), name
    assert shown["python"] == sys.version.split()[0]
    # the parser's flag (as in --help) prints the same
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--version"])
    assert e.value.code == 0
    assert _version_lines(capsys.readouterr().out) == shown


def test_readme_package_install_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("To use evorew as a package", 1)[1].split("```bash\n", 1)[1]
    (line,) = block.split("```", 1)[0].strip().splitlines()
    ci = [c.strip() for c in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert line in ci, f"the README's package install {line!r} is not a line of .ci/run"
    for command in ("evorew --version", "evorew pour -b base_pour"):
        assert command in ci
    assert any(c.startswith("evorew demo --set ") for c in ci)


@pytest.mark.slow
def test_the_sdist_and_its_wheel_carry_assets_and_configs_and_find_them_anywhere(tmp_path):
    # built from a copy of the sources: setuptools builds in-tree, and a build/ left by an
    # earlier build would hide what this one misses; `build` makes the sdist, then the wheel
    # from the unpacked sdist (so both must carry everything)
    src, dist = tmp_path / "src", tmp_path / "dist"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*BUILD_OUTPUTS))
    # whatever assets/ holds ships, subfolders too (a file added here only)
    (src / "assets" / "sub").mkdir()
    (src / "assets" / "sub" / "probe.txt").write_text("probe")
    proc = subprocess.run(
        [sys.executable, "-m", "build", "--outdir", str(dist), str(src)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    (sdist,) = dist.glob("evorew-*.tar.gz")
    with tarfile.open(sdist) as tar:
        top = sdist.name.removesuffix(".tar.gz")
        names = set(tar.getnames())
        for asset in _shipped():
            name = asset.relative_to(ROOT).as_posix()
            assert f"{top}/{name}" in names, f"{sdist.name} lacks {name}"
        assert f"{top}/evorew/configs/demo.toml" in names
        assert f"{top}/assets/sub/probe.txt" in names
    (wheel,) = dist.glob("evorew-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        for asset in _shipped():
            inside = f"evorew/{asset.relative_to(ROOT).as_posix()}"
            assert inside in names, f"{wheel.name} lacks {inside}"
            assert z.read(inside) == asset.read_bytes(), f"{inside} differs from {asset}"
        assert z.read("evorew/assets/sub/probe.txt") == b"probe"
        for config in (ROOT / "evorew" / "configs").glob("*.toml"):
            assert f"evorew/configs/{config.name}" in names
        for module in (ROOT / "evorew").rglob("*.py"):
            assert module.relative_to(ROOT).as_posix() in names
        # the installed layout of a pure-Python wheel is its content; unpack it inside some other
        # git checkout (as a venv inside a repository is) to check it claims no commit
        site = tmp_path / "repo" / "site"
        z.extractall(site)
    git = ["git", "-C", str(tmp_path / "repo")]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run(
        [*git, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty"]
        + ["-m", "other"],
        check=True,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import json, evorew\n"
        "from evorew import resources, versions\n"
        "from evorew.behaviour.reference import SHIPPED_POLICY, load_shipped\n"
        "from evorew.pour.config import TaskConfig\n"
        "print(json.dumps({'package': evorew.__file__,"
        " 'assets': str(resources.assets_dir()),"
        " 'init_from': str(resources.resolve('assets/baseline_pour.npz')),"
        " 'profile': str(resources.profile('demo')),"
        " 'probe': str(resources.resolve('assets/sub/probe.txt')),"
        " 'policy': str(SHIPPED_POLICY),"
        " 'reference': load_shipped(SHIPPED_POLICY, TaskConfig())[1],"
        " 'commit': versions.source_commit()}))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=elsewhere,
        env={"PYTHONPATH": str(site), "PATH": os.environ["PATH"]},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    pkg = site / "evorew"
    assert found["package"] == str(pkg / "__init__.py")
    assert found["assets"] == str(pkg / "assets")
    assert found["init_from"] == found["policy"] == str(pkg / "assets" / "baseline_pour.npz")
    assert found["profile"] == str(pkg / "configs" / "demo.toml")
    assert found["probe"] == str(pkg / "assets" / "sub" / "probe.txt")
    assert found["commit"] == ""
    # the speed reference (the JSON next to the policy) loads from the package as it does here
    assert found["reference"] == load_shipped(SHIPPED_POLICY, TaskConfig())[1]
