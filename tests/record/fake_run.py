"""Synthetic episode records and a synthetic run store for the record layer's tests.

The records are smooth, physically plausible-looking trajectories (a tilt, a stream of
particles that lands in a container, a rising scale force), not random noise, so that file
sizes measured on them are close to those of real evaluation episodes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from evorew.pour.episode import CONTAINER, GLASS, OUTCOMES, RIM, SPILLED, EpisodeRecord

CONTAINER_GEOM = {
    "center": [0.5, -0.13, 0.0],
    "inner_half": [0.06, 0.06],
    "wall_height": 0.08,
    "rim_band": 0.04,
}


def make_record(
    T: int = 60,
    P: int = 8,
    L: int = 10,
    seed: int = 0,
    pour_time: float = 1.0,
    source: str = "script:base_pour",
) -> EpisodeRecord:
    """A plausible pour of ``T`` control steps at 50 Hz with ``P`` particles and ``L`` links.

    Particles leave the glass one after another from ``pour_time`` on and fall into the
    container; one in eight ends on the rim, one in eight is spilled.
    """
    rng = np.random.default_rng(seed)
    dt = 0.02
    time = (np.arange(T) + 1) * dt
    s = np.clip(time / time[-1], 0, 1)
    tilt = 1.8 * np.sin(np.pi * s) ** 2
    ee_pos = np.stack([0.05 * s, -0.08 * np.sin(np.pi * s), 0.03 * np.sin(2 * np.pi * s)], 1)
    ee_rpy = np.stack([tilt, 0.1 * np.sin(3 * np.pi * s), 0.05 * s], 1)
    glass0 = np.array([0.5, 0.0, 0.3])
    base = np.linspace([0.0, 0.0, 0.0], glass0, L)
    link_pos = (base[None] + ee_pos[:, None, :] * np.linspace(0, 1, L)[None, :, None]).astype(
        np.float32
    )
    half = tilt / 2
    glass_quat = np.stack([np.cos(half), np.sin(half), np.zeros(T), np.zeros(T)], 1)

    final_class = np.full(P, CONTAINER, dtype=np.int64)
    final_class[::8] = RIM
    final_class[4::8] = SPILLED
    leave = pour_time + np.arange(P) * 0.05
    c = np.asarray(CONTAINER_GEOM["center"])
    targets = {
        CONTAINER: lambda k: c + [0.02 * np.sin(k), 0.02 * np.cos(k), 0.01],
        RIM: lambda k: c + [0.08, 0.0, 0.08],
        SPILLED: lambda k: c + [0.2, 0.1, -0.0],
    }
    start = glass0 + rng.normal(0, 0.005, (P, 3))
    particle_pos = np.empty((T, P, 3), np.float32)
    for p in range(P):
        end = targets[int(final_class[p])](p)
        a = np.clip((time - leave[p]) / 0.4, 0, 1)[:, None]
        particle_pos[:, p] = (1 - a) * (start[p] + ee_pos) + a * end
    in_flight = time[:, None] >= leave[None, :] + 0.4
    outcomes = np.zeros((T, len(OUTCOMES)), np.int64)
    for k in range(len(OUTCOMES)):
        landed = in_flight & (final_class[None, :] == k)
        outcomes[:, k] = landed.sum(1)
    outcomes[:, GLASS] = P - outcomes[:, 1:].sum(1)
    scale_force = 0.2 / P * 9.81 * outcomes[:, CONTAINER] + 0.01 * np.sin(40 * time)
    torques = 5 * np.sin(time[:, None] * np.arange(1, 8)[None])
    joint_pos = 0.3 * np.sin(time[:, None] + np.arange(7)[None])
    accuracy = np.diff(outcomes[:, CONTAINER] / (0.6 * P), prepend=0.0)
    effort = np.mean((torques / 87.0) ** 2, 1)
    meta = {
        "control_dt": dt,
        "gravity": 9.81,
        "target_mass": 0.12,
        "liquid_mass": 0.2,
        "n_particles": P,
        "particle_mass": 0.2 / P,
        "container": CONTAINER_GEOM,
        "seed": seed,
        "source": source,
        "ee_init_pos": glass0.tolist(),
    }
    return EpisodeRecord(
        time=time,
        ee_pos=ee_pos,
        ee_rpy=ee_rpy,
        scale_force=scale_force,
        torques=torques,
        joint_pos=joint_pos,
        accuracy=accuracy,
        effort=effort,
        outcomes=outcomes,
        particle_pos=particle_pos,
        link_pos=link_pos,
        glass_quat=glass_quat,
        final_class=final_class,
        still_pouring=False,
        meta=meta,
    )


#: (candidate, w_t, w_e, label, label_class) of the fake run; ``c3`` failed and has no policy.
CANDIDATES = (
    ("c0", 4.0, 0.5, "base pour", "original"),
    ("c1", 2.0, 0.5, "fast pour", "original"),
    ("c2", 8.0, 0.5, "slow pour", "original"),
    ("c3", 4.0, 2.0, "no policy", "none"),
    ("c4", 4.0, 0.1, "mixing", "other"),
)


def make_run(root: Path, n_episodes: int = 2, T: int = 60, P: int = 8, n_updates: int = 5) -> Path:
    """Write a small run store under ``root / "run"`` (the layout of
    :mod:`evorew.search.store`); returns it."""
    run = Path(root) / "run"
    run.mkdir(parents=True)
    config = {
        "format_version": 1,
        "mode": "grid",
        "created": "2026-12-13T09:00:00+00:00",
        "versions": {"evorew": "0.1.0"},
        "config": {
            "baseline": {"w_a": 10.0, "w_t": 4.0, "w_e": 0.5},
            "sigma_t": 2.0,
            "sigma_e": 0.4,
            "grid_z": [-1.0, 0.0, 1.0],
            "eval_episodes": n_episodes,
        },
    }
    (run / "run.json").write_text(json.dumps(config))
    rows = []
    for k, (cid, w_t, w_e, label, klass) in enumerate(CANDIDATES):
        failed = klass == "none"
        ttt = {"fast pour": 5.4, "slow pour": 7.6, "base pour": 6.3}.get(label, float("nan"))
        rows.append(
            dict(
                candidate=cid,
                w_a=10.0,
                w_t=w_t,
                w_e=w_e,
                seed=k,
                parent="",
                generation=0,
                grid_i=k % 5,
                grid_j=k // 5,
                status="done",
                reason="",
                train_env_steps=1000,
                train_seconds=12.5 + k,
                eval_seconds=1.5,
                final_return=3.0 - k,
                poured_mean=0.0 if failed else 0.6,
                spilled_mean=0.05,
                time_to_target_mean=ttt,
                label=label,
                label_class=klass,
                label_agreement=0.9,
                label_explanation=f"{label} because of synthetic data",
            )
        )
        cdir = run / "candidates" / cid
        cdir.mkdir(parents=True)
        upd = np.arange(n_updates)
        pd.DataFrame(
            dict(
                update=upd,
                env_steps=(upd + 1) * 200,
                **{"return": np.log1p(upd) + k},
                accuracy=upd / n_updates,
                time_discount=np.exp(-upd / 3),
                effort=0.1 / (1 + upd),
                poured_fraction=upd / n_updates * 0.6,
                spilled_fraction=0.01 * upd,
                wall_s=upd * 0.5,
            )
        ).to_parquet(cdir / "metrics.parquet")
        for e in range(n_episodes):
            rec = make_record(
                T=T, P=P, seed=10 * k + e, pour_time=0.2 + 0.1 * k, source=f"policy:{cid}"
            )
            rec.save(cdir / "episodes" / f"episode_{e:03d}.npz")
    pd.DataFrame(rows).to_parquet(run / "candidates.parquet")
    return run
