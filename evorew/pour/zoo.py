"""Scripted reference behaviours: a skill zoo with the paper's behaviours, made on purpose.

Each behaviour is a parameterised Cartesian script for the glass (position offset, tilt towards
the container, shaking, sweeping, twisting) executed through differential IK
(:func:`~evorew.pour.kinematics.ik_step`) and the joint servos (``action_mode="joint_delta"``).
They are the ground truth for automatic labelling and a physics check of the task: base pour
reaches the target with little spill, fast reaches it sooner than slow, rim pour lands liquid on
the rim band, watering spreads liquid wide, no policy pours almost nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evorew.pour.actions import home_frame
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import EpisodeRecord
from evorew.pour.evaluate import rollout
from evorew.pour.kinematics import ik_step, rot_axis, rot_z

BEHAVIOURS = ("base_pour", "fast_pour", "slow_pour", "rim_pour", "mixing", "watering", "no_policy")
TRUE_LABEL = {
    "base_pour": "base pour",
    "fast_pour": "fast pour",
    "slow_pour": "slow pour",
    "rim_pour": "rim cleaning",
    "mixing": "mixing",
    "watering": "watering",
    "no_policy": "no policy",
}

#: Parameter ranges (uniform) per behaviour. Units: rad, rad/s, m, Hz, s.
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "base_pour": {
        "omega": (0.55, 0.65),
        "tilt": (1.8, 1.9),
        "dx": (0.0, 0.02),
        "stop": (0.55, 0.65),
    },
    "fast_pour": {
        "omega": (1.6, 1.8),
        "tilt": (1.9, 2.0),
        "dx": (0.0, 0.02),
        "stop": (0.35, 0.45),
    },
    "slow_pour": {
        "omega": (0.25, 0.3),
        "tilt": (1.7, 1.8),
        "dx": (0.0, 0.02),
        "stop": (0.72, 0.8),
    },
    "rim_pour": {
        "omega": (0.6, 1.0),
        "tilt": (1.8, 2.0),
        "dx": (-0.08, -0.07),
        "trace_amp": (0.03, 0.05),
        "trace_hz": (0.3, 0.5),
    },
    "mixing": {
        "omega": (0.8, 1.2),
        "tilt": (1.6, 1.75),
        "dx": (0.02, 0.035),
        "stop": (0.7, 0.8),
        "shake_hz": (2.5, 4.5),
        "shake_amp": (0.02, 0.035),
    },
    "watering": {
        "omega": (1.0, 1.6),
        "tilt": (1.9, 2.3),
        "dx": (-0.02, 0.0),
        "sweep_amp": (0.18, 0.25),
        "sweep_hz": (0.3, 0.5),
        "twist": (0.3, 0.6),
    },
    "no_policy": {"wander": (0.02, 0.06), "wander_hz": (0.2, 0.6), "tilt": (0.0, 0.35)},
}
#: Pours tilt back once the scale's display (the filtered reading a policy observes, in
#: target masses) reaches the script's ``stop``; the stream in the air and still leaving while
#: the glass turns back makes up the rest. Scripts read nothing a policy cannot observe.
#: Seconds to move the glass to its pouring offset before tilting.
APPROACH = 0.6
#: Tilt-back speed once the target is reached, rad/s (just inside the wrist's 2.61 rad/s limit).
RETURN_RATE = 2.5


def variants(behaviour: str, n: int, seed: int) -> list[dict]:
    """``n`` distinct parameter sets of ``behaviour``, drawn uniformly from :data:`RANGES`."""
    if behaviour not in RANGES:
        raise ValueError(f"unknown behaviour {behaviour!r}; choose from {BEHAVIOURS}")
    rng = np.random.default_rng([seed, BEHAVIOURS.index(behaviour)])
    return [
        {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in RANGES[behaviour].items()}
        for _ in range(n)
    ]


@dataclasses.dataclass
class _Script:
    behaviour: str
    p: dict
    tilt_now: float = 0.0
    returning: bool = False


def _pose(
    s: _Script,
    t: float,
    poured: float,
    dt: float,
    pos0: np.ndarray,
    mat0: np.ndarray,
    axis: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Desired glass pose of script ``s`` at time ``t`` given the scale's display (in units of
    the target); ``axis`` is the tipping axis (the flange axis at the start)."""
    p, b = s.p, s.behaviour

    def _tilt(angle: float) -> np.ndarray:
        # towards the container: joint 7 turning down rolls the glass about the flange axis
        return rot_axis(axis, -angle)

    ramp = min(1.0, t / APPROACH)
    if b == "no_policy":
        w = 2 * np.pi * p["wander_hz"]
        off = p["wander"] * np.array(
            [np.sin(w * t), np.sin(0.7 * w * t + 1.0), 0.5 * np.sin(1.3 * w * t + 2.0)]
        )
        tilt = p["tilt"] * np.sin(0.5 * w * t) ** 2
        return pos0 + off, _tilt(tilt) @ mat0
    off = np.array([p["dx"] * ramp, 0.0, 0.0])
    if t > APPROACH:
        if "stop" in p and poured >= p["stop"]:
            s.returning = True
        rate = p["omega"] * dt
        s.tilt_now = (
            max(0.0, s.tilt_now - RETURN_RATE * dt)
            if s.returning
            else min(p["tilt"], s.tilt_now + rate)
        )
    yaw = 0.0
    if b == "rim_pour" and t > APPROACH:
        # trace the lip along the container's near wall, pouring onto its top edge
        off = off + np.array(
            [0.0, p["trace_amp"] * np.sin(2 * np.pi * p["trace_hz"] * (t - APPROACH)), 0.0]
        )
    if b == "mixing" and t > APPROACH:
        off = off + p["shake_amp"] * np.array(
            [
                np.sin(2 * np.pi * p["shake_hz"] * (t - APPROACH)),
                0.0,
                0.5 * np.cos(2 * np.pi * p["shake_hz"] * (t - APPROACH)),
            ]
        )
    if b == "watering" and t > APPROACH:
        ph = 2 * np.pi * p["sweep_hz"] * (t - APPROACH)
        off = off + np.array(
            [0.5 * p["sweep_amp"] * (1 - np.cos(ph)), -p["sweep_amp"] * np.sin(ph), 0.0]
        )
        yaw = p["twist"] * np.sin(ph)
    return pos0 + off, rot_z(yaw) @ _tilt(s.tilt_now) @ mat0


