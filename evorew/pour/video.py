"""Short MP4 videos of recorded episodes, rendered offscreen (EGL) from the records.

Frames are re-posed from :class:`~evorew.pour.episode.EpisodeRecord` s by
:class:`~evorew.pour.render.Renderer` (never re-simulated) and encoded as H.264 by the ffmpeg
binary that the ``imageio-ffmpeg`` wheel ships (nothing is downloaded at run time).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from evorew.io import atomic_write_path
from evorew.pour.episode import EpisodeRecord
from evorew.pour.render import Renderer, config_from_record

#: Frames per second of the videos (the control rate is 25 Hz; every other step above that).
FPS = 25


def frames(
    record: EpisodeRecord, fps: int = FPS, camera: str = "pour", width: int = 480, height: int = 360
) -> list[np.ndarray]:
    """[H, W, 3] uint8 frames of ``record`` at about ``fps`` (control steps sampled evenly,
    the last one always included)."""
    dt = float(record.meta.get("control_dt", record.time[1] - record.time[0]))
    stride = max(1, int(round(1.0 / (fps * dt))))
    steps = np.unique(np.append(np.arange(0, record.n_steps, stride), record.n_steps - 1))
    r = Renderer(config_from_record(record), width=width, height=height)
    try:
        return [r.frame(record, int(s), camera) for s in steps]
    finally:
        r.close()


def write_video(
    records: EpisodeRecord | Sequence[EpisodeRecord],
    path: str | os.PathLike,
    fps: int = FPS,
    camera: str = "pour",
    width: int = 480,
    height: int = 360,
) -> Path:
    """Write the episodes one after another as an H.264 MP4 at ``path`` (atomically);
    ``width`` and ``height`` must be even. Returns the path."""
    import imageio_ffmpeg

    if width % 2 or height % 2:
        raise ValueError(f"video size must be even (H.264), got {width}x{height}")
    records = [records] if isinstance(records, EpisodeRecord) else list(records)
    if not records:
        raise ValueError("no episodes to put in a video")

    def write(tmp: Path) -> None:
        with warnings.catch_warnings():
            # JAX warns on every fork; ffmpeg is a fresh process (fork + exec), nothing shared
            warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
            writer = _writer(tmp)
            writer.send(None)  # starts ffmpeg
        try:
            for rec in records:
                for f in frames(rec, fps, camera, width, height):
                    writer.send(np.ascontiguousarray(f))
        finally:
            writer.close()

    def _writer(tmp: Path):
        return imageio_ffmpeg.write_frames(
            str(tmp),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            output_params=["-f", "mp4"],
            macro_block_size=1,
        )

    return atomic_write_path(path, write)


def read_video(path: str | os.PathLike) -> tuple[dict, list[np.ndarray]]:
    """(metadata, [H, W, 3] uint8 frames) of a video file, decoded with the same ffmpeg."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
        meta = next(gen)  # starts ffmpeg
    w, h = meta["size"]
    return meta, [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
