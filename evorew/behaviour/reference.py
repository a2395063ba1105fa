"""Which pour is "base": the speed reference of a run, and the shipped baseline's measurement.

:func:`choose_reference` tries, in order:

1. **the baseline configuration's own pours**: the episodes of the feature table's
   ``baseline_config`` column (``evorew label`` sets it for the candidates trained under the
   run's configured baseline weights: the grid's centre, explore's generation-0 baseline), when
   at least half of them achieve the original task; the median of their times to target;
2. **the shipped baseline policy** (``assets/baseline_pour.npz``): its time to target, measured
   once by :func:`measure_shipped` and stored next to it as ``baseline_pour.json``. Labelling
   never simulates (the record is the single source of data), so the measurement is stored; it
   is used only while the policy file still has the checksum it was measured from and the run's
   task is the one it was measured on (``task`` given and equal on :data:`TASK_KEYS`);
3. **the run's median**: the median time to target of the run's original-task pours.

Every choice says where it came from (:class:`~evorew.behaviour.speed.SpeedReference`) and what
was skipped and why, so a report can say which reference named its pours.

    python -m evorew.behaviour.reference [assets/baseline_pour.npz]   # (re)measure the JSON
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from evorew import resources
from evorew.behaviour.speed import SpeedReference
from evorew.io import atomic_write_bytes, check_header

#: The shipped baseline policy (a PPO checkpoint) and its stored time to target next to it,
#: found through the package (installed or a checkout: :func:`evorew.resources.asset`).
SHIPPED_POLICY = resources.asset("baseline_pour.npz")
REFERENCE_KIND = "evorew.SpeedReference"
REFERENCE_VERSION = 1
_REMEASURE = "re-measure it (python -m evorew.behaviour.reference)"
#: Evaluation of the measurement: the search's default evaluation episodes and seed.
MEASURE_EPISODES, MEASURE_SEED = 10, 12345
#: Task fields that must match for the shipped measurement to apply to a run: what shapes the
#: liquid, the target, the timing and the policy's interface.
TASK_KEYS = (
    "n_particles",
    "particle_radius",
    "liquid_mass",
    "target_fraction",
    "discharge_coefficient",
    "control_hz",
    "physics_dt",
    "episode_seconds",
    "action_mode",
    "init_tilt",
    "container_offset",
)
#: Column of a feature table marking the baseline configuration's episodes.
BASELINE_COLUMN = "baseline_config"


def reference_path(policy: str | Path = SHIPPED_POLICY) -> Path:
    """The JSON that stores ``policy``'s measured time to target (same stem, ``.json``)."""
    return Path(policy).with_suffix(".json")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _task_dict(task) -> dict:
    return dataclasses.asdict(task) if dataclasses.is_dataclass(task) else dict(task)


def _same_task(a: Mapping, b: Mapping) -> list[str]:
    """Fields of :data:`TASK_KEYS` where two task dicts differ, as "key: a vs b"."""
    out = []
    for k in TASK_KEYS:
        va, vb = a.get(k), b.get(k)
        if isinstance(va, (list, tuple)) or isinstance(vb, (list, tuple)):
            same = va is not None and vb is not None and list(va) == list(vb)
        else:
            same = va == vb
        if not same:
            out.append(f"{k}: {va} vs {vb}")
    return out


def load_shipped(
    policy: str | Path = SHIPPED_POLICY, task: Mapping | None = None
) -> tuple[SpeedReference | None, str]:
    """(the shipped baseline's reference or None, why not). None when the JSON is missing or
    foreign, the policy file is missing or changed since the measurement, or ``task`` (a
    TaskConfig or its dict) differs on :data:`TASK_KEYS` (``task`` None: not checked)."""
    policy, path = Path(policy), reference_path(policy)
    if not path.is_file():
        return None, f"no {path.name} (measure it: python -m evorew.behaviour.reference)"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return None, f"{path.name} is unreadable ({e})"
    try:
        check_header(data, REFERENCE_KIND, REFERENCE_VERSION, path.name, ValueError, _REMEASURE)
    except ValueError as e:
        return None, str(e)
    if not policy.is_file():
        return None, f"{policy.name} is missing"
    if data.get("policy_sha256") != _sha256(policy):
        return None, f"{policy.name} changed since {path.name} was measured; re-measure it"
    if task is not None:
        diff = _same_task(_task_dict(task), data.get("task", {}))
        if diff:
            return None, f"measured on another task ({'; '.join(diff)})"
    t = data.get("time_to_target_s")
    if not isinstance(t, (int, float)) or not t > 0:
        return None, f"{path.name} holds no time to target"
    detail = (
        f"{policy.name}, {data['achieved']}/{data['episodes']} episodes achieve the task, "
        f"seed {data['eval_seed']}"
    )
    return SpeedReference(float(t), "shipped baseline policy", detail), ""