def script_controller(behaviours: list[str], params: list[dict]):
    """A controller for :func:`~evorew.pour.evaluate.rollout` running one script per simulation."""
    scripts = [_Script(b, dict(p)) for b, p in zip(behaviours, params)]
    state: dict = {}

    def control(env: BatchEnv, obs: np.ndarray) -> np.ndarray:
        if "pose0" not in state:
            state.update(pose0=env.glass_pose(), axis=home_frame()[2])
        (pos0, mat0), axis = state["pose0"], state["axis"]
        t = float(env.steps[0] + 1) * env.control_dt
        poured = env.scale_display
        poses = [
            _pose(s, t, float(poured[i]), env.control_dt, pos0[i], mat0[i], axis)
            for i, s in enumerate(scripts)
        ]
        pos = np.stack([p for p, _ in poses])
        mat = np.stack([m for _, m in poses])
        env.set_joint_targets(ik_step(env.target_q, pos, mat))
        return np.zeros((env.num_envs, env.act_dim))

    return control


def zoo_config(config: TaskConfig | None = None) -> TaskConfig:
    """The task config the scripts run in: ``config`` with joint-servo actions, starting upright
    (each script's tilt profile is part of its behaviour)."""
    return dataclasses.replace(config or TaskConfig(), action_mode="joint_delta", init_tilt=0.0)


def run_scripts(
    behaviours: list[str], params: list[dict], seed: int, config: TaskConfig | None = None
) -> list[EpisodeRecord]:
    """Run scripted behaviours side by side (one simulation each) and record them."""
    for b in behaviours:
        if b not in RANGES:
            raise ValueError(f"unknown behaviour {b!r}; choose from {BEHAVIOURS}")
    env = BatchEnv(len(behaviours), seed=seed, config=zoo_config(config), autoreset=False)
    extra = [
        {"behaviour": b, "true_label": TRUE_LABEL[b], "params": p}
        for b, p in zip(behaviours, params)
    ]
    return rollout(
        env, script_controller(behaviours, params), seed, [f"script:{b}" for b in behaviours], extra
    )


def run_script(
    behaviour: str, params: dict, seed: int, config: TaskConfig | None = None
) -> EpisodeRecord:
    """One scripted episode."""
    return run_scripts([behaviour], [params], seed, config)[0]


def zoo_records(
    n_per_behaviour: int,
    seed: int,
    config: TaskConfig | None = None,
    behaviours: tuple[str, ...] = BEHAVIOURS,
) -> list[tuple[str, dict, EpisodeRecord]]:
    """``n_per_behaviour`` distinct variants of every behaviour: (behaviour, params, record)."""
    names, params = [], []
    for b in behaviours:
        for p in variants(b, n_per_behaviour, seed):
            names.append(b)
            params.append(p)
    records = run_scripts(names, params, seed, config)
    return list(zip(names, params, records))
