"""The paper's figures from our data (matplotlib, Agg canvas; saved as PNG and PDF).

Every ``*_figure`` function is pure: it builds and returns a :class:`matplotlib.figure.Figure`
(no pyplot state, no files); :func:`save_figure` writes one atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from evorew.io import atomic_write
from evorew.pour.episode import EpisodeRecord

matplotlib.use("Agg")

#: Colours of the label classes, as in the paper: original task blue, other task green, none red.
CLASS_COLORS = {"original": "tab:blue", "other": "tab:green", "none": "tab:red"}
CLASS_NAMES = {"original": "original task", "other": "other task", "none": "no policy"}


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(
    fig: Figure, stem: str | os.PathLike, formats: Sequence[str] = ("png", "pdf"), dpi: int = 150
) -> list[Path]:
    """Save ``fig`` as ``<stem>.<fmt>`` for each format, atomically; returns the paths."""
    stem = Path(stem)
    return [
        atomic_write(
            stem.with_name(f"{stem.name}.{fmt}"),
            lambda f, fmt=fmt: fig.savefig(f, format=fmt, dpi=dpi),
        )
        for fmt in formats
    ]


def normal_pdf(x: np.ndarray, mu: float, sigma: float) -> np.ndarray:
    """Density of N(mu, sigma^2) at ``x``."""
    return np.exp(-0.5 * ((np.asarray(x, float) - mu) / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi))


def gaussian_sampling_figure(
    baseline: Mapping[str, float],
    sigma: Mapping[str, float],
    chosen: Mapping[str, Sequence[float]],
    log: Sequence[str] = (),
) -> Figure:
    """One panel per mutated weight: the density of N(w_i, sigma_i) with the grid values drawn
    from it marked (vertical lines and dots on the curve) and the baseline dashed.

    Args:
      baseline: {weight name: baseline value w_i}.
      sigma: {weight name: standard deviation sigma_i > 0}, same units as the weight (for a
        weight in ``log``, of its natural log).
      chosen: {weight name: grid values}; one panel per key, in order.
      log: the weights mutated on a log scale (``SearchConfig.t_scale = "log"``): their panel
        has a log axis and the density of log w, N(log w_i, sigma_i).
    """
    names = list(chosen)
    if not names:
        raise ValueError("gaussian_sampling_figure needs at least one weight in 'chosen'")
    for n in names:
        if n not in baseline or n not in sigma:
            raise ValueError(f"weight {n!r} needs a baseline and a sigma; got {dict(sigma)}")
        if not float(sigma[n]) > 0:
            raise ValueError(f"sigma of {n!r} must be > 0, got {sigma[n]}")
    fig = _new_figure(3.6 * len(names), 2.8)
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, n in zip(axes, names, strict=True):
        mu, s = float(baseline[n]), float(sigma[n])
        vals = np.asarray(chosen[n], dtype=float)
        if n in log:
            lo = min(np.log(mu) - 3.5 * s, np.log(vals.min()))
            hi = max(np.log(mu) + 3.5 * s, np.log(vals.max()))
            x = np.exp(np.linspace(lo, hi, 400))
            pdf = lambda v, mu=mu, s=s: normal_pdf(np.log(v), np.log(mu), s)  # noqa: E731
            ax.set_xscale("log")
            label = f"log {n} ~ N(log {mu:g}, {s:g}²)"
        else:
            lo, hi = min(mu - 3.5 * s, vals.min()), max(mu + 3.5 * s, vals.max())
            x = np.linspace(lo, hi, 400)
            pdf = lambda v, mu=mu, s=s: normal_pdf(v, mu, s)  # noqa: E731
            label = f"N({mu:g}, {s:g}²)"
        ax.plot(x, pdf(x), color="k", lw=1.5, label=label)
        ax.fill_between(x, pdf(x), color="0.85")
        ax.vlines(vals, 0, pdf(vals), colors="tab:orange", lw=1.2)
        ax.plot(vals, pdf(vals), "o", color="tab:orange", label="grid values")
        ax.axvline(mu, color="k", ls="--", lw=1, label="baseline")
        ax.set_xlabel(f"{n} (log scale)" if n in log else n)
        ax.set_ylabel(f"density of log {n}" if n in log else "density")
        ax.set_title(f"log {n}: sigma = {s:g}" if n in log else f"{n}: sigma = {s:g}")
        ax.legend(fontsize=7)
    return fig


def _ring_radius(values: np.ndarray, n: int) -> float:
    """Radius, along one axis, of the ring of ``n`` markers sharing a grid point: a fifth of
    the smallest grid spacing of ``values`` (one marker: 0, it sits on the point)."""
    u = np.unique(np.round(values, 6))
    step = float(np.min(np.diff(u))) if len(u) > 1 else max(abs(float(u[0])), 1.0) * 0.5
    return 0.0 if n <= 1 else 0.2 * step


def weight_skill_map_figure(candidates: pd.DataFrame) -> Figure:
    """Effort weight (x) vs time weight (y), one marker per candidate coloured by
    ``label_class``. A grid point with one candidate shows it at the point, annotated with its
    ``label`` (the skill name); one with several (its seeds) shows each as a small marker on a
    ring around the point, in seed order clockwise from the top, and is annotated with the
    majority label and its votes ("base pour 2/3", see :mod:`evorew.record.paper`). A time
    weight that spans a decade or more (the default grid's log-scale mutation: 1 to 100 s) is
    drawn on a log axis with a tick at each of its values, so that its rows do not crowd."""
    from evorew.record.paper import _majority

    for col in ("w_e", "w_t"):
        if col not in candidates.columns:
            raise ValueError(f"candidates need a {col!r} column; got {list(candidates.columns)}")
    df = candidates.reset_index(drop=True)
    klass = (
        df["label_class"].fillna("").astype(str)
        if "label_class" in df
        else pd.Series(["none"] * len(df))
    )
    labels = df["label"].fillna("").astype(str) if "label" in df else df.get("candidate")
    labels = labels if labels is not None else pd.Series([""] * len(df))
    we, wt = df["w_e"].to_numpy(float), df["w_t"].to_numpy(float)
    log_t = bool(len(wt) and (wt > 0).all() and wt.max() >= 10 * wt.min())
    ty = np.log10(wt) if log_t else wt  # w_t on the axis's own scale (rings are round there)
    x, y = we.copy(), wt.copy()
    key = pd.Series(list(zip(np.round(wt, 6), np.round(we, 6), strict=True)))
    order = df["seed"] if "seed" in df else pd.Series(range(len(df)))
    notes = []
    for _, idx in key.groupby(key, sort=False).groups.items():
        idx = sorted(idx, key=lambda i: (order[i], i))
        n = len(idx)
        rx, ry = _ring_radius(we, n), _ring_radius(ty, n)
        for k, i in enumerate(idx):
            angle = np.pi / 2 - 2 * np.pi * k / max(n, 1)
            x[i], yi = we[i] + rx * np.cos(angle), ty[i] + ry * np.sin(angle)
            y[i] = 10.0**yi if log_t else yi
        i0 = idx[0]
        if n == 1:
            notes.append((we[i0], wt[i0], str(labels[i0])))
        else:
            known = [i for i in idx if klass[i] in CLASS_COLORS]
            text = "unlabelled"
            if known:
                cls, lab = _majority(klass[known], labels[known])
                text = f"{lab} {int((labels[idx] == lab).sum())}/{n}".replace(", ", ",\n")
            notes.append((we[i0], wt[i0], text))
    several = len(notes) < len(df)
    size = 30 if several else 60
    fig = _new_figure(8.0, 6.0) if several else _new_figure(6.0, 4.6)
    ax = fig.subplots()
    for k, color in CLASS_COLORS.items():
        m = (klass == k).to_numpy()
        ax.scatter(x[m], y[m], s=size, color=color, label=CLASS_NAMES[k], edgecolor="k", zorder=3)
    other = ~klass.isin(list(CLASS_COLORS)).to_numpy()
    if other.any():
        ax.scatter(
            x[other], y[other], s=size, color="0.6", label="unlabelled", edgecolor="k", zorder=3
        )
    if several:  # the grid points themselves, under their seeds' markers
        pts = np.array([(a, b) for a, b, _ in notes])
        ax.plot(pts[:, 0], pts[:, 1], "+", color="0.5", ms=5, zorder=2)
    for px, py, text in notes:
        off = (9, 6) if several else (4, 4)
        box = {"fc": "white", "alpha": 0.6, "lw": 0, "pad": 0.5} if several else None
        ax.annotate(
            text,
            (px, py),
            xytext=off,
            textcoords="offset points",
            fontsize=7,
            bbox=box,
            va="top" if several else "baseline",
        )
    ax.set_xlabel("effort weight $w_e$")
    ax.set_ylabel("time weight $w_t$ [s]" + (" (log scale)" if log_t else ""))
    if log_t:
        ax.set_yscale("log")
        ticks = np.unique(np.round(wt, 6))
        ax.set_yticks(ticks, [f"{v:.3g}" for v in ticks])
        ax.minorticks_off()
    ax.set_title("reward weights -> skills" + (" (one marker per seed)" if several else ""))
    ax.margins(0.15)
    ax.grid(alpha=0.3)
    # below the axes, so that no grid point's label hides behind it
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=4)
    fig.tight_layout()
    return fig


def _storyboard_image(storyboard: np.ndarray | str | os.PathLike) -> np.ndarray:
    if isinstance(storyboard, (str, os.PathLike)):
        import matplotlib.image as mpimg

        img = mpimg.imread(os.fspath(storyboard))
    else:
        img = np.asarray(storyboard)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"storyboard must be an HxWx3 image, got shape {img.shape}")
    return img


def skill_figure(
    record: EpisodeRecord, title: str = "", storyboard: np.ndarray | str | os.PathLike | None = None
) -> Figure:
    """End-effector position (x, y, z), orientation (roll, pitch, yaw) and scale force over
    time for one episode, like the paper's per-skill figures, with a storyboard image
    (HxWx3 uint8 array or a PNG path) above them when given. The force plot marks the target
    force and the record's time to target (``EpisodeRecord.time_to_target``)."""
    return policy_figure([record], title or str(record.meta.get("source", "")), storyboard)


def policy_figure(
    records: Sequence[EpisodeRecord],
    title: str = "",
    storyboard: np.ndarray | str | os.PathLike | None = None,
    target_band: tuple[float, float] | None = None,
    closing_s: float | None = None,
) -> Figure:
    """:func:`skill_figure` for all the episodes of a policy at once: every episode's curves
    overlaid (the first labelled, the others thin), so what repeats across episodes shows.
    ``target_band`` (low, high) shades that band of the target force on the force plot,
    ``closing_s`` the closing seconds of the episode on every plot."""
    if not records:
        raise ValueError("policy_figure needs at least one episode record")
    n_rows = 3 + (storyboard is not None)
    fig = _new_figure(6.4, 2.0 * n_rows + (0.8 if storyboard is not None else 0))
    ratios = ([2.2] if storyboard is not None else []) + [1, 1, 1]
    axes = fig.subplots(n_rows, 1, gridspec_kw={"height_ratios": ratios})
    if storyboard is not None:
        axes[0].imshow(_storyboard_image(storyboard))
        axes[0].set_axis_off()
        axes = axes[1:]
    first = records[0]
    colors = [f"C{k}" for k in range(3)]
    for i, rec in enumerate(records):
        t, style = rec.time, {"lw": 1.5} if i == 0 else {"lw": 0.7, "alpha": 0.5}
        for k, name in enumerate("xyz"):
            axes[0].plot(
                t, rec.ee_pos[:, k], color=colors[k], label=name if i == 0 else None, **style
            )
        for k, name in enumerate(("roll", "pitch", "yaw")):
            axes[1].plot(
                t, rec.ee_rpy[:, k], color=colors[k], label=name if i == 0 else None, **style
            )
        axes[2].plot(t, rec.scale_force, color="k", label="scale" if i == 0 else None, **style)
    target = first.target_mass * float(first.meta.get("gravity", 9.81))
    axes[2].axhline(target, color="tab:red", ls="--", lw=1, label="target")
    if target_band is not None:
        lo, hi = target_band
        axes[2].axhspan(lo * target, hi * target, color="tab:red", alpha=0.1, label="accurate")
    if np.isfinite(first.time_to_target):  # the one time to target: counts in the container
        axes[2].axvline(
            first.time_to_target, color="tab:red", ls=":", lw=1, label="target in container"
        )
    axes[1].set_ylabel("orientation [rad]")
    axes[0].set_ylabel("position [m]")
    axes[2].set_ylabel("force [N]")
    axes[2].set_xlabel("time [s]")
    t = first.time
    for ax in axes:
        if closing_s is not None:
            ax.axvspan(t[-1] - closing_s, t[-1], color="0.5", alpha=0.15)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", ncols=4)
        ax.set_xlim(t[0], t[-1])
    fig.suptitle(title)
    return fig


def tile_figure(
    records: Sequence[EpisodeRecord], storyboard: np.ndarray | str | os.PathLike | None = None
) -> Figure:
    """A policy's gallery tile: its storyboard (when given) above the scale force of every
    episode (the first thick, the others thin), the target force dashed and the first
    episode's time to target dotted. No title: the gallery prints the label beside it."""
    if not records:
        raise ValueError("tile_figure needs at least one episode record")
    width, curve = 4.8, 1.9  # inches: the tile's width, the scale curve's height
    if storyboard is not None:
        board = _storyboard_image(storyboard)
        height = width * board.shape[0] / board.shape[1]  # the storyboard fills the width
        fig = _new_figure(width, height + curve)
        top, ax = fig.subplots(2, 1, gridspec_kw={"height_ratios": [height, curve]})
        top.imshow(board)
        top.set_axis_off()
    else:
        ax = _new_figure(width, curve).subplots()
        fig = ax.figure
    first = records[0]
    for i, rec in enumerate(records):
        style = {"lw": 1.4, "color": "k"} if i == 0 else {"lw": 0.6, "color": "0.4", "alpha": 0.6}
        ax.plot(rec.time, rec.scale_force, **style)
    target = first.target_mass * float(first.meta.get("gravity", 9.81))
    ax.axhline(target, color="tab:red", ls="--", lw=1)
    if np.isfinite(first.time_to_target):
        ax.axvline(first.time_to_target, color="tab:red", ls=":", lw=1)
    ax.set_xlim(first.time[0], first.time[-1])
    ax.set_xlabel("time [s]", fontsize=7)
    ax.set_ylabel("scale [N]", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.grid(alpha=0.3)
    return fig
