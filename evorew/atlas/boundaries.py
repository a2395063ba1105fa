"""Label boundaries on the atlas's lattice: where neighbouring lattice points differ.

Two lattice points are neighbours when their indices differ by one along one axis (w_t or w_e).
Each neighbouring pair with two different labels gives one boundary point, half way between
their weights; ``evorew explore --from-atlas RUN`` starts the open-ended search there, rarest
skills first (:func:`search_order`).
"""

from __future__ import annotations

import dataclasses
import os

import pandas as pd


@dataclasses.dataclass(frozen=True)
class Boundary:
    """A boundary between two neighbouring lattice points (``a`` and ``b``: their ids and
    labels), at the midpoint ``(w_t, w_e)`` of their weights."""

    w_t: float
    w_e: float
    a: str
    b: str
    label_a: str
    label_b: str


def lattice_rows(candidates: pd.DataFrame) -> pd.DataFrame:
    """The lattice points of an atlas run's table (source atlas, lattice indices >= 0)."""
    t = candidates
    if "source" in t:
        t = t[t["source"] == "atlas"]
    return t[(t["grid_i"] >= 0) & (t["grid_j"] >= 0)]


def find_boundaries(candidates: pd.DataFrame) -> list[Boundary]:
    """Every boundary of the labelled lattice points of ``candidates`` (done, with a label), in
    lattice order (w_t index, then w_e index; the w_e neighbour before the w_t one)."""
    t = lattice_rows(candidates)
    t = t[(t["status"] == "done") & (t["label"].astype(str) != "")]
    at = {(int(r.grid_i), int(r.grid_j)): r for r in t.itertuples()}
    out = []
    for (i, j), r in sorted(at.items()):
        for nb in ((i, j + 1), (i + 1, j)):
            q = at.get(nb)
            if q is None or q.label == r.label:
                continue
            out.append(
                Boundary(
                    (float(r.w_t) + float(q.w_t)) / 2,
                    (float(r.w_e) + float(q.w_e)) / 2,
                    str(r.candidate),
                    str(q.candidate),
                    str(r.label),
                    str(q.label),
                )
            )
    return out


def search_order(found: list[Boundary], labels: pd.Series) -> list[Boundary]:
    """``found`` in the order the search takes them: one boundary of each pair of labels in
    turn (round robin), the pairs ordered by how rare their two labels are on the lattice
    (``labels``: one per point; the pair with the smallest summed count first, then the first
    in lattice order), each pair's boundaries in lattice order.

    A small population takes only the first few starts. In lattice order they would all lie
    on the first edge of the map, often between the same two labels (a base and a fast pour
    along one row); in this order it starts once at each kind of edge, where a rare skill
    borders another first, which is where a new skill is likeliest."""
    count = labels.astype(str).value_counts()
    groups: dict[tuple[str, str], list[Boundary]] = {}
    for b in found:
        groups.setdefault(tuple(sorted((b.label_a, b.label_b))), []).append(b)
    keys = sorted(groups, key=lambda k: count.get(k[0], 0) + count.get(k[1], 0))  # stable
    out = []
    for i in range(max((len(g) for g in groups.values()), default=0)):
        out += [groups[k][i] for k in keys if i < len(groups[k])]
    return out


def start_weights(run: str | os.PathLike) -> tuple[tuple[float, float], ...]:
    """(w_t, w_e) of every boundary of the labelled atlas run at ``run`` (for
    ``SearchConfig.start_weights``), in :func:`search_order`; a clear error when it is no
    atlas run, is not labelled, or shows one label everywhere."""
    from evorew.search.store import RunStore

    store = RunStore.open(run)
    if store.meta.get("mode") != "atlas":
        raise ValueError(
            f"{run} is a {store.meta.get('mode')!r} run; --from-atlas needs an atlas run"
        )
    t = lattice_rows(store.candidates())
    if not (t["label"].astype(str) != "").any():
        raise ValueError(f"the atlas run {run} is not labelled yet: `evorew label {run}` first")
    found = find_boundaries(store.candidates())
    if not found:
        raise ValueError(
            f"the atlas run {run} shows one label on its whole lattice: no boundary to start "
            "the search at (explore without --from-atlas)"
        )
    done = t[(t["status"] == "done") & (t["label"].astype(str) != "")]
    return tuple((b.w_t, b.w_e) for b in search_order(found, done["label"]))
