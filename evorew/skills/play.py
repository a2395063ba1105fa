"""Load an exported skill and run it in the task (``evorew play``, ``evorew.skills.load``)."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from evorew.pour.config import TaskConfig
from evorew.pour.episode import EpisodeRecord
from evorew.skills.card import mismatches, read_card, task_of
from evorew.skills.catalog import SkillError


class SkillMismatchWarning(UserWarning):
    """A skill runs although its versions or task differ (``allow_mismatch=True``)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Skill:
    """An exported skill, ready to run.

    Attributes:
      path: the skill folder.
      card: its validated card (see :mod:`evorew.skills.card`).
      policy: ``obs [N, obs_dim] -> actions [N, act_dim]`` in [-1, 1], deterministic.
      task: the task config it runs in (the card's, or the one asked for).
      checkpoint: the :class:`evorew.ppo.checkpoint.Checkpoint`.
    """

    path: Path
    card: dict[str, Any]
    policy: Callable[[np.ndarray], np.ndarray]
    task: TaskConfig
    checkpoint: Any

    @property
    def label(self) -> str:
        return str(self.card["label"])

    def evaluate(self, episodes: int = 1, seed: int = 0) -> list[EpisodeRecord]:
        """Run ``episodes`` episodes of the skill in its task (seeded initial poses)."""
        from evorew.pour.evaluate import evaluate

        return evaluate(self.policy, episodes, seed, self.task, source=f"skill:{self.card['id']}")


def load(
    path: str | os.PathLike, task: TaskConfig | None = None, allow_mismatch: bool = False
) -> Skill:
    """Load the skill folder ``path``: its card and a policy callable.

    Refuses (:class:`SkillError`, listing every difference) a skill whose library versions or
    task definition differ from this evorew's, or a ``task`` other than the card's; with
    ``allow_mismatch`` it loads anyway and warns (:class:`SkillMismatchWarning`). A damaged
    checkpoint (checksum, format) is always refused.
    """
    from evorew.ppo.checkpoint import Checkpoint, CheckpointError

    path = Path(path)
    card = read_card(path)
    problems = mismatches(card, task)
    if problems and not allow_mismatch:
        raise SkillError(
            f"skill {card['id']!r} does not match this setup: {'; '.join(problems)}. "
            "Run it anyway with --allow-mismatch (load(..., allow_mismatch=True)); its "
            "behaviour may differ from the recorded one"
        )
    if problems:
        msg = f"skill {card['id']!r} runs despite: {'; '.join(problems)}"
        warnings.warn(msg, SkillMismatchWarning, stacklevel=2)
    ck_path = path / card["files"]["checkpoint"]
    if not ck_path.is_file():
        raise SkillError(f"skill {card['id']!r} has no checkpoint at {ck_path}; re-export it")
    if hashlib.sha256(ck_path.read_bytes()).hexdigest() != card["files"]["checkpoint_sha256"]:
        raise SkillError(f"{ck_path} does not match its card's checksum; re-export the skill")
    try:
        ck = Checkpoint.load(ck_path, obs_dim=card["obs_dim"], act_dim=card["act_dim"])
    except CheckpointError as e:
        raise SkillError(f"skill {card['id']!r}: {e}") from e
    run_task = task if task is not None else _task_or_default(card, allow_mismatch)
    return Skill(path, card, ck.policy(deterministic=True), run_task, ck)


def _task_or_default(card: dict[str, Any], allow_mismatch: bool) -> TaskConfig:
    try:
        return task_of(card)
    except SkillError:
        if not allow_mismatch:
            raise
        # the task's fields changed: keep those this evorew still has
        fields = {f.name for f in dataclasses.fields(TaskConfig)}
        return TaskConfig(**{k: v for k, v in card["task"].items() if k in fields})


def summary(records: list[EpisodeRecord]) -> dict[str, float]:
    """Means over episodes: poured (scale mass / target), spilled share, time to target (s)."""
    from evorew.search.executors import summarise_records

    s = summarise_records(records)
    return {
        "poured": s["poured_mean"],
        "spilled": s["spilled_mean"],
        "time_to_target_s": s["time_to_target_mean"],
    }
