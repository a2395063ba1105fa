"""Run controllers (policies or scripts) in the batched environment and produce EpisodeRecords.

Every evaluator goes through :func:`rollout`: it steps a :class:`~evorew.pour.batch.BatchEnv` with
one episode per simulation and samples the state after every control step into one
:class:`~evorew.pour.episode.EpisodeRecord` per episode. The measurements come from the env's
single measurement function; nothing is recomputed here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from evorew.pour import robot
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import GLASS, EpisodeRecord
from evorew.pour.measure import GRAVITY
from evorew.versions import library_versions

#: An episode is still pouring if the glass lost a particle in this final window (s) ...
STILL_POURING_WINDOW = 0.5
#: ... or a particle outside the glass moves faster than this at the end (m/s).
SETTLED_SPEED = 0.15

#: A controller maps (env, observation [N, obs_dim]) to actions [N, A]; scripted ones may also
#: set joint targets on the env directly and return zeros.
Controller = Callable[[BatchEnv, np.ndarray], np.ndarray]


def rpy_from_mat(mat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [..., 3] of rotations [..., 3, 3]: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll = np.arctan2(mat[..., 2, 1], mat[..., 2, 2])
    pitch = -np.arcsin(np.clip(mat[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(mat[..., 1, 0], mat[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def continuous_rpy(rpy: np.ndarray) -> np.ndarray:
    """Make a [T, 3] roll-pitch-yaw trajectory continuous.

    Every rotation has two roll-pitch-yaw triples, (r, p, y) and (r + pi, pi - p, y + pi); the
    principal one jumps by pi in roll and yaw when a glass tips past upside down. Step by step,
    pick the triple (unwrapped by 2 pi) nearest the previous one, so a pour that keeps tipping
    reads as roll growing past 180 degrees, not as a sudden twist.
    """
    out = np.empty_like(rpy)
    out[0] = rpy[0]
    for t in range(1, len(rpy)):
        r, p, y = rpy[t]
        best = None
        for cand in ((r, p, y), (r + np.pi, np.pi - p, y + np.pi)):
            c = np.asarray(cand)
            c = c - 2 * np.pi * np.round((c - out[t - 1]) / (2 * np.pi))
            d = np.abs(c - out[t - 1]).sum()
            if best is None or d < best[0]:
                best = (d, c)
        out[t] = best[1]
    return out


#: The per-step columns a rollout samples (``[N, T, ...]`` once stacked).
COLUMNS = (
    "ee_pos",
    "glass_mat",
    "scale_force",
    "torques",
    "joint_pos",
    "accuracy",
    "effort",
    "outcomes",
    "particle_pos",
    "link_pos",
    "classes",
)


def rollout(
    env: BatchEnv,
    controller: Controller,
    seed: int,
    sources: list[str],
    extra_meta: list[dict] | None = None,
) -> list[EpisodeRecord]:
    """Run one full episode in each of the env's simulations and record them.

    Args:
      env: a BatchEnv built with ``autoreset=False``.
      controller: see :data:`Controller`.
      seed: reset seed (the per-episode initial poses and drawn liquids derive from it).
      sources: [N] provenance of each episode, e.g. ``"policy:g03-s1"`` or ``"script:base_pour"``.
      extra_meta: [N] dicts merged into each record's ``meta``.
    """
    if env.autoreset:
        raise ValueError("rollout needs a BatchEnv with autoreset=False")
    n = env.num_envs
    if len(sources) != n:
        raise ValueError(f"need one source per simulation ({n}), got {len(sources)}")
    obs = env.reset(seed)
    gpos0, gmat0 = env.glass_pose()
    cols: dict[str, list] = {k: [] for k in COLUMNS}
    warnings: list[list[str]] = [[] for _ in range(n)]
    over_speed = np.zeros((n, 7))  # the largest |qdot| / velocity limit seen per joint
    for k in range(env.config.episode_steps):
        obs, _, _, info = env.step(controller(env, obs))
        for i in np.flatnonzero(info["diverged"]):
            warnings[i].append(
                f"physics diverged at t={(k + 1) * env.control_dt:.2f} s; the simulation was reset"
            )
            env.reset_sims(np.array([i]))
        _sample(env, gpos0, cols)
        speed = np.abs(env.sim.qvel[:, env.layout.arm_dof]) / robot.QD_MAX
        over_speed = np.maximum(over_speed, speed)
    for i, j in zip(*np.nonzero(over_speed > 1.0)):
        # MuJoCo does not enforce the Panda's joint velocity limits; the record says so
        warnings[i].append(
            f"joint {j + 1} exceeded its velocity limit ({over_speed[i, j]:.2f} x "
            f"{robot.QD_MAX[j]} rad/s)"
        )
    arr = {k: np.stack(v, axis=1) for k, v in cols.items()}  # [N, T, ...]
    still = _still_pouring(env, arr)
    meta = _meta(env, seed, sources, gpos0, extra_meta)
    return [_record(arr, i, gmat0[i], still[i], warnings[i], meta[i]) for i in range(n)]


def _sample(env: BatchEnv, gpos0: np.ndarray, cols: dict[str, list]) -> None:
    """Append the state after this control step to the per-step columns."""
    m, lay = env.last, env.layout
    gpos, gmat = env.glass_pose()
    cols["ee_pos"].append(gpos - gpos0)
    cols["glass_mat"].append(gmat)
    cols["scale_force"].append(m.scale_force)
    cols["torques"].append(env.sim.actuator_force[:, :7].copy())
    cols["joint_pos"].append(env.sim.qpos[:, lay.arm_qpos].copy())
    cols["accuracy"].append(m.accuracy)
    cols["effort"].append(m.effort)
    cols["outcomes"].append(m.counts)
    cols["particle_pos"].append(env.particle_pos().astype(np.float32))
    cols["link_pos"].append(env.sim.xpos[:, lay.link_bodies].astype(np.float32))
    cols["classes"].append(m.classes)


def _still_pouring(env: BatchEnv, arr: dict[str, np.ndarray]) -> np.ndarray:
    """[N] bool: the glass lost a particle in the closing window, or a poured one still moves."""
    speed = np.linalg.norm(env.sim.qvel[:, env.layout.particle_dof], axis=-1)  # [N, P]
    glass = arr["outcomes"][:, :, GLASS]
    # an episode shorter than the window is judged over the whole episode
    window = min(max(1, int(round(STILL_POURING_WINDOW / env.control_dt))), glass.shape[1])
    moving = ((arr["classes"][:, -1] != GLASS) & (speed > SETTLED_SPEED)).any(-1)
    return (glass[:, -window] > glass[:, -1]) | moving


def _meta(env: BatchEnv, seed: int, sources, gpos0, extra_meta) -> list[dict]:
    """Each episode's ``meta``: the task, what the episode drew, its provenance."""
    cfg = env.config
    base = {
        "control_dt": env.control_dt,
        "gravity": GRAVITY,
        "target_mass": cfg.target_mass,
        "liquid_mass": cfg.liquid_mass,
        "n_particles": cfg.n_particles,
        "particle_mass": cfg.particle_mass,
        "particle_radius": cfg.particle_radius,
        "container": env.geometry.to_meta(),
        "task": dataclasses.asdict(cfg),
        "seed": seed,
        "versions": library_versions(),
    }
    out = []
    for i in range(env.num_envs):
        drawn = env.episode_params(i)
        container = {**base["container"], "center": drawn.pop("container_centre")}
        meta = {
            **base,
            **drawn,
            "container": container,
            "episode": i,
            "source": sources[i],
            "ee_init_pos": [float(v) for v in gpos0[i]],
        }
        if extra_meta:
            meta.update(extra_meta[i])
        out.append(meta)
    return out


