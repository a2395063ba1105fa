"""The observation vector, one function of physics arrays shared by every interface.

The batched env, the dm_env task and the Gymnasium env all call :func:`observe`; its layout
(:func:`obs_layout`) is the base layout plus the controller's state, whose size is the action
mode's action size (``evorew.pour.actions.command_observation``).
"""

from __future__ import annotations

import numpy as np

from evorew.pour import robot
from evorew.pour.actions import action_dim
from evorew.pour.config import TaskConfig
from evorew.pour.measure import Geometry, Measurement

#: Observation layout without the command block: name -> size, in order.
BASE_LAYOUT = (
    ("joint_pos", 7),  # (q - mid) / half range, in [-1, 1]
    ("joint_vel", 7),  # qdot / velocity limit
    ("glass_rel_container", 3),  # glass centre minus container floor centre, / 0.2 m
    ("glass_axes", 6),  # first two columns of the glass orientation matrix
    ("fill_left", 1),  # share of the liquid still in the glass
    ("scale", 1),  # scale mass / target mass
    ("time", 1),  # time / episode length
)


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
    m: Measurement,
    fill_left: np.ndarray,
    steps: np.ndarray,
    command: np.ndarray,
    config: TaskConfig,
    geometry: Geometry,
) -> np.ndarray:
    """The observation [N, obs_dim] float32 (layout :func:`obs_layout`) from physics arrays;
    ``fill_left`` [N] is the share of the liquid still in the glass, ``command`` [N, A] the
    controller's state (``evorew.pour.actions.command_observation``)."""
    parts = (
        (q - robot.Q_MID) / robot.Q_HALF,
        qd / robot.QD_MAX,
        (gpos - geometry.container_centre) / 0.2,
        gmat[:, :, 0],
        gmat[:, :, 1],
        np.asarray(fill_left, dtype=np.float64)[:, None],
        np.clip(m.fraction, -1.0, 3.0)[:, None],
        (np.asarray(steps) / config.episode_steps)[:, None],
        command,
    )
    return np.concatenate(parts, axis=-1).astype(np.float32)
