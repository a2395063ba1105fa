"""The observation vector, one function of physics arrays shared by every interface.

The batched env, the dm_env task and the Gymnasium env all call :func:`observe`; its layout
(:func:`obs_layout`) is the base layout plus the controller's state, whose size is the action
mode's action size (``evorew.pour.actions.command_observation``).

The policy senses what the Panda and the paper's setup sense, nothing more: joint positions,
velocities and the external joint torques (Franka's ``tau_ext_hat_filtered``: the measured
torques minus the controller's model of gravity with its configured payload, so the glass's
real weight, its liquid's slosh and inertia show in them, which is how a Panda estimates a
payload), the glass pose (forward kinematics) relative to where the container should stand,
the scale's display (low-pass filtered, with its impact transients), the commanded pose and
the time. No liquid volume, particle count, drawn liquid property or the container's drawn
displacement is observed.
"""

from __future__ import annotations

import numpy as np

from evorew.pour import robot
from evorew.pour.actions import action_dim
from evorew.pour.config import TaskConfig
from evorew.pour.measure import Geometry

#: Observation layout without the command block: name -> size, in order.
BASE_LAYOUT = (
    ("joint_pos", 7),  # (q - mid) / half range, in [-1, 1]
    ("joint_vel", 7),  # qdot / velocity limit
    ("joint_torque", 7),  # external torque estimate / (TORQUE_SCALE * torque limit)
    ("glass_rel_container", 3),  # glass centre minus the nominal container floor centre, / 0.2 m
    ("glass_axes", 6),  # first two columns of the glass orientation matrix
    ("scale", 1),  # the scale's filtered display, mass / target mass
    ("time", 1),  # time / episode length
)


#: The external torques are observed over this share of the torque limits (8.7 N m shoulder,
#: 1.2 N m wrist), clipped to +-5: the 0.2 kg liquid moves the wrist's torque by about 0.1 N m.
TORQUE_SCALE = 0.1


def obs_layout(config: TaskConfig) -> tuple[tuple[str, int], ...]:
    """The observation layout of ``config``: :data:`BASE_LAYOUT` then ``("command", A)``."""
    return (*BASE_LAYOUT, ("command", action_dim(config)))


def obs_dim(config: TaskConfig) -> int:
    return sum(n for _, n in obs_layout(config))


def observe(
    q: np.ndarray,
    qd: np.ndarray,
    gpos: np.ndarray,
    gmat: np.ndarray,
    tau_ext: np.ndarray,
    scale: np.ndarray,
    steps: np.ndarray,
    command: np.ndarray,
    config: TaskConfig,
    geometry: Geometry,
) -> np.ndarray:
    """The observation [N, obs_dim] float32 (layout :func:`obs_layout`) from physics arrays;
    ``tau_ext`` [N, 7] the external joint torques (N m), ``scale`` [N] the scale's filtered
    display in target masses, ``command`` [N, A] the controller's state
    (``evorew.pour.actions.command_observation``)."""
    parts = (
        (q - robot.Q_MID) / robot.Q_HALF,
        qd / robot.QD_MAX,
        np.clip(tau_ext / (TORQUE_SCALE * robot.TAU_MAX), -5.0, 5.0),
        (gpos - geometry.container_centre) / 0.2,
        gmat[:, :, 0],
        gmat[:, :, 1],
        np.clip(scale, -1.0, 3.0)[:, None],
        (np.asarray(steps) / config.episode_steps)[:, None],
        command,
    )
    return np.concatenate(parts, axis=-1).astype(np.float32)