def from_baseline_episodes(df: pd.DataFrame) -> tuple[SpeedReference | None, str]:
    """The baseline configuration's reference from a feature table with a ``baseline_config``
    column, or (None, why not)."""
    if BASELINE_COLUMN not in df or not df[BASELINE_COLUMN].astype(bool).any():
        return None, "no episode of the baseline configuration in the run"
    base = df[df[BASELINE_COLUMN].astype(bool)]
    ok = base["original_task"].astype(bool).to_numpy()
    if not ok.sum() * 2 >= len(base) or not ok.any():
        return None, (
            f"the baseline configuration achieves the original task in only {int(ok.sum())}/"
            f"{len(base)} episodes"
        )
    times = base.loc[ok, "time_to_target"].to_numpy(dtype=float)
    cands = sorted(set(base["candidate"].astype(str))) if "candidate" in base else []
    shown = ", ".join(cands) if sum(map(len, cands)) <= 40 else f"{len(cands)} candidates"
    detail = (f"{shown}: " if cands else "") + f"{int(ok.sum())}/{len(base)} episodes"
    return SpeedReference(float(np.median(times)), "baseline configuration", detail), ""


def _baseline_times(df: pd.DataFrame) -> np.ndarray | None:
    """[N] the median time to target of the baseline configuration's original-task pours of
    each row's episode (same ``seed`` and ``episode``; NaN where it has none), or None when the
    table lacks the columns or holds no such pour."""
    need = ("seed", "episode", "time_to_target", BASELINE_COLUMN, "original_task", "still_pouring")
    if not len(df) or any(c not in df for c in need):
        return None
    pour = df["original_task"].astype(bool) & ~df["still_pouring"].astype(bool)
    base = df[pour & df[BASELINE_COLUMN].astype(bool) & np.isfinite(df["time_to_target"])]
    if not len(base):
        return None
    t_base = base.groupby(["seed", "episode"])["time_to_target"].median()
    keys = pd.MultiIndex.from_arrays([df["seed"], df["episode"]])
    return t_base.reindex(keys).to_numpy(dtype=float)


def paired_count(df: pd.DataFrame) -> int:
    """How many pours outside the baseline configuration reached the target on an episode the
    baseline configuration poured too (0: nothing to pair, the speed rule stays unpaired)."""
    t_base = _baseline_times(df)
    if t_base is None:
        return 0
    t = df["time_to_target"].to_numpy(dtype=float)
    other = ~df[BASELINE_COLUMN].astype(bool).to_numpy() & np.isfinite(t)
    return int((other & np.isfinite(t_base)).sum())


def paired_times(df: pd.DataFrame, reference_s: float) -> np.ndarray:
    """[N] each episode's time to target paired with the baseline configuration's pour of the
    same episode (same ``seed`` and ``episode``: the same liquid, amount and container place):
    ``t x reference_s / t_base``, with ``t_base`` the median time of the baseline configuration's
    original-task pours of that episode; the time the pour would take on the baseline's median
    episode. An episode the baseline did not pour to the task gets its candidate's median ratio
    over its paired episodes; one whose candidate has none keeps its own time, and NaN (never
    reached the target) stays NaN. The raw times when the table has no baseline pour, or no
    ``seed`` / ``episode`` column."""
    t = df["time_to_target"].to_numpy(dtype=float) if len(df) else np.zeros(0)
    t_base = _baseline_times(df)
    if t_base is None or not np.isfinite(reference_s):
        return t.copy()
    ratio = t / t_base
    if "candidate" in df:
        own = pd.Series(ratio).groupby(df["candidate"].to_numpy()).transform("median")
        ratio = np.where(np.isfinite(ratio), ratio, own.to_numpy(dtype=float))
    ratio = np.where(np.isfinite(ratio), ratio, t / reference_s)
    return np.where(np.isfinite(t), ratio * reference_s, np.nan)


