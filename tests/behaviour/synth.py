"""Synthetic episode records with controlled motion, scale curves and particle outcomes.

A stand-in for the scripted skill zoo (``evorew.pour.zoo``) for developing and unit-testing the
labeller: each behaviour of :data:`BEHAVIOURS` is an analytic recipe whose parameters are drawn
per variant, so the true label of every record is known.
"""

from __future__ import annotations

import numpy as np

from evorew.pour.episode import CONTAINER, GLASS, RIM, SPILLED, EpisodeRecord
from evorew.pour.zoo import BEHAVIOURS, TRUE_LABEL  # noqa: F401 (re-exported for the tests)

# the same behaviours and true labels as the real skill zoo
DT, STEPS, N_PARTICLES = 0.02, 500, 32
LIQUID_MASS, TARGET_MASS, G = 0.2, 0.12, 9.81
BOX = {
    "center": [0.3, -0.13, 0.0],
    "inner_half": [0.065, 0.065],
    "wall_height": 0.07,
    "rim_band": 0.04,
}


def meta(**extra) -> dict:
    """Record metadata in the shape the pour task writes."""
    return {
        "control_dt": DT,
        "gravity": G,
        "target_mass": TARGET_MASS,
        "liquid_mass": LIQUID_MASS,
        "n_particles": N_PARTICLES,
        "particle_mass": LIQUID_MASS / N_PARTICLES,
        "container": dict(BOX),
        "seed": 0,
        "source": "synthetic",
        "ee_init_pos": [0.3, 0.0, 0.3],
        **extra,
    }


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """[T, 4] world quaternions (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll), upright start."""
    r, p, y = (rpy[:, i] / 2 for i in range(3))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def make_record(
    time: np.ndarray,
    ee_pos: np.ndarray,
    ee_rpy: np.ndarray,
    scale_force: np.ndarray,
    release: np.ndarray,
    final_class: np.ndarray,
    final_pos: np.ndarray,
    effort: np.ndarray | None = None,
    still_pouring: bool = False,
    **meta_extra,
) -> EpisodeRecord:
    """Build a record from per-step motion and per-particle release times [P] (s, inf = never),
    final classes [P] and final positions [P, 3]; particles sit in the glass until released."""
    t_n = len(time)
    released = time[:, None] >= release[None, :]  # [T, P]
    cls_t = np.where(released, final_class[None, :], GLASS)
    outcomes = np.stack([(cls_t == c).sum(1) for c in range(4)], axis=1)
    glass_pos = np.array([0.3, 0.0, 0.3]) + ee_pos  # [T, 3]
    pos = np.where(released[..., None], final_pos[None], glass_pos[:, None, :])
    effort = np.full(t_n, 0.01) if effort is None else effort
    return EpisodeRecord(
        time=time,
        ee_pos=ee_pos,
        ee_rpy=ee_rpy,
        scale_force=scale_force,
        torques=np.zeros((t_n, 7)),
        joint_pos=np.zeros((t_n, 7)),
        accuracy=np.zeros(t_n),
        effort=effort,
        outcomes=outcomes,
        particle_pos=pos.astype(np.float32),
        link_pos=np.zeros((t_n, 10, 3)),
        glass_quat=quat_from_rpy(ee_rpy),
        final_class=final_class.astype(np.int64),
        still_pouring=still_pouring,
        meta=meta(**meta_extra),
    )


#: Time axis of :func:`hand_record`: 10 s at 50 Hz.
HAND_T = np.round(DT * np.arange(1, STEPS + 1), 10)


