"""End-effector motion features of episode records (and the signal helpers they share).

Pure functions of one :class:`~evorew.pour.episode.EpisodeRecord`; units in each docstring.
"""

from __future__ import annotations

import numpy as np

from evorew.pour.episode import GLASS, EpisodeRecord

#: Frequency band of shaking motion, Hz.
SHAKE_BAND = (1.5, 6.0)
AXES = ("x", "y", "z")


def steps_in(record: EpisodeRecord, seconds: float) -> int:
    """Number of control steps (>= 1) closest to ``seconds``."""
    return max(1, int(round(seconds / record.dt)))


def smooth(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average of ``x`` [T] over ``n`` samples, edges padded with end values."""
    x = np.asarray(x, dtype=float)
    if n <= 1 or len(x) == 0:
        return x.copy()
    left, right = (n - 1) // 2, n // 2
    padded = np.concatenate([np.full(left, x[0]), x, np.full(right, x[-1])])
    return np.convolve(padded, np.ones(n) / n, mode="valid")


def path_length(record: EpisodeRecord) -> float:
    """Length of the end-effector path, metres."""
    return float(np.sum(np.linalg.norm(np.diff(record.ee_pos, axis=0), axis=1)))


def _band_power(x: np.ndarray, dt: float, band: tuple[float, float]) -> tuple[float, float]:
    """(power in ``band``, power of the linearly detrended signal) of one axis [T], m^2."""
    n = len(x)
    if n < 4:
        return 0.0, 0.0
    t = np.arange(n, dtype=float)
    freq = np.fft.rfftfreq(n, dt)
    weight = np.full(len(freq), 2.0)  # one-sided spectrum: bins other than DC/Nyquist count twice
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    in_band = (freq >= band[0]) & (freq <= band[1])
    total = float(np.mean((x - np.polyval(np.polyfit(t, x, 1), t)) ** 2))
    high = x - smooth(x, max(1, int(round(1.0 / band[0] / dt))))
    power = weight * np.abs(np.fft.rfft(high)) ** 2 / n**2  # sums to mean(high**2) (Parseval)
    return float(np.sum(power[in_band])), total


def shake_power(record: EpisodeRecord, band: tuple[float, float] = SHAKE_BAND) -> dict[str, float]:
    """Oscillation of the end-effector position in the shaking band, per axis and in total.

    Each axis of ``ee_pos`` is high-passed by subtracting its centred moving average over
    1 / ``band[0]`` seconds (so slow reaching and tilting motion does not leak into the band),
    then Fourier transformed. ``shake_rms_<axis>`` is the RMS amplitude (m) of the motion in
    ``band`` (Hz) (a sine of amplitude a gives about a / sqrt(2)); ``shake_share_<axis>`` is
    that power as a share of the power of the linearly detrended motion of the axis (0 when it
    does not move). ``shake_rms`` and ``shake_share`` combine the three axes.
    """
    x = np.asarray(record.ee_pos, dtype=float)
    out: dict[str, float] = {}
    band_pow, total_pow = 0.0, 0.0
    for k, axis in enumerate(AXES):
        pw, total = _band_power(x[:, k], record.dt, band)
        out[f"shake_rms_{axis}"] = float(np.sqrt(pw))
        out[f"shake_share_{axis}"] = min(1.0, pw / total) if total > 1e-18 else 0.0
        band_pow, total_pow = band_pow + pw, total_pow + total
    out["shake_rms"] = float(np.sqrt(band_pow))
    out["shake_share"] = min(1.0, band_pow / total_pow) if total_pow > 1e-18 else 0.0
    return out


#: Seconds added on either side of the pour for the shaking while pouring (one period of the
#: slowest shake in :data:`SHAKE_BAND` is 0.67 s; a fast pour streams for ~0.5 s).
POUR_SHAKE_PAD_S = 0.5


def band_passed(x: np.ndarray, dt: float, band: tuple[float, float] = SHAKE_BAND) -> np.ndarray:
    """[T] the part of signal ``x`` [T] in ``band`` (Hz): high-passed like :func:`shake_power`,
    then every Fourier bin outside the band zeroed over the whole signal (so slow motion stays
    out of the band however short the stretch later read from it)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 4:
        return np.zeros_like(x)
    high = x - smooth(x, max(1, int(round(1.0 / band[0] / dt))))
    freq = np.fft.rfftfreq(len(x), dt)
    spec = np.fft.rfft(high) * ((freq >= band[0]) & (freq <= band[1]))
    return np.fft.irfft(spec, n=len(x))


def pour_shake(record: EpisodeRecord, band: tuple[float, float] = SHAKE_BAND) -> dict[str, float]:
    """Shaking of the glass while it pours.

    Over the pour (from :data:`POUR_SHAKE_PAD_S` before the first of the :func:`pouring_steps`
    to as long after the last), ``pour_shake_rms`` is the RMS amplitude (m, three axes
    combined) of the :func:`band_passed` end-effector motion and ``pour_shake_share`` that
    power as a share of the power of the linearly detrended motion (capped at 1): near 1 for a
    rhythmic shake, small for a swing or a wander that only leaks into the band. The paper's
    mixing shakes while pouring; swinging the arm once the liquid is out is not. Both 0 when
    the glass never pours.
    """
    idx = np.flatnonzero(pouring_steps(record))
    if not len(idx):
        return {"pour_shake_rms": 0.0, "pour_shake_share": 0.0}
    pad = steps_in(record, POUR_SHAKE_PAD_S)
    window = slice(max(0, idx[0] - pad), idx[-1] + pad + 1)
    x = np.asarray(record.ee_pos, dtype=float)
    bp = np.stack([band_passed(x[:, k], record.dt, band)[window] for k in range(3)], axis=1)
    seg = x[window]
    t = np.arange(len(seg), dtype=float)
    trend = [np.polyval(np.polyfit(t, seg[:, k], 1), t) for k in range(3)] if len(t) > 1 else seg.T
    band_pow = float(np.mean(np.sum(bp**2, axis=1)))
    total = float(np.mean(np.sum((seg - np.stack(trend, axis=1)) ** 2, axis=1)))
    share = min(1.0, band_pow / total) if total > 1e-18 else 0.0
    return {"pour_shake_rms": float(np.sqrt(band_pow)), "pour_shake_share": share}


def pouring_steps(record: EpisodeRecord) -> np.ndarray:
    """[T] bool: steps while liquid is leaving the glass, from the first step with fewer
    particles in the glass than at the start to the last step before its final count."""
    g = np.asarray(record.outcomes[:, GLASS])
    return (g < g[0]) & (g > g[-1]) if len(g) else np.zeros(0, dtype=bool)


#: Tilts (rad from upright) between which the heading of the glass axis is well defined.
HEADING_TILT = (np.radians(20.0), np.radians(160.0))


def heading_twist(record: EpisodeRecord, steps: np.ndarray) -> float:
    """Range (rad) of the heading of the glass axis about the world vertical over ``steps``.

    The heading is the azimuth of the glass axis's horizontal projection, counted only while
    the glass is tipped between :data:`HEADING_TILT` (upright or inverted it is undefined).
    Unlike a roll-pitch-yaw angle it has no gimbal lock: it grows only when the glass really
    turns about the vertical while pouring, as in the paper's watering policy.
    """
    q = np.asarray(record.glass_quat, dtype=float)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    tilt = np.arccos(np.clip(axis[:, 2], -1.0, 1.0))
    ok = np.asarray(steps, bool) & (tilt > HEADING_TILT[0]) & (tilt < HEADING_TILT[1])
    if ok.sum() < 2:
        return 0.0
    heading = np.unwrap(np.arctan2(axis[ok, 1], axis[ok, 0]))
    return float(np.ptp(heading))


def orientation_stats(record: EpisodeRecord) -> dict[str, float]:
    """Ranges (rad) of roll, pitch and yaw over the episode and the twist while pouring.

    ``roll_yaw_corr`` is the Pearson correlation of roll and yaw (0 if either is constant).
    ``twist`` is :func:`heading_twist` from the first to the last of the :func:`pouring_steps`
    (0 if the glass never pours): large when the glass turns about the vertical while liquid
    leaves it, as in the paper's watering policy.
    """
    rpy = np.asarray(record.ee_rpy, dtype=float)
    ranges = np.ptp(rpy, axis=0) if len(rpy) else np.zeros(3)
    roll, yaw = rpy[:, 0], rpy[:, 2]
    corr = 0.0
    if len(rpy) > 1 and np.std(roll) > 1e-12 and np.std(yaw) > 1e-12:
        corr = float(np.corrcoef(roll, yaw)[0, 1])
    pour = pouring_steps(record) if len(rpy) else np.zeros(0, bool)
    window = np.zeros(len(pour), bool)
    if pour.any():
        idx = np.flatnonzero(pour)
        window[idx[0] : idx[-1] + 1] = True
    return {
        "roll_range": float(ranges[0]),
        "pitch_range": float(ranges[1]),
        "yaw_range": float(ranges[2]),
        "roll_yaw_corr": corr,
        "twist": heading_twist(record, window) if window.any() else 0.0,
    }


def glass_world_pos(record: EpisodeRecord) -> np.ndarray:
    """[T, 3] world position of the end effector: ``meta["ee_init_pos"]`` + ``ee_pos``, or the
    last frame of ``link_pos`` (the glass) when the record lacks the initial position."""
    init = record.meta.get("ee_init_pos", record.meta.get("ee_initial_pos"))
    if init is not None:
        return np.asarray(init, dtype=float) + np.asarray(record.ee_pos, dtype=float)
    return np.asarray(record.link_pos[:, -1], dtype=float)


def pour_offset(record: EpisodeRecord) -> dict[str, float]:
    """Where the glass is while it pours, relative to the container.

    ``pour_offset`` is the median over the :func:`pouring_steps` of the horizontal distance (m)
    between the end effector and the container centre; ``pour_offset_ratio`` is that over the
    container's inner half-width (the wall is at about 1). NaN when the glass never pours."""
    pouring = pouring_steps(record)
    if not pouring.any():
        return {"pour_offset": np.nan, "pour_offset_ratio": np.nan}
    box = record.meta["container"]
    xy = glass_world_pos(record)[pouring, :2] - np.asarray(box["center"], dtype=float)[:2]
    d = float(np.median(np.linalg.norm(xy, axis=1)))
    return {"pour_offset": d, "pour_offset_ratio": d / float(np.min(box["inner_half"]))}


def pour_lip(record: EpisodeRecord) -> dict[str, float]:
    """Where the glass pours from: its lip, relative to the episode's container centre.

    The lip is the lowest point of the mouth's inner edge: from the mouth's centre (the glass
    centre plus the inner half-height along the glass axis), along the mouth plane's steepest
    descent, out to the square mouth's edge (inner half-width ``GLASS_INNER_HALF``). Where
    the liquid leaves the glass, whatever the tilt or the turn. ``lip_x`` and ``lip_y`` (m, world
    axes: x away from the robot) are its medians over the :func:`pouring_steps`; with the
    container's inner half-width (``meta["container"]["inner_half"]``, the walls at +-1 of it)
    they say whether a trickle, which falls almost straight down, lands inside. NaN when the
    glass never pours. (A slow pour whose lip sits past the near wall lands its trickle on the
    rim, BENCHMARKS.md "Session 16".)"""
    # the glass's size from the task's props, imported here: they come with dm_control, which
    # the rest of the labeller does not need
    from evorew.pour.props import GLASS_INNER_HALF, GLASS_INNER_HALF_HEIGHT

    pouring = pouring_steps(record)
    if not pouring.any():
        return {"lip_x": np.nan, "lip_y": np.nan}
    q = np.asarray(record.glass_quat, dtype=float)[pouring]
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # columns of the rotation matrix: the glass's x, y and z (its axis) in the world
    ex = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], -1)
    ey = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], -1)
    ez = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    down = np.array([0.0, 0.0, -1.0]) + ez * ez[:, 2:3]  # gravity's part in the mouth's plane
    norm = np.linalg.norm(down, axis=1, keepdims=True)
    # upright (no descent in the plane): the lip is the mouth's centre
    down = np.where(norm > 1e-9, down / np.maximum(norm, 1e-12), 0.0)
    reach = np.maximum(np.abs(np.sum(down * ex, 1)), np.abs(np.sum(down * ey, 1)))
    out = np.where(reach > 1e-9, GLASS_INNER_HALF / np.maximum(reach, 1e-12), 0.0)
    lip = glass_world_pos(record)[pouring] + ez * GLASS_INNER_HALF_HEIGHT + down * out[:, None]
    rel = lip[:, :2] - np.asarray(record.meta["container"]["center"], dtype=float)[:2]
    return {"lip_x": float(np.median(rel[:, 0])), "lip_y": float(np.median(rel[:, 1]))}
