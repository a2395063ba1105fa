"""Log evaluation episodes, training curves and candidates to a rerun recording.

Everything reads the records the other layers produce (:class:`EpisodeRecord`, metrics rows,
candidate rows); nothing re-simulates. Entity paths are hierarchical:

``run/overview/...``                      weight -> skill map and the candidate table
``run/candidate/<id>/info``               weights, label and features (static text)
``run/candidate/<id>/train/<curve>``      training curves on the ``update`` and ``env_steps``
                                          timelines
``run/candidate/<id>/episode/<k>/world``  3D scene on the ``sim_time`` timeline (seconds)
``run/candidate/<id>/episode/<k>/plot``   scale force, torques, ee pose, outcomes, reward terms

Bulk series go through ``send_columns`` (one chunk per series per episode), so logging costs
milliseconds per episode. Only viewer processes send analytics; logging to a file never does.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr

from evorew.pour.episode import CONTAINER, GLASS, OUTCOMES, EpisodeRecord
from evorew.record.layout import (  # noqa: F401  (re-exported: the logging API in one place)
    ENV_STEPS,
    SIM_TIME,
    TRAIN_CURVES,
    UPDATE,
    blueprint,
    candidate_path,
)
from evorew.reward import WEIGHT_NAMES

#: RGB per particle outcome class, in ``OUTCOMES`` order (glass, container, rim, spilled).
OUTCOME_COLORS = ((120, 170, 255), (40, 200, 90), (250, 170, 30), (230, 50, 50))
#: RGB per label class, as the paper colours them (original blue, other green, none red).
CLASS_COLORS = {"original": (31, 119, 180), "other": (44, 160, 44), "none": (214, 39, 40)}
#: Default particle decimation: every control step. The particles are a small share of an
#: episode's bytes (BENCHMARKS.md, "Rerun recordings"), so decimating would save little; pass a
#: larger stride for longer episodes.
PARTICLE_STRIDE = 1


#: Half sizes of the glass's outer box, m (``evorew.pour.props``: inner half 0.03 + wall 0.004,
#: inner half height 0.055 + floor 0.006), drawn around the glass frame (its centre).
GLASS_HALF_SIZE = (0.034, 0.034, 0.061)
#: Colour of the arm's links (the Panda's white).
ARM_COLOR = (235, 235, 240)


def link_radii(n_segments: int) -> np.ndarray:
    """[n_segments] capsule radii, m, from the Panda's base (0.06) to the flange (0.035)."""
    return np.linspace(0.06, 0.035, n_segments).astype(np.float32)