def _record(arr, i: int, gmat0: np.ndarray, still: bool, warnings, meta: dict) -> EpisodeRecord:
    """Episode ``i``'s record from the stacked columns."""
    # R_0^T R_t: the rotation since the start in the glass's initial frame, whose x axis is
    # the tipping axis at the home pose, so roll is the pour tilt and pitch stays away from
    # the +-90 degree gimbal lock of roll-pitch-yaw
    rel = np.einsum("ji,tjk->tik", gmat0, arr["glass_mat"][i])
    steps = arr["ee_pos"].shape[1]
    return EpisodeRecord(
        time=(np.arange(steps) + 1) * meta["control_dt"],
        ee_pos=arr["ee_pos"][i],
        ee_rpy=continuous_rpy(rpy_from_mat(rel)),
        scale_force=arr["scale_force"][i],
        torques=arr["torques"][i],
        joint_pos=arr["joint_pos"][i],
        accuracy=arr["accuracy"][i],
        effort=arr["effort"][i],
        outcomes=arr["outcomes"][i],
        particle_pos=arr["particle_pos"][i],
        link_pos=arr["link_pos"][i],
        glass_quat=_mat_to_quat(arr["glass_mat"][i]),
        final_class=arr["classes"][i, -1].astype(np.int8),
        still_pouring=bool(still),
        warnings=tuple(warnings),
        meta=meta,
    )


def _mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """[T, 3, 3] rotation matrices to [T, 4] quaternions (w, x, y, z)."""
    import mujoco

    out = np.empty((len(mat), 4))
    for t, m in enumerate(mat):
        mujoco.mju_mat2Quat(out[t], m.reshape(9))
    return out


def evaluate(
    policy: Callable[[np.ndarray], np.ndarray],
    n_episodes: int,
    seed: int,
    config: TaskConfig | None = None,
    source: str = "policy",
    threads: int = 1,
) -> list[EpisodeRecord]:
    """Run a policy (observations [N, obs_dim] -> actions [N, A]) for ``n_episodes`` episodes
    (``threads``: physics threads).

    All episodes run side by side in one batched env; episode ``i`` starts from the initial
    pose that ``seed`` gives simulation ``i``. Deterministic policies give identical records for
    the same seed.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    env = BatchEnv(n_episodes, seed=seed, config=config, autoreset=False, threads=threads)
    return rollout(env, lambda _env, obs: policy(obs), seed, [source] * n_episodes)
