"""The filled weight -> skill map of an atlas run, in the report's figure style.

Effort weight (x) against time weight (y) like :func:`evorew.record.figures
.weight_skill_map_figure`; every lattice point fills its cell (half way to its neighbours)
with the colour of its label: a hue of the label's class (original task blues and purples,
other task greens, no policy reds; fast, base and slow pours purple, blue and cyan), lighter
for a label's variants (:func:`label_colours`). The grid's points are overlaid as circles,
filled with their own label's colour when a grid run's labels are given.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from evorew.atlas.boundaries import lattice_rows
from evorew.record.figures import CLASS_NAMES

#: Hues per class, from the report's class colours (tab10: original blue, other green, no policy
#: red) and their neighbours. The original task's pours take a hue by pace, so that fast,
#: base and slow read apart at a glance: fast purple, base blue, slow cyan; its other labels
#: take the hues left. Within a hue, a label's variants (``slow pour, dosed``) are lighter.
_CLASS_HUES = {
    "original": ("tab:blue", "tab:purple", "tab:cyan", "tab:gray"),
    "other": ("tab:green", "tab:olive", "tab:brown", "tab:pink"),
    "none": ("tab:red", "tab:orange"),
}
_PACE_HUES = {"fast": "tab:purple", "base": "tab:blue", "slow": "tab:cyan"}


def _pace(klass: str, family: str) -> str | None:
    """The pace word (fast, base, slow) of an original-task label family, else None."""
    word = (family.split() or [""])[0]
    return word if klass == "original" and word in _PACE_HUES else None


def label_colours(labels: pd.DataFrame) -> dict[str, tuple]:
    """{label: RGBA}: per class, one hue per label family (the label's text before its first
    comma; in the original task its pace: fast, base or slow), from the class's hues
    (:data:`_CLASS_HUES`); the family's first label (sorted: the plain one) in the hue, each
    further variant mixed 30 % more with white. A class with more families than hues reuses
    them, lighter."""
    from matplotlib.colors import to_rgb

    out: dict[str, tuple] = {}
    pairs = labels[["label", "label_class"]].astype(str).drop_duplicates()
    for klass, group in pairs.groupby("label_class"):
        families: dict[str, list[str]] = {}
        for name in sorted(set(group["label"])):
            families.setdefault(name.split(",")[0].strip(), []).append(name)
        paced = {_PACE_HUES[p] for f in families if (p := _pace(klass, f))}
        hues = _CLASS_HUES.get(klass, ("tab:gray",))
        free = [h for h in hues if h not in paced] or list(hues)
        k = 0
        for family, names in families.items():
            if pace := _pace(klass, family):
                hue, lift = _PACE_HUES[pace], 0.0
            else:
                hue, lift = free[k % len(free)], 0.25 * (k // len(free))
                k += 1
            rgb = np.array(to_rgb(hue))
            for v, name in enumerate(names):
                mix = min(0.8, lift + 0.3 * v)
                out[name] = (*(rgb + (1.0 - rgb) * mix), 1.0)
    return out


def _edges(v: np.ndarray) -> np.ndarray:
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _geometric(v: np.ndarray) -> bool:
    """``v`` is a geometric progression that is not an arithmetic one (a log-scale w_t axis,
    ``evorew.atlas.weights.lattice``)."""
    if len(v) < 3 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        return False
    steps = np.diff(np.log(v))
    return bool(
        np.allclose(steps, steps[0], rtol=1e-4) and not np.allclose(np.diff(v), v[1] - v[0])
    )


def atlas_map_figure(
    candidates: pd.DataFrame,
    grid_points: list[tuple[float, float]] | None = None,
    grid: pd.DataFrame | None = None,
    title: str = "atlas: reward weights -> skills",
) -> Figure:
    """The filled map of the labelled lattice rows of ``candidates`` (an atlas run's table).

    ``grid_points``: (w_t, w_e) of the grid's points, drawn as open circles; ``grid``: a grid
    run's table (w_t, w_e, label, label_class), whose points are drawn filled with their labels'
    colours (its labels join the legend)."""
    t = lattice_rows(candidates)
    t = t[t["label"].astype(str) != ""]
    if not len(t):
        raise ValueError("no labelled lattice point: label the atlas run first (evorew label)")
    parts = [t] + ([grid] if grid is not None else [])
    both = pd.concat([x[["label", "label_class"]] for x in parts]).astype(str)
    colours = label_colours(both)
    klass = dict(zip(both["label"], both["label_class"], strict=True))
    order = list(CLASS_NAMES)  # original, other, none; then anything else
    names = sorted(colours, key=lambda n: (order.index(klass[n]) if klass[n] in order else 9, n))
    index = {n: k for k, n in enumerate(names)}
    ni, nj = int(t["grid_i"].max()) + 1, int(t["grid_j"].max()) + 1
    cells = np.full((ni, nj), np.nan)
    wt, we = np.full(ni, np.nan), np.full(nj, np.nan)
    for r in t.itertuples():
        cells[int(r.grid_i), int(r.grid_j)] = index[str(r.label)]
        wt[int(r.grid_i)], we[int(r.grid_j)] = float(r.w_t), float(r.w_e)
    fig = Figure(figsize=(6.4, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    cmap = ListedColormap([colours[n] for n in names])
    log_t = _geometric(wt)
    ax.pcolormesh(
        _edges(we),
        np.exp(_edges(np.log(wt))) if log_t else _edges(wt),
        np.ma.masked_invalid(cells),
        cmap=cmap,
        vmin=-0.5,
        vmax=len(names) - 0.5,
        edgecolors="face",
        shading="flat",
    )
    if grid is not None:
        g = grid[grid["label"].astype(str) != ""]
        ax.scatter(
            g["w_e"],
            g["w_t"],
            s=70,
            c=[colours[str(x)] for x in g["label"]],
            edgecolor="k",
            lw=1.2,
            zorder=3,
            label="grid policy",
        )
    elif grid_points:
        ax.scatter(
            [p[1] for p in grid_points],
            [p[0] for p in grid_points],
            s=50,
            facecolor="none",
            edgecolor="k",
            lw=1.2,
            zorder=3,
            label="grid point",
        )
    if log_t:
        ax.set_yscale("log")
    ax.set_xlabel("effort weight $w_e$")
    ax.set_ylabel("time weight $w_t$ [s]")
    ax.set_title(title)
    handles = [Patch(color=colours[n], label=n) for n in names]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=3)
    return fig
