"""The atlas's settings and how an atlas config loads.

An atlas config is an ordinary search config file (:class:`evorew.search.config.SearchConfig`
keys: baseline, sigma_t, sigma_e, grid_z, bound_rule, min_w_t, eval_episodes, eval_seed,
[task], [ppo]) with an extra ``[atlas]`` section (:class:`AtlasSettings`). So the grid's own
profile trains an atlas over the grid's box: ``evorew atlas --config
paper_repro/profiles/quick.toml``. The search part is saved as run.json's ``config`` (so every
reader of a run understands it) and the atlas part as run.json's ``atlas``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from evorew.config import ConfigError, apply_overrides, from_dict, read_file
from evorew.search.config import SearchConfig

SAMPLINGS = ("gaussian", "box")
RETURN_SCALES = ("bins", "none")


@dataclasses.dataclass(frozen=True)
class AtlasSettings:
    """How the atlas samples weights, scales returns, checkpoints and is mapped."""

    sampling: str = "gaussian"
    """Per-episode weights: ``gaussian`` (the paper's mutation of the baseline, sigma_t and
    sigma_e, with the bound rule) or ``box`` (uniform over the grid's box)."""
    lattice: int = 11
    """Lattice points per weight axis over the grid's box (>= 2; 11 gives 11 x 11 points, a
    step of 0.4 sigma for the default z-scores, so the grid's z = +-1 fall between lattice
    points; 9 would hold all 25, and ``benchmarks/atlas_vs_grid.py`` adds those 25 exactly)."""
    return_scale: str = "bins"
    """``bins``: divide each episode's reward by the spread (std) of recent returns in its
    weight bin; ``none``: raw rewards (the learner's own scaler only)."""
    scale_bins: int = 5
    """Bins per normalised weight axis of the return scale (>= 1)."""
    scale_min_episodes: int = 8
    """Episodes a bin needs before its own spread is used (the pooled spread before)."""
    scale_memory: int = 400
    """Episodes a bin's running statistics remember (exponential forgetting, >= 1)."""
    scale_floor: float = 0.1
    """The return scale never divides by less than this (> 0)."""
    checkpoint_every: int = 10
    """Updates per segment; the learner is checkpointed after each (>= 1)."""
    seed: int = 0
    """Seed of the training: network init, noise, simulations and weight draws."""

    def __post_init__(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ValueError(f"AtlasSettings: {msg}")

        need(
            self.sampling in SAMPLINGS,
            f"sampling must be one of {SAMPLINGS}, got {self.sampling!r}",
        )
        need(
            self.return_scale in RETURN_SCALES,
            f"return_scale must be one of {RETURN_SCALES}, got {self.return_scale!r}",
        )
        need(self.lattice >= 2, f"lattice must be >= 2 points per axis, got {self.lattice}")
        need(self.scale_bins >= 1, f"scale_bins must be >= 1, got {self.scale_bins}")
        need(self.scale_min_episodes >= 1, "scale_min_episodes must be >= 1")
        need(self.scale_memory >= 1, "scale_memory must be >= 1")
        need(self.scale_floor > 0, f"scale_floor must be > 0, got {self.scale_floor}")
        need(self.checkpoint_every >= 1, "checkpoint_every must be >= 1 update")


@dataclasses.dataclass(frozen=True)
class AtlasConfig:
    """An atlas experiment: the search settings it shares with the grid, and its own."""

    search: SearchConfig
    atlas: AtlasSettings

    def __post_init__(self) -> None:
        if self.search.backend != "ppo":
            raise ValueError(
                f"the atlas trains with the real PPO backend; backend = {self.search.backend!r}"
                " is not supported (remove the backend key)"
            )
        if self.search.ppo.privileged_critic:
            raise ValueError(
                "the atlas's critic sees the observation and the weights only; "
                "ppo.privileged_critic = true is not supported by `evorew atlas` (remove it)"
            )


def split(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(search part, atlas part) of a nested config dict."""
    data = dict(data)
    atlas = data.pop("atlas", {})
    if not isinstance(atlas, dict):
        raise ConfigError(f"section 'atlas' must be a table, got {atlas!r}")
    return data, atlas


def from_parts(search: dict[str, Any], atlas: dict[str, Any]) -> AtlasConfig:
    """The config of plain dicts (run.json's ``config`` and ``atlas``).

    The grid's learner (``POUR_BASELINE``) has an asymmetric critic; the atlas's critic is
    conditioned on the weights instead and sees the observation only, so an atlas config that
    does not set ``ppo.privileged_critic`` gets ``false``."""
    ppo = search.get("ppo", {})
    if isinstance(ppo, Mapping) and "privileged_critic" not in ppo:
        search = {**search, "ppo": {**ppo, "privileged_critic": False}}
    s = from_dict(SearchConfig, search)
    a = from_dict(AtlasSettings, atlas, "atlas.")
    try:
        return AtlasConfig(s, a)
    except ValueError as e:
        raise ConfigError(str(e)) from e


def load_atlas_config(path: str | Path | None, overrides: Iterable[str] = ()) -> AtlasConfig:
    """Defaults, updated by the file at ``path`` (if any), then by ``overrides`` (``ppo.lr=..``,
    ``atlas.lattice=5``); :class:`~evorew.config.ConfigError` names a bad key or value."""
    data = read_file(path) if path is not None else {}
    return from_parts(*split(apply_overrides(data, overrides)))
