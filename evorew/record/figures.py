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
    baseline: Mapping[str, float], sigma: Mapping[str, float], chosen: Mapping[str, Sequence[float]]
) -> Figure:
    """One panel per mutated weight: the density of N(w_i, sigma_i) with the grid values drawn
    from it marked (vertical lines and dots on the curve) and the baseline dashed.

    Args:
      baseline: {weight name: baseline value w_i}.
      sigma: {weight name: standard deviation sigma_i > 0}, same units as the weight.
      chosen: {weight name: grid values}; one panel per key, in order.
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
        lo, hi = min(mu - 3.5 * s, vals.min()), max(mu + 3.5 * s, vals.max())
        x = np.linspace(lo, hi, 400)
        pdf = lambda v, mu=mu, s=s: normal_pdf(v, mu, s)  # noqa: E731
        ax.plot(x, pdf(x), color="k", lw=1.5, label=f"N({mu:g}, {s:g}²)")
        ax.fill_between(x, pdf(x), color="0.85")
        ax.vlines(vals, 0, pdf(vals), colors="tab:orange", lw=1.2)
        ax.plot(vals, pdf(vals), "o", color="tab:orange", label="grid values")
        ax.axvline(mu, color="k", ls="--", lw=1, label="baseline")
        ax.set_xlabel(n)
        ax.set_ylabel("density")
        ax.set_title(f"{n}: sigma = {s:g}")
        ax.legend(fontsize=7)
    return fig


def weight_skill_map_figure(candidates: pd.DataFrame) -> Figure:
    """Effort weight (x) vs time weight (y), one point per candidate coloured by
    ``label_class`` and annotated with ``label`` (the skill name)."""
    for col in ("w_e", "w_t"):
        if col not in candidates.columns:
            raise ValueError(f"candidates need a {col!r} column; got {list(candidates.columns)}")
    df = candidates
    klass = df["label_class"].astype(str) if "label_class" in df else pd.Series(["none"] * len(df))
    labels = df["label"].astype(str) if "label" in df else df.get("candidate", pd.Series())
    fig = _new_figure(6.0, 4.6)
    ax = fig.subplots()
    for k, color in CLASS_COLORS.items():
        m = (klass == k).to_numpy()
        ax.scatter(
            df["w_e"][m],
            df["w_t"][m],
            s=60,
            color=color,
            label=CLASS_NAMES[k],
            edgecolor="k",
            zorder=3,
        )
    other = ~klass.isin(list(CLASS_COLORS)).to_numpy()
    if other.any():
        ax.scatter(
            df["w_e"][other],
            df["w_t"][other],
            s=60,
            color="0.6",
            label="unlabelled",
            edgecolor="k",
            zorder=3,
        )
    for x, y, text in zip(df["w_e"], df["w_t"], labels, strict=True):
        ax.annotate(text, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)
    ax.set_xlabel("effort weight $w_e$")
    ax.set_ylabel("time weight $w_t$ [s]")
    ax.set_title("reward weights -> skills")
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
