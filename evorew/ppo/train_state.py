"""A training run's state between two updates, so that a killed run goes on where it stopped.

``train_population(..., state_file=PATH)`` writes it (atomically, :func:`evorew.io.save_npz`)
after every update at which every simulation has just started a new episode, and after the last
update. Fixed-length episodes and fixed-length rollouts meet every ``lcm(episode, rollout)``
steps: on the pour (250-step episodes, 128-step rollouts) every 125 updates, about 10 minutes of
a chunk of five on two cores. A run started again with the same ``state_file`` loads it and goes
on from the next update.

What the file holds: the population's learner state (parameters, Adam moments, observation,
critic and reward normalisers, PRNG keys), the exploration noise state, the episode sums in
progress (zero at such an update), the kept-best policies, the metrics rows so far, the
observations and each simulation's episode count. The env itself is not saved: it is rebuilt
and every simulation restarted at its episode count (``env.restart``; an episode is drawn from
its simulation's seed and count alone, so this is the state the automatic reset left), and the
observations that gives are checked against the saved ones bit for bit. A resumed run therefore
ends with the same policies and metrics as one that was never stopped
(``tests/ppo/test_train_state.py``).

The file is a cache of work, not a result: one that is missing, truncated, written for another
run (its fingerprint: config, weights, seeds, parents, env sizes and task differ) or whose env
no longer restarts to the saved observations is set aside with a warning and the run trains
from its first update, as it would have without it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from evorew.io import check_header, load_npz, save_npz

FORMAT_KIND = "evorew.ppo.TrainState"
FORMAT_VERSION = 1


class TrainStateError(ValueError):
    """A training-state file cannot be used (corrupt, foreign, or of another run)."""


class TrainStateWarning(UserWarning):
    """A training-state file was set aside: the run trains from its first update."""


@dataclasses.dataclass(frozen=True, eq=False)
class TrainState:
    """A population's training after update ``update`` (0-based).

    Attributes:
      update: the last finished update.
      updates: the run's number of updates.
      states: the stacked learner state (``MemberState`` pytree, numpy leaves).
      explore: the stacked exploration noise state (numpy leaves).
      tracker_sums: [3, N] the running episodes' sums (``EpisodeTracker.sums``).
      keeper: ``_Keeper`` fields: recent, best, update, and states (one numpy pytree or None
        per member).
      rows: the metrics rows of updates ``0 .. update``.
      wall_s: training seconds up to here, over every invocation.
      obs: [N, obs_dim] the observations the next rollout starts from (None after the last
        update).
      episode_count: [N] the simulations' episode counts there (None after the last update).
    """

    update: int
    updates: int
    states: Any
    explore: Any
    tracker_sums: np.ndarray
    keeper: dict
    rows: list[dict]
    wall_s: float
    obs: np.ndarray | None = None
    episode_count: np.ndarray | None = None


def fingerprint(
    config: Any,
    weights: np.ndarray,
    seeds: Sequence[int],
    init: Sequence[Any] | None,
    sizes: tuple[int, ...],
    task: Any = None,
) -> str:
    """A digest of everything that makes a population's training what it is: the PPO config,
    the members' weights, seeds and parents (their parameters), the env's sizes (N, obs, act,
    critic) and its task config (its repr)."""
    parents = []
    for ck in init or ():
        if ck is None:
            parents.append(None)
            continue
        h = hashlib.sha256()
        for leaf in jax.tree.leaves(ck.params):
            h.update(np.ascontiguousarray(leaf).tobytes())
        parents.append(h.hexdigest())
    blob = json.dumps(
        {
            "config": repr(config),
            "weights": np.asarray(weights, np.float64).tolist(),
            "seeds": [int(s) for s in seeds],
            "init": parents,
            "sizes": [int(s) for s in sizes],
            "task": repr(task),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def save(path: str | Path, fp: str, ts: TrainState) -> Path:
    """Write ``ts`` to ``path`` atomically, under fingerprint ``fp``."""
    arrays = _leaves("states", ts.states) | _leaves("explore", ts.explore)
    arrays["tracker_sums"] = np.asarray(ts.tracker_sums)
    kept = []
    for i, s in enumerate(ts.keeper["states"]):
        kept.append(s is not None)
        if s is not None:
            arrays |= _leaves(f"keeper/{i}", s)
    if ts.obs is not None:
        arrays["obs"] = np.asarray(ts.obs)
        arrays["episode_count"] = np.asarray(ts.episode_count, np.int64)
    header = {
        "kind": FORMAT_KIND,
        "version": FORMAT_VERSION,
        "fingerprint": fp,
        "update": int(ts.update),
        "updates": int(ts.updates),
        "wall_s": float(ts.wall_s),
        "rows": ts.rows,
        "keeper": {
            "recent": ts.keeper["recent"],
            "best": ts.keeper["best"],
            "update": ts.keeper["update"],
            "kept": kept,
        },
    }
    return save_npz(path, header, arrays)


def load(path: str | Path, fp: str, like_states: Any, like_explore: Any) -> TrainState:
    """The state saved at ``path``, its pytrees rebuilt on the structure of ``like_states`` and
    ``like_explore`` (a fresh run's). Raises :class:`TrainStateError` naming the file when it
    is corrupt, foreign, of another version, of another run (fingerprint) or does not fit."""
    path = Path(path)
    remedy = "delete it; the run then trains from its first update"
    header, arrays = load_npz(path, TrainStateError, "training state", remedy)
    check_header(header, FORMAT_KIND, FORMAT_VERSION, path, TrainStateError, remedy)
    if header.get("fingerprint") != fp:
        raise TrainStateError(
            f"{path} was written by another training run (its config, weights, seeds, parents "
            f"or task differ); {remedy}"
        )
    try:
        member = jax.tree.map(lambda x: x[0], like_states)
        k = header["keeper"]
        keeper = {
            "recent": [[float(r) for r in q] for q in k["recent"]],
            "best": [float(b) for b in k["best"]],
            "update": [int(u) for u in k["update"]],
            "states": [
                _tree(arrays, f"keeper/{i}", member) if kept else None
                for i, kept in enumerate(k["kept"])
            ],
        }
        return TrainState(
            update=int(header["update"]),
            updates=int(header["updates"]),
            states=_tree(arrays, "states", like_states),
            explore=_tree(arrays, "explore", like_explore),
            tracker_sums=arrays["tracker_sums"],
            keeper=keeper,
            rows=list(header["rows"]),
            wall_s=float(header["wall_s"]),
            obs=arrays.get("obs"),
            episode_count=arrays.get("episode_count"),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise TrainStateError(f"{path} does not fit this run ({e}); {remedy}") from e


def peek(path: str | Path) -> dict | None:
    """``{"update", "updates", "wall_s"}`` of the state saved at ``path``, or None if it is not
    a readable training state (for ``evorew status``)."""
    try:
        header, _ = load_npz(Path(path), TrainStateError, "training state", "")
        check_header(header, FORMAT_KIND, FORMAT_VERSION, path, TrainStateError, "")
    except TrainStateError:
        return None
    return {k: header.get(k) for k in ("update", "updates", "wall_s")}


def set_aside(path: str | Path, why: str) -> None:
    """Warn that ``path`` cannot be used (``why``) and rename it ``<name>.unusable``, so that the
    next save does not hide what went wrong."""
    path = Path(path)
    warnings.warn(f"{why}; training from the first update", TrainStateWarning, stacklevel=3)
    if path.exists():
        path.replace(path.with_name(path.name + ".unusable"))


def _leaves(prefix: str, tree: Any) -> dict[str, np.ndarray]:
    return {f"{prefix}/{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(tree))}


def _tree(arrays: dict, prefix: str, like: Any) -> Any:
    """The pytree of ``like``'s structure from ``arrays[prefix/i]``; each leaf must have the
    shape and dtype of ``like``'s."""
    leaves, treedef = jax.tree.flatten(like)
    out = []
    for i, ref in enumerate(leaves):
        x = arrays[f"{prefix}/{i}"]
        ref = np.asarray(ref)
        if x.shape != ref.shape or x.dtype != ref.dtype:
            raise ValueError(
                f"{prefix}/{i} is {x.dtype} {x.shape}, the run's is {ref.dtype} {ref.shape}"
            )
        out.append(x)
    if f"{prefix}/{len(leaves)}" in arrays:
        raise ValueError(f"{prefix} has more leaves than the run's {len(leaves)}")
    return jax.tree.unflatten(treedef, out)
