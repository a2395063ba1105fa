"""Planning of search candidates and behaviour bookkeeping (pure given the table + features).

Grid ids are ``grid_t{i}_e{j}_s{k}`` (w_t index i, w_e index j, seed index k) in seed-major
order, so the first chunk covers the whole grid once. Explore ids are ``gen{g:03d}_{c:03d}``;
generation g is planned from the finished candidates of generations < g with the generator
``default_rng([seed, g])`` and training seeds ``SeedSequence([seed, g, c])``.

Explore generation 0 is the baseline plus ``population - 1`` random mutations of it, trained
from scratch (with ``config.start_weights``: the baseline, those weights, then mutations of
them). In generation g >= 1 each child mutates a parent chosen by ``config.selection``
and, with probability ``inherit_prob``, fine-tunes the parent's checkpoint (``init`` column =
parent id) for ``finetune_fraction`` of the training budget; otherwise it trains from scratch.
Failed candidates are never parents; with no finished candidate at all, the baseline is.

The planner marks the candidates of the baseline configuration (``baseline`` column): the
grid's centre (z = 0 for both mutated weights, every seed) and explore's generation-0 baseline
(``gen000_000``). Their pours are the speed reference of the labels.

Behaviour features of a candidate are the episode means of the numeric columns of its
``features.parquet``. Novelty: in a grid, the k-NN novelty of every done candidate among all
done ones; in explore, each done candidate of generation g against the archive of generations
< g, at the end of generation g (``novelty``, ``archived`` columns).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from evorew.reward import RewardWeights
from evorew.search import novelty as nov
from evorew.search.config import SearchConfig
from evorew.search.mutation import mutate
from evorew.search.store import RunStore
from evorew.search.table import make_rows

#: Statuses a run does not train again (``evorew resume --retry-failed`` sets ``failed`` back to
#: ``pending``: :func:`reset_failed`).
FINISHED = ("done", "failed")
#: Columns a candidate's training, evaluation and labelling fill in (the rest is its plan).
RESULT_COLUMNS = (
    "reason",
    "train_env_steps",
    "train_seconds",
    "eval_seconds",
    "final_return",
    "poured_mean",
    "spilled_mean",
    "time_to_target_mean",
    "eval_return_mean",
    "sampled_poured_mean",
    "sampled_return_mean",
    "novelty",
    "archived",
    "label",
    "label_class",
    "label_agreement",
    "label_explanation",
)
_ID_COLS = ("episode", "seed", "candidate", "source")


# -- planning ----------------------------------------------------------------------------------
def plan_grid(config: SearchConfig) -> tuple[list[dict], list[dict], dict]:
    """Rows of the grid, the bound-rule adjustments, and the grid values (for run.json)."""
    grid = config.grid()
    rows = [
        {
            "candidate": f"grid_t{i}_e{j}_s{k}",
            **w.to_dict(),
            "seed": seed,
            "generation": 0,
            "grid_i": i,
            "grid_j": j,
            "baseline": _grid_centre(config, i, j),
            "status": "pending",
        }
        for k, seed in enumerate(config.seeds)
        for i, j, w in grid.cells
    ]
    return rows, [a.to_dict() for a in grid.adjustments], {"w_t": grid.w_t, "w_e": grid.w_e}


def _grid_centre(config: SearchConfig, i: int, j: int) -> bool:
    """Whether grid cell (i, j) is the baseline configuration (z = 0 for w_t and w_e)."""
    return 0 <= i and 0 <= j and config.grid_z[i] == 0.0 and config.grid_z[j] == 0.0


def _explore_id(g: int, c: int) -> str:
    return f"gen{g:03d}_{c:03d}"


def _explore_baseline(g: int, c: int) -> bool:
    """Whether explore's candidate c of generation g is the baseline (the first of gen 0)."""
    return g == 0 and c == 0


def baseline_mask(config: SearchConfig, mode: str, table: pd.DataFrame) -> np.ndarray:
    """[N] bool: the rows of ``table`` the planner marks ``baseline`` (see the module
    docstring), from their grid indices or ids; for tables written before the column existed."""
    if mode == "grid":
        n = len(config.grid_z)
        return np.array(
            [
                0 <= i < n and 0 <= j < n and _grid_centre(config, i, j)
                for i, j in zip(table["grid_i"], table["grid_j"], strict=True)
            ],
            dtype=bool,
        )
    return (table["candidate"].astype(str) == _explore_id(0, 0)).to_numpy()


def _seed(config: SearchConfig, g: int, c: int) -> int:
    return int(np.random.SeedSequence([config.seed, g, c]).generate_state(1)[0] >> 1)


