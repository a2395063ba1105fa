"""The skill card (``card.json``): what a skill is, where it came from and what it needs to run.

::

    {"format": "evorew.skill", "version": 1, "id": "fast-pour--demo--grid_t0_e1_s0",
     "label": "fast pour", "class": "original", "explanation": "...", "agreement": 1.0,
     "weights": {"w_a": .., "w_t": .., "w_e": ..}, "seed": 0,
     "figures": {"time_to_target_s": .., "poured": .., "spilled": .., "final_return": ..},
     "task": {TaskConfig fields}, "obs_dim": 27, "act_dim": 6,
     "versions": {library versions the policy was trained with},
     "provenance": {"run": path, "run_name": .., "run_created": .., "candidate": ..,
                    "commit": source commit of the run, "exported": UTC time,
                    "export_commit": ..},
     "files": {"checkpoint": "checkpoint.npz", "checkpoint_sha256": .., "storyboard": ..,
               "video": .., "recording": ..}}
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from evorew.io import check_header
from evorew.pour.config import TaskConfig
from evorew.reward import WEIGHT_NAMES
from evorew.skills.catalog import SkillError
from evorew.versions import library_versions

FORMAT = "evorew.skill"
VERSION = 1
CARD_FILE = "card.json"
#: Libraries whose versions must match for a skill to behave as it did (physics, learner).
MATCH_VERSIONS = ("evorew", "mujoco", "dm-control", "jax", "jaxlib")
#: Required card fields and their JSON types.
REQUIRED: dict[str, type | tuple[type, ...]] = {
    "format": str,
    "version": int,
    "id": str,
    "label": str,
    "class": str,
    "explanation": str,
    "weights": dict,
    "seed": int,
    "figures": dict,
    "task": dict,
    "obs_dim": int,
    "act_dim": int,
    "versions": dict,
    "provenance": dict,
    "files": dict,
}
PROVENANCE = ("run", "run_name", "candidate", "commit", "exported")
FILES = ("checkpoint", "checkpoint_sha256", "storyboard", "video", "recording")


def validate_card(card: Any, where: str = "card") -> dict[str, Any]:
    """``card`` if it is a complete skill card (:data:`REQUIRED`, provenance, files), else a
    :class:`SkillError` naming every missing or mistyped field."""
    if not isinstance(card, dict):
        raise SkillError(f"{where} is not a JSON object")
    check_header(
        card, FORMAT, VERSION, where, SkillError, "re-export the skill with this evorew", "format"
    )
    bad = [k for k, t in REQUIRED.items() if not isinstance(card.get(k), t)]
    bad += [f"provenance.{k}" for k in PROVENANCE if k not in card.get("provenance", {})]
    bad += [f"files.{k}" for k in FILES if k not in card.get("files", {})]
    bad += [f"weights.{k}" for k in WEIGHT_NAMES if k not in card.get("weights", {})]
    if bad:
        raise SkillError(f"{where} lacks or mistypes {', '.join(bad)}; re-export the skill")
    return card


def read_card(skill_dir: str | os.PathLike) -> dict[str, Any]:
    """The validated card of the skill folder ``skill_dir``."""
    path = Path(skill_dir) / CARD_FILE
    if not Path(skill_dir).is_dir():
        raise SkillError(f"no skill folder at {skill_dir}; pass a folder of a skill library")
    try:
        card = json.loads(path.read_text())
    except FileNotFoundError as e:
        raise SkillError(f"{skill_dir} is not a skill folder ({CARD_FILE} missing)") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SkillError(f"{path} is corrupt ({e}); re-export the skill") from e
    return validate_card(card, str(path))


def task_of(card: dict[str, Any]) -> TaskConfig:
    """The card's task config; :class:`SkillError` if this evorew's task differs in its fields
    (the task code changed since the skill was made)."""
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    saved = set(card["task"])
    if saved != fields:
        extra, missing = sorted(saved - fields), sorted(fields - saved)
        raise SkillError(
            f"skill {card['id']!r} was made with another task definition (fields only in the "
            f"card: {extra or 'none'}; only in this evorew: {missing or 'none'})"
        )
    from evorew.config import ConfigError, from_dict

    try:
        return from_dict(TaskConfig, card["task"], "task.")
    except ConfigError as e:
        raise SkillError(f"skill {card['id']!r} has an invalid task config: {e}") from e


def mismatches(card: dict[str, Any], task: TaskConfig | None = None) -> list[str]:
    """Why ``card``'s policy may not behave as recorded here: library versions that differ
    (:data:`MATCH_VERSIONS`), a task definition that changed, or a requested ``task`` other
    than the card's. Empty when everything matches."""
    now = library_versions()
    out = [
        f"{k}: skill made with {card['versions'].get(k)}, running {now.get(k)}"
        for k in MATCH_VERSIONS
        if k in card["versions"] and card["versions"][k] != now.get(k)
    ]
    try:
        saved = task_of(card)
    except SkillError as e:
        return out + [str(e)]
    if task is not None and task != saved:
        a, b = dataclasses.asdict(saved), dataclasses.asdict(task)
        diff = [f"task.{k}: skill {a[k]!r}, asked {b[k]!r}" for k in a if a[k] != b[k]]
        out += diff
    return out
