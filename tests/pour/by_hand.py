"""Particles placed by hand in a batched env's simulation 0, as if they had poured out."""

import numpy as np

from evorew.pour import props
from evorew.pour.batch import BatchEnv


def place_particles(env: BatchEnv, pos: np.ndarray) -> None:
    """Put particles ``0..K-1`` of simulation 0 at rest at world positions ``pos`` [K, 3], as
    spheres that have left the glass (contacts on, their liquid gone from the glass); the others
    stay in the glass."""
    pos = np.asarray(pos, dtype=float)
    k, lay = len(pos), env.layout
    q = env.sim.qpos.copy()
    q[0, lay.particle_qpos[:k]] = pos
    env.sim.reset(np.array([0]), q[:1], env.sim.ctrl[:1].copy())  # resets the contact bits too
    env.sim.set_contacts(
        np.zeros(k, dtype=int),
        lay.particle_geoms[:k],
        lay.particle_bodies[:k],
        props.LIQUID_CONTYPE,
        props.LIQUID_CONAFFINITY,
    )
    env.sim.body_gravcomp[0, lay.particle_bodies[:k]] = 0.0  # released: gravity on
    state = env.pourer.state
    state.active[0, :k] = True
    state.volume[0] = max(0.0, state.volume[0] - k * env.pourer.model.particle_volume)


def tilt_action(tilt: float, config) -> float:
    """The tilt component of the glass-pose action that asks for ``tilt`` rad, upright else."""
    from evorew.pour import actions

    pose = np.zeros((1, 6))
    pose[0, 3] = tilt
    return float(actions.action_from_pose(pose, config)[0, 3])