def link_capsules(link_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capsules through consecutive link frames: (lengths [T, L-1], start points [T, L-1, 3],
    quaternions [T, L-1, 4] (x, y, z, w) turning +z onto each segment), from ``link_pos``
    [T, L, 3]. A zero-length segment (frames that coincide) is a sphere."""
    p = np.asarray(link_pos, dtype=np.float64)
    d = p[:, 1:] - p[:, :-1]
    lengths = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(lengths, 1e-9)[..., None]
    # the rotation taking z = (0, 0, 1) onto u: axis z x u, half-angle form (1 + z . u)
    q = np.stack([-u[..., 1], u[..., 0], np.zeros_like(lengths), 1.0 + u[..., 2]], axis=-1)
    flipped = q[..., 3] < 1e-9  # u = -z (or no segment): half a turn about x
    q[flipped] = (1.0, 0.0, 0.0, 0.0)
    q[lengths < 1e-9] = (0.0, 0.0, 0.0, 1.0)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return lengths.astype(np.float32), p[:, :-1].astype(np.float32), q.astype(np.float32)


def _step_classes(record: EpisodeRecord) -> np.ndarray:
    """[T, P] outcome class per particle and step.

    A particle inside the container volume (``meta["container"]``) is ``CONTAINER``; otherwise
    it shows its final class, except that particles which end in the container show ``GLASS``
    until they arrive. Without container geometry every step shows the final class.
    """
    final = np.asarray(record.final_class, dtype=np.int64)
    cls = np.broadcast_to(final, record.particle_pos.shape[:2]).copy()
    box = record.meta.get("container")
    if not box:
        return cls
    c = np.asarray(box["center"], dtype=np.float64)
    h = np.asarray(box["inner_half"], dtype=np.float64)
    p = record.particle_pos
    inside = (
        (np.abs(p[..., 0] - c[0]) <= h[0])
        & (np.abs(p[..., 1] - c[1]) <= h[1])
        & (p[..., 2] >= c[2] - 0.01)
        & (p[..., 2] <= c[2] + float(box["wall_height"]))
    )
    cls[(cls == CONTAINER) & ~inside] = GLASS
    cls[inside] = CONTAINER
    return cls


def _ee_init(record: EpisodeRecord) -> np.ndarray:
    """[3] world position of the end effector at the start (``meta["ee_init_pos"]``, else the
    first glass link frame, ``link_pos[0, -1]``)."""
    if "ee_init_pos" in record.meta:
        return np.asarray(record.meta["ee_init_pos"], dtype=np.float64)
    return np.asarray(record.link_pos[0, -1], dtype=np.float64)


def _series(
    rec: rr.RecordingStream,
    path: str,
    times: rr.TimeColumn,
    values: np.ndarray,
    names: Iterable[str] | None = None,
) -> None:
    """Send ``values`` [T] or [T, K] as one scalar series entity (K named lines)."""
    values = np.asarray(values, dtype=np.float64)
    if names is not None:
        rec.log(path, rr.SeriesLines(names=list(names)), static=True)
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))


def log_episode(
    rec: rr.RecordingStream,
    record: EpisodeRecord,
    path: str,
    particle_stride: int = PARTICLE_STRIDE,
) -> None:
    """Log one evaluation episode under ``path`` (e.g. ``run/candidate/c0/episode/0``).

    Args:
      rec: the recording to log to.
      record: the episode; all [T] series go on the ``sim_time`` timeline (seconds).
      path: entity path of the episode.
      particle_stride: log particles every ``particle_stride`` control steps (>= 1), and at
        the last step; every other series is logged at the full control rate.
    """
    if particle_stride < 1:
        raise ValueError(f"particle_stride must be >= 1, got {particle_stride}")
    t = np.asarray(record.time, dtype=np.float64)
    times = rr.TimeColumn(SIM_TIME, duration=t)
    world = f"{path}/world"
    _log_static_scene(rec, record, world)
    _log_arm_and_glass(rec, record, world, times)
    _log_particles(rec, record, world, t, particle_stride)
    _log_plots(rec, record, f"{path}/plot", times)
    rec.log(
        f"{path}/summary",
        rr.TextDocument(_summary(record), media_type="text/markdown"),
        static=True,
    )


def _log_static_scene(rec: rr.RecordingStream, record: EpisodeRecord, world: str) -> None:
    """The outcome classes' names and colours, and the container (when the record has it)."""
    infos = [
        rr.AnnotationInfo(id=k, label=n, color=OUTCOME_COLORS[k]) for k, n in enumerate(OUTCOMES)
    ]
    rec.log(world, rr.AnnotationContext(infos), static=True)
    box = record.meta.get("container")
    if not box:
        return
    c, h = np.asarray(box["center"], float), np.asarray(box["inner_half"], float)
    wall = float(box["wall_height"])
    rec.log(
        f"{world}/container",
        rr.Boxes3D(
            centers=[[c[0], c[1], c[2] + wall / 2]],
            half_sizes=[[h[0], h[1], wall / 2]],
            colors=[(160, 160, 160)],
            labels=["container"],
        ),
        static=True,
    )


def _log_arm_and_glass(
    rec: rr.RecordingStream, record: EpisodeRecord, world: str, times: rr.TimeColumn
) -> None:
    """The arm's links as capsules, the glass's box and pose, and the end effector's path."""
    links = np.asarray(record.link_pos, dtype=np.float32)
    lengths, starts, quats = link_capsules(links)
    n_seg = lengths.shape[1]
    rec.log(
        f"{world}/robot",
        rr.Capsules3D.from_fields(radii=link_radii(n_seg), colors=[ARM_COLOR] * n_seg),
        static=True,
    )
    rec.send_columns(
        f"{world}/robot",
        indexes=[times],
        columns=rr.Capsules3D.columns(
            lengths=lengths.reshape(-1),
            translations=starts.reshape(-1, 3),
            quaternions=quats.reshape(-1, 4),
        ).partition([n_seg] * record.n_steps),
    )
    quat = np.asarray(record.glass_quat, dtype=np.float64)[:, [1, 2, 3, 0]]  # wxyz -> xyzw
    rec.send_columns(
        f"{world}/glass",
        indexes=[times],
        columns=rr.Transform3D.columns(translation=links[:, -1], quaternion=quat),
    )
    rec.log(
        f"{world}/glass",
        rr.Boxes3D(half_sizes=[GLASS_HALF_SIZE], colors=[(200, 220, 255, 110)], fill_mode="Solid"),
        static=True,
    )
    ee = _ee_init(record)[None] + np.asarray(record.ee_pos, dtype=np.float64)
    rec.log(f"{world}/ee_path", rr.LineStrips3D([ee], colors=[(255, 255, 255)]), static=True)
    rec.send_columns(f"{world}/ee", indexes=[times], columns=rr.Points3D.columns(positions=ee))


def _log_particles(
    rec: rr.RecordingStream, record: EpisodeRecord, world: str, t: np.ndarray, stride: int
) -> None:
    """The particles every ``stride`` control steps and at the last, coloured by class."""
    T, P = record.n_steps, record.n_particles
    idx = np.unique(np.append(np.arange(0, T, stride), T - 1))  # keep the last frame
    cls = _step_classes(record)[idx]
    pos = np.asarray(record.particle_pos[idx], dtype=np.float32)
    radius = float(record.meta.get("particle_radius", 0.0085))
    rec.log(
        f"{world}/particles",
        rr.Points3D.from_fields(radii=[radius], show_labels=False),
        static=True,
    )
    rec.send_columns(
        f"{world}/particles",
        indexes=[rr.TimeColumn(SIM_TIME, duration=t[idx])],
        columns=rr.Points3D.columns(
            positions=pos.reshape(-1, 3), class_ids=cls.reshape(-1).astype(np.uint16)
        ).partition([P] * len(idx)),
    )


def _log_plots(
    rec: rr.RecordingStream, record: EpisodeRecord, plot: str, times: rr.TimeColumn
) -> None:
    """The episode's series: scale force, torques, end-effector pose, outcomes, reward terms."""
    _series(rec, f"{plot}/scale_force", times, record.scale_force, ["scale force [N]"])
    _series(rec, f"{plot}/torques", times, record.torques, [f"tau{j + 1}" for j in range(7)])
    _series(rec, f"{plot}/ee_pos", times, record.ee_pos, ["x", "y", "z"])
    _series(rec, f"{plot}/ee_rpy", times, record.ee_rpy, ["roll", "pitch", "yaw"])
    _series(rec, f"{plot}/outcomes", times, record.outcomes, list(OUTCOMES))
    _series(rec, f"{plot}/reward/accuracy", times, record.accuracy, ["accuracy"])
    _series(rec, f"{plot}/reward/effort", times, record.effort, ["effort"])


def _summary(record: EpisodeRecord) -> str:
    """The episode's summary text (Markdown): source, seed, final outcome fractions, warnings."""
    frac = record.final_fractions
    return "\n".join(
        [
            f"**source** {record.meta.get('source', '?')}  **seed** {record.meta.get('seed', '?')}",
            "",
            "| outcome | fraction |",
            "|---|---|",
        ]
        + [f"| {k} | {v:.3f} |" for k, v in frac.items()]
        + ["", f"still pouring: {record.still_pouring}"]
        + [f"- warning: {w}" for w in record.warnings]
    )


def _metrics_frame(
    metrics_rows: pd.DataFrame | Mapping[str, Any] | Iterable[Mapping],
) -> pd.DataFrame:
    if isinstance(metrics_rows, pd.DataFrame):
        return metrics_rows
    if isinstance(metrics_rows, Mapping):
        return pd.DataFrame([dict(metrics_rows)])
    return pd.DataFrame([dict(r) for r in metrics_rows])


def log_training(
    rec: rr.RecordingStream,
    metrics_rows: pd.DataFrame | Mapping[str, Any] | Iterable[Mapping],
    path: str,
) -> int:
    """Log training curves under ``{path}/train/<curve>`` on the ``update`` and ``env_steps``
    timelines. Appends: call it with each new row (as a PPO callback) or once with the whole
    metrics DataFrame. Rows need ``update``; ``env_steps`` and the curves in
    :data:`TRAIN_CURVES` are logged where present. Returns the number of rows logged."""
    df = _metrics_frame(metrics_rows)
    if len(df) == 0:
        return 0
    if "update" not in df.columns:
        raise ValueError(f"training metrics need an 'update' column; got {list(df.columns)}")
    indexes = [rr.TimeColumn(UPDATE, sequence=df["update"].to_numpy(np.int64))]
    if "env_steps" in df.columns:
        indexes.append(rr.TimeColumn(ENV_STEPS, sequence=df["env_steps"].to_numpy(np.int64)))
    for name in TRAIN_CURVES:
        if name in df.columns:
            values = df[name].to_numpy(np.float64)
            rec.send_columns(
                f"{path}/train/{name}", indexes=indexes, columns=rr.Scalars.columns(scalars=values)
            )
    return len(df)


def training_callback(rec: rr.RecordingStream, path: str) -> Callable[[Mapping[str, Any]], None]:
    """A callback ``f(row)`` for the PPO loop that logs each metrics row as it arrives."""
    return lambda row: log_training(rec, row, path) and None


#: Candidate columns shown in the info text (the rest of a row counts as features).
_KNOWN = (
    "candidate",
    "w_a",
    "w_t",
    "w_e",
    "seed",
    "parent",
    "generation",
    "grid_i",
    "grid_j",
    "status",
    "reason",
    "train_env_steps",
    "train_seconds",
    "eval_seconds",
    "final_return",
    "poured_mean",
    "spilled_mean",
    "time_to_target_mean",
    "label",
    "label_class",
    "label_agreement",
    "label_explanation",
)


def log_candidate(rec: rr.RecordingStream, row: Mapping[str, Any], path: str) -> None:
    """Log one candidate row (candidates.parquet columns plus optional feature columns) as
    static text at ``{path}/info`` and static values at ``{path}/weights``."""
    g = lambda k, d="": row.get(k, d)  # noqa: E731
    lines = [
        f"## {g('candidate')}: {g('label', 'unlabelled') or 'unlabelled'}",
        f"class **{g('label_class', '?')}**, agreement {g('label_agreement', float('nan'))}",
        "",
        str(g("label_explanation")),
        "",
        f"weights: w_a={g('w_a')}, w_t={g('w_t')}, w_e={g('w_e')}",
        f"status: {g('status')} {g('reason')}",
        "",
        "| field | value |",
        "|---|---|",
    ]
    for k in _KNOWN[5:18]:  # parent .. time_to_target_mean
        if k in row:
            lines.append(f"| {k} | {row[k]} |")
    features = {k: v for k, v in row.items() if k not in _KNOWN}
    if features:
        lines += ["", "| feature | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in features.items()]
    rec.log(
        f"{path}/info", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True
    )
    w = {k: float(row[k]) for k in WEIGHT_NAMES if k in row}
    rec.log(f"{path}/weights", rr.AnyValues(**w), static=True)


def log_run_overview(rec: rr.RecordingStream, candidates: pd.DataFrame) -> None:
    """Log the weight -> skill map (points at (w_e, w_t), coloured by ``label_class``, labelled
    ``<id>: <label>``) at ``run/overview/weight_map`` and the candidate table as text."""
    df = candidates
    klass = df["label_class"] if "label_class" in df else pd.Series(["none"] * len(df))
    labels = df["label"] if "label" in df else pd.Series([""] * len(df))
    colors = [CLASS_COLORS.get(str(k), (128, 128, 128)) for k in klass]
    pts = np.stack([df["w_e"].to_numpy(float), df["w_t"].to_numpy(float)], 1)
    text = [f"{c}: {lab}" for c, lab in zip(df["candidate"], labels, strict=True)]
    rec.log(
        "run/overview/weight_map",
        rr.Points2D(pts, colors=colors, labels=text, radii=[-6.0], show_labels=True),
        static=True,
    )
    cols = [
        c
        for c in (
            "candidate",
            "w_t",
            "w_e",
            "label",
            "label_class",
            "final_return",
            "poured_mean",
            "time_to_target_mean",
        )
        if c in df.columns
    ]
    table = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    table += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for _, r in df.iterrows()]
    rec.log(
        "run/overview/table",
        rr.TextDocument("\n".join(table), media_type="text/markdown"),
        static=True,
    )