def plan_generation(
    config: SearchConfig, g: int, table: pd.DataFrame, feats: dict[str, np.ndarray]
) -> tuple[list[dict], list[dict]]:
    """Rows and adjustments of explore generation ``g`` from the finished rows of ``table``
    with generation < g (``feats``: candidate id -> feature vector of each done one)."""
    rng = np.random.default_rng([config.seed, g])
    base = config.baseline
    kw = dict(rule=config.bound_rule, min_w_t=config.min_w_t, t_scale=config.t_scale)
    rows, adjustments = [], []
    done = table[(table["status"] == "done") & (table["generation"] < g)]
    if g > 0 and len(done):
        f = _feature_matrix([feats[c] for c in done["candidate"]])
        score = nov.task_score(done["poured_mean"], done["spilled_mean"])
        picks = nov.select_parents(
            config.selection, config.population, rng, f, score, config.novelty_k
        )
    for c in range(config.population):
        cid = _explore_id(g, c)
        parent, init, pw = "", "", base
        if g > 0 and len(done):
            prow = done.iloc[int(picks[c])]
            parent = str(prow["candidate"])
            pw = RewardWeights.from_row(prow)
        starts = config.start_weights
        if g == 0 and c == 0:
            w = base
        elif g == 0 and starts:  # explore --from-atlas: the atlas's label boundaries
            w_t, w_e = starts[(c - 1) % len(starts)]
            w = RewardWeights(base.w_a, w_t, w_e)
            if c - 1 >= len(starts):
                w, adj = mutate(w, config.sigma_t, config.sigma_e, rng, where=cid, **kw)
                adjustments += [a.to_dict() for a in adj]
        else:
            w, adj = mutate(pw, config.sigma_t, config.sigma_e, rng, where=cid, **kw)
            adjustments += [a.to_dict() for a in adj]
        if parent and rng.random() < config.inherit_prob:
            init = parent
        rows.append(
            {
                "candidate": cid,
                **w.to_dict(),
                "seed": _seed(config, g, c),
                "parent": parent,
                "generation": g,
                "grid_i": -1,
                "grid_j": -1,
                "init": init,
                "baseline": _explore_baseline(g, c),
                "status": "pending",
            }
        )
    return rows, adjustments


def reset_failed(store: RunStore) -> list[str]:
    """Set every failed candidate back to pending, as planned: its files are removed and its
    :data:`RESULT_COLUMNS` reset, so that the run trains it again with its own weights and
    seed. Returns the ids, in planning order."""
    t = store.candidates()
    ids = [str(c) for c in t.loc[t["status"] == "failed", "candidate"]]
    if not ids:
        return []
    fresh = make_rows([{"candidate": ""}]).iloc[0]
    for cid in ids:
        store.clear_candidate(cid)
    changes = {cid: {"status": "pending", **{c: fresh[c] for c in RESULT_COLUMNS}} for cid in ids}
    store.update_many(changes, save_rows=True)
    return ids


def _feature_matrix(vectors: list[np.ndarray]) -> np.ndarray:
    return np.vstack(vectors) if vectors else np.zeros((0, 1))


def feature_vector(df: pd.DataFrame, columns: list[str]) -> np.ndarray:
    """Episode-mean of the numeric feature columns ``columns`` (missing ones NaN)."""
    out = np.full(len(columns), np.nan)
    for i, c in enumerate(columns):
        if c in df:
            v = pd.to_numeric(df[c], errors="coerce").to_numpy(float)
            if np.isfinite(v).any():  # an all-NaN feature (e.g. never reached) stays NaN
                out[i] = np.nanmean(v)
    return out


class Features:
    """Cached per-candidate feature vectors over a fixed column list (from the first file)."""

    def __init__(self, store: RunStore) -> None:
        self.store, self.columns, self.cache = store, None, {}

    def __getitem__(self, cid: str) -> np.ndarray:
        if cid not in self.cache:
            df = self.store.load_features(cid)
            if self.columns is None:
                self.columns = sorted(
                    c
                    for c in df.columns
                    if c not in _ID_COLS
                    and (pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]))
                )
            self.cache[cid] = feature_vector(
                df.astype({c: float for c in df.columns if pd.api.types.is_bool_dtype(df[c])}),
                self.columns,
            )
        return self.cache[cid]


def update_novelty(store: RunStore, feats: Features, upto: int | None) -> None:
    """Novelty and archive flags of done candidates (explore: of generation ``upto``, against
    the archive of earlier generations; grid: of all, ``upto=None``)."""
    t = store.candidates()
    done = t[t["status"] == "done"]
    if upto is not None:
        done = done[done["generation"] <= upto]
    if not len(done):
        return
    ref = _feature_matrix([feats[c] for c in done["candidate"]])
    if upto is None:
        z = nov.standardise(ref)
        k = int(store.meta["config"].get("novelty_k", 5))
        score = nov.knn_novelty(z, z, k, exclude_self=True)
        _, _, added = nov.build_archive(
            list(done["candidate"]),
            ref,
            list(done["label"]),
            float(store.meta["config"]["archive_threshold"]),
            k,
        )
        store.update_many(
            {
                c: {"novelty": float(s), "archived": bool(a)}
                for c, s, a in zip(done["candidate"], score, added, strict=True)
            }
        )
        return
    cfg = store.meta["config"]
    earlier = done[(done["generation"] < upto) & done["archived"]]
    archive = nov.Archive(
        tuple(earlier["candidate"]),
        _feature_matrix([feats[c] for c in earlier["candidate"]]),
        tuple(earlier["label"]),
    )
    changes = {}
    for _, row in done[done["generation"] == upto].iterrows():
        cid = row["candidate"]
        archive, n, added = nov.archive_add(
            archive,
            cid,
            feats[cid],
            row["label"],
            float(cfg["archive_threshold"]),
            int(cfg["novelty_k"]),
            ref,
        )
        changes[cid] = {"novelty": n, "archived": added}
    store.update_many(changes)