def hand_record(
    mass=None, ee=None, rpy=None, cls=None, final_pos=None, release=None, effort=None, **kw
) -> EpisodeRecord:
    """A hand-built record on :data:`HAND_T`: scale mass [T] (kg), ee_pos [T, 3], ee_rpy [T, 3]
    (zeros by default), final classes [P] (all glass by default), release times [P] (s; by
    default 2 s for every particle not in the glass), final positions [P, 3]."""
    n = len(HAND_T)
    cls = np.full(N_PARTICLES, GLASS) if cls is None else np.asarray(cls)
    rel = np.where(cls == GLASS, np.inf, 2.0) if release is None else release
    return make_record(
        HAND_T,
        np.zeros((n, 3)) if ee is None else ee,
        np.zeros((n, 3)) if rpy is None else rpy,
        (np.zeros(n) if mass is None else mass) * G,
        np.asarray(rel, dtype=float),
        cls,
        np.zeros((len(cls), 3)) if final_pos is None else final_pos,
        effort=effort,
        **kw,
    )


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smooth 0 -> 1 step between t0 and t1."""
    s = np.clip((t - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def _positions(rng, cls: np.ndarray, spill_radius: float) -> np.ndarray:
    """Final particle positions [P, 3] for classes ``cls`` around the container."""
    c = np.asarray(BOX["center"])
    half = np.asarray(BOX["inner_half"])
    pos = np.zeros((len(cls), 3))
    n = len(cls)
    inside = c[:2] + rng.uniform(-1, 1, (n, 2)) * half
    ang = rng.uniform(0, 2 * np.pi, n)
    rim_r = half[0] + BOX["rim_band"] / 2 + 0.006
    ring = c[:2] + np.stack([np.cos(ang), np.sin(ang)], 1) * rim_r
    far = c[:2] + np.stack([np.cos(ang), np.sin(ang)], 1) * (
        spill_radius * rng.uniform(0.8, 1.2, n)[:, None]
    )
    pos[:, :2] = np.where(
        (cls == CONTAINER)[:, None], inside, np.where((cls == RIM)[:, None], ring, far)
    )
    pos[:, 2] = np.where(cls == RIM, BOX["wall_height"], 0.01)
    return pos


def variant(behaviour: str, rng: np.random.Generator) -> dict:
    """One random parameter set for ``behaviour``."""
    u = rng.uniform
    base = {"onset": u(1.8, 2.2), "reach_x": u(0.15, 0.25), "effort": u(0.01, 0.03)}
    if behaviour in ("base_pour", "fast_pour", "slow_pour"):
        span = {"base_pour": (2.7, 3.3), "fast_pour": (1.2, 1.7), "slow_pour": (5.0, 6.0)}[
            behaviour
        ]
        return {**base, "pour_time": u(*span), "spill": u(0.0, 0.04)}
    if behaviour == "rim_pour":
        return {**base, "pour_time": u(2.5, 4.0), "rim": u(0.45, 0.7), "spill": u(0.05, 0.15)}
    if behaviour == "mixing":
        return {**base, "pour_time": u(3.0, 4.5), "freq": u(2.5, 4.0), "amp": u(0.008, 0.015)}
    if behaviour == "watering":
        return {**base, "pour_time": u(2.5, 4.0), "twist": u(0.3, 0.45), "spill": u(0.55, 0.75)}
    if behaviour == "no_policy":
        return {**base, "drift": u(0.02, 0.08), "spill": u(0.0, 0.02)}
    raise ValueError(f"unknown behaviour {behaviour!r}; choose from {BEHAVIOURS}")


def synth_record(behaviour: str, params: dict, seed: int) -> EpisodeRecord:
    """A record of ``behaviour`` with parameters ``params`` (from :func:`variant`)."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(1, STEPS + 1)
    p = params
    move = _ramp(t, 0.2, p["onset"])
    ee = np.stack([p["reach_x"] * move, np.zeros_like(t), -0.05 * move], 1)
    rpy = np.zeros((STEPS, 3))
    n_pour = int(round(N_PARTICLES * TARGET_MASS / LIQUID_MASS))
    cls = np.full(N_PARTICLES, GLASS)
    release = np.full(N_PARTICLES, np.inf)
    spill_radius = 0.14
    if behaviour == "no_policy":
        ee = np.stack([p["drift"] * move, 0.3 * p["drift"] * np.sin(0.7 * t), 0 * t], 1)
        rpy[:, 0] = 0.3 * move
        n_pour = int(round(p["spill"] * N_PARTICLES))
        cls[:n_pour] = SPILLED
        release[:n_pour] = p["onset"] + rng.uniform(0, 3, n_pour)
    else:
        tilt_end = p["onset"] + p["pour_time"]
        tilt = _ramp(t, p["onset"] - 0.8, p["onset"]) * (1 - _ramp(t, tilt_end, tilt_end + 1))
        rpy[:, 0] = 1.2 * tilt
        phase = np.linspace(0, 1, n_pour, endpoint=False) + 0.5 / n_pour
        if behaviour == "mixing":
            ee[:, 1] = p["amp"] * np.sin(2 * np.pi * p["freq"] * t) * (t > p["onset"] - 0.5)
            # flow in bursts: release times bunch at the shake phase
            k = np.floor(phase * p["pour_time"] * p["freq"])
            release[:n_pour] = (
                p["onset"] + (k + 0.25 * (phase * p["pour_time"] * p["freq"] % 1)) / p["freq"]
            )
        else:
            release[:n_pour] = p["onset"] + phase * p["pour_time"]
        kinds = rng.permutation(n_pour)
        n_spill = int(round(p.get("spill", 0.0) * n_pour))
        n_rim = int(round(p.get("rim", 0.0) * n_pour))
        cls[:n_pour] = CONTAINER
        cls[kinds[:n_spill]] = SPILLED
        cls[kinds[n_spill : n_spill + n_rim]] = RIM
        if behaviour == "watering":
            sweep = _ramp(t, p["onset"], p["onset"] + p["pour_time"])
            swing = p["twist"] * np.sin(np.pi * (2 * sweep - 0.5)) * (t > p["onset"] - 0.8)
            rpy[:, 0] += swing
            rpy[:, 2] = -swing
            ee[:, 1] = 0.15 * sweep
            spill_radius = 0.3
    pos = _positions(rng, cls, spill_radius)
    land = release + 0.3
    on_scale = (t[:, None] >= land[None, :]) & (cls == CONTAINER)[None, :]
    force = on_scale.sum(1) * (LIQUID_MASS / N_PARTICLES) * G + rng.normal(0, 0.002, STEPS)
    effort = p["effort"] * (1 + np.abs(np.gradient(rpy[:, 0], DT)))
    return make_record(
        t, ee, rpy, force, release, cls, pos, effort=effort, source=f"script:{behaviour}", seed=seed
    )


def synth_zoo(n_per_behaviour: int, seed: int) -> list[tuple[str, dict, EpisodeRecord]]:
    """(behaviour, params, record) for ``n_per_behaviour`` variants of every behaviour."""
    rng = np.random.default_rng(seed)
    out = []
    for b in BEHAVIOURS:
        for i in range(n_per_behaviour):
            params = variant(b, rng)
            out.append((b, params, synth_record(b, params, seed=seed * 1000 + i)))
    return out


def make_like(record: EpisodeRecord, **changes) -> EpisodeRecord:
    """A copy of ``record`` with some fields replaced."""
    import dataclasses

    return dataclasses.replace(record, **changes)