def choose_reference(
    df: pd.DataFrame,
    task: Mapping | None = None,
    policy: str | Path | None = SHIPPED_POLICY,
) -> tuple[SpeedReference, list[str]]:
    """The speed reference of a feature table (see the module docstring) and the notes on the
    references skipped. ``policy`` None skips the shipped baseline; so does ``task`` None,
    since a measurement on an unknown task cannot be checked."""
    notes = []
    ref, why = from_baseline_episodes(df)
    if ref is not None:
        return ref, notes
    notes.append(f"baseline configuration: {why}")
    if policy is not None and task is not None:
        ref, why = load_shipped(policy, task)
        if ref is not None:
            return ref, notes
        notes.append(f"shipped baseline policy: {why}")
    elif policy is not None:
        notes.append("shipped baseline policy: the run's task is unknown, so it is not compared")
    ok = df["original_task"].astype(bool) & ~df["still_pouring"].astype(bool)
    times = df.loc[ok, "time_to_target"].to_numpy(dtype=float)
    if len(times) == 0:
        return SpeedReference(float("nan"), "run median", "no pour"), notes
    return SpeedReference(float(np.median(times)), "run median", f"{len(times)} pours"), notes


def reference_data(records: list, policy: str | Path, task, seed: int) -> dict:
    """The reference JSON's content for evaluation ``records`` of ``policy`` on ``task``
    (seed ``seed``): the median time to target of the episodes that achieve the original task.
    ValueError when fewer than half of them do (such a policy is no base pour to refer to)."""
    from evorew.behaviour.rubric import checks

    policy = Path(policy)
    rows = [checks(r) for r in records]
    times = [r["time_to_target"] for r in rows if r["achieved"]]
    if not times or 2 * len(times) < len(rows):
        raise ValueError(
            f"{policy} achieves the original task in {len(times)}/{len(rows)} episodes; it is "
            "no base pour to refer to"
        )
    return {
        "kind": REFERENCE_KIND,
        "version": REFERENCE_VERSION,
        "policy": policy.name,
        "policy_sha256": _sha256(policy),
        "time_to_target_s": round(float(np.median(times)), 6),
        "times_to_target_s": [round(float(t), 4) for t in times],
        "episodes": len(rows),
        "achieved": len(times),
        "eval_seed": seed,
        "task": _task_dict(task),
        "measured": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": f"python -m evorew.behaviour.reference {policy}",
    }


def measure_shipped(
    policy: str | Path = SHIPPED_POLICY,
    task=None,
    episodes: int = MEASURE_EPISODES,
    seed: int = MEASURE_SEED,
) -> dict:
    """Evaluate ``policy`` (a PPO checkpoint, deterministic) on ``task`` (default TaskConfig)
    and write its :func:`reference_data` to :func:`reference_path`; returns the data."""
    from evorew.pour.config import TaskConfig
    from evorew.pour.evaluate import evaluate
    from evorew.ppo.checkpoint import Checkpoint

    task = task or TaskConfig()
    records = evaluate(Checkpoint.load(policy).policy(), episodes, seed, task, "policy:baseline")
    data = reference_data(records, policy, task, seed)
    atomic_write_bytes(reference_path(policy), (json.dumps(data, indent=1) + "\n").encode())
    return data


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else SHIPPED_POLICY
    out = measure_shipped(target)
    print(
        f"{reference_path(target)}: time to target {out['time_to_target_s']:.2f} s "
        f"({out['achieved']}/{out['episodes']} episodes achieve the original task)"
    )
