"""Where evorew's shipped files are: the baseline policy, its speed reference, the config profiles.

Found through the package (``importlib.resources``), never through the working directory:

* **assets** (``baseline_pour.npz``, ``baseline_pour.json``, ...): an installed wheel or sdist
  carries the repository's top-level ``assets/`` as ``evorew/assets/`` (setup.py maps it); a
  source checkout (an editable install) has them at ``assets/`` next to the ``evorew`` package;
* **config profiles** (``evorew/configs/<name>.toml``): inside the package in both.

Configs and docs name a shipped asset as ``assets/<name>``; :func:`resolve` turns such a name
into the shipped file unless a file of that name exists where the user runs (an explicit path
wins, as any relative path is relative to the working directory first).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

#: How configs and docs name the folder of shipped assets (``assets/<name>``).
ASSETS = "assets"


def _package_dir() -> Path:
    """The ``evorew`` package's folder (an installed package is a plain folder, not a zip)."""
    return Path(str(resources.files("evorew")))


def assets_dir() -> Path:
    """The folder of shipped assets: ``evorew/assets/`` of an installed package, else the source
    checkout's ``assets/`` (the folder above the package holds ``pyproject.toml``). The packaged
    place when neither exists, so that errors name where an installed evorew looks."""
    packaged = _package_dir() / ASSETS
    if packaged.is_dir():
        return packaged
    root = _package_dir().parent
    if (root / "pyproject.toml").is_file() and (root / ASSETS).is_dir():
        return root / ASSETS
    return packaged


def asset(name: str) -> Path:
    """Path of the shipped asset ``name`` (e.g. ``baseline_pour.npz``, or ``sub/file`` in a
    subfolder); it may not exist (see :func:`resolve` for a checked lookup)."""
    return assets_dir() / name


def shipped_assets() -> list[str]:
    """Names of the shipped assets present (``sub/file`` for those in subfolders)."""
    d = assets_dir()
    return sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file())


def resolve(path: str | os.PathLike, what: str = "file", kind: str = "an existing file") -> Path:
    """The absolute path of the file ``path`` names: the user's file, else the shipped asset.

    ``path`` as given (``~`` expanded, relative to the working directory) wins when it is a
    file. Otherwise a relative ``assets/<name>`` is looked up among the shipped assets
    (:func:`asset`). FileNotFoundError when neither exists, naming ``what`` (the setting),
    every place looked and what to give instead (``kind``: the file expected).
    """
    given = Path(path).expanduser()
    if given.is_file():
        return given.resolve()
    looked = [str(given.resolve())]
    parts = given.parts
    if not given.is_absolute() and len(parts) >= 2 and parts[0] == ASSETS:
        name = "/".join(parts[1:])
        shipped = asset(name)
        if shipped.is_file():
            return shipped
        looked.append(str(shipped))
        hint = (
            f"evorew ships {shipped_assets()} in {assets_dir()} (reinstall evorew if "
            f"{name} should be among them), or give the path of {kind}"
        )
    else:
        hint = f"give the path of {kind} (or assets/<name>: one of {shipped_assets()} it ships)"
    raise FileNotFoundError(f"{what}: no file at {' or '.join(looked)}; {hint}")


def profile(name: str) -> Path:
    """The embedded config profile ``evorew/configs/<name>.toml``; FileNotFoundError listing
    the profiles there when there is none of that name."""
    path = _package_dir() / "configs" / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise FileNotFoundError(
            f"no embedded profile {name!r} in {path.parent}; choose from {known}, "
            "or pass a config file to `evorew grid --config FILE`"
        )
    return path
