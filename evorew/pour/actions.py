"""Action modes: how a policy's action in [-1, 1]^A becomes actuator controls.

* ``glass_pose`` (A = 6, the default): the action is a pose of the glass relative to its home
  pose: an offset of its centre (x, y, z), the tilt towards the container, a turn about the
  vertical (yaw) and a sideways roll (:func:`pose_from_action`).
  A first-order filter (``pose_filter_s``) smooths the
  asked-for pose, and the commanded pose follows it at most at
  :attr:`~evorew.pour.config.TaskConfig.pose_speed`, ``pose_turn_rate`` and, tipping back,
  ``pose_untilt_rate`` (so that per-step exploration noise neither flings nor jitters the glass,
  the pour is careful and stopping it quick), differential IK turns it into joint
  targets (:func:`evorew.pour.kinematics.ik_step`) and the joint servos track them. The effort
  term still reads the joint torques.
* ``torque`` (A = 7): joint torques over ``torque_scale`` of their limits, on top of gravity
  compensation (the paper's choice).
* ``joint_delta`` (A = 7): changes of the joint servos' targets.

The controller's state (joint targets and the commanded pose) is a :class:`Command`, advanced
by :func:`action_to_ctrl` for a batch of simulations; the batched env and the dm_env task share
it.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from evorew.pour import kinematics, robot
from evorew.pour.config import TaskConfig

#: Components of the ``glass_pose`` command, in action order.
POSE_COMPONENTS = ("x", "y", "z", "tilt", "yaw", "side")


def action_dim(config: TaskConfig) -> int:
    """Size of the action vector of ``config.action_mode``."""
    return len(POSE_COMPONENTS) if config.action_mode == "glass_pose" else 7


@dataclasses.dataclass
class Command:
    """The controller's state for N simulations.

    Attributes:
      target_q: [N, 7] joint targets of the servos (``joint_delta``, ``glass_pose``).
      pose: [N, 6] commanded glass pose in :data:`POSE_COMPONENTS` order (``glass_pose``): the
        centre's offset from home (m), tilt, yaw and side roll (rad).
      goal: [N, 6] the low-pass filtered pose the actions ask for, which ``pose`` follows at the
        rate limits (``glass_pose``).
      target_qd: [N, 7] the joint targets' velocity (``glass_pose``: the targets move within the
        Panda's joint velocity and acceleration limits, :func:`limit_joints`).
      last: [N, A] the last action, clipped to [-1, 1].
    """

    target_q: np.ndarray
    pose: np.ndarray
    goal: np.ndarray
    last: np.ndarray
    target_qd: np.ndarray

    def restart(self, ids: np.ndarray, fresh: Command) -> None:
        """Put simulations ``ids`` back to ``fresh`` (their episode restarts), every field."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[ids] = getattr(fresh, f.name)


@functools.lru_cache(maxsize=1)
def home_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The glass at the home pose: centre [3], orientation [3, 3], the tipping axis [3] (joint
    7's axis: turning about it by a negative angle tips the glass towards the container) and
    the side axis [3] (horizontal, perpendicular to the tipping axis)."""
    pos, mat = kinematics.glass_pose(robot.Q_HOME[None])
    q = robot.Q_HOME.copy()
    q[6] += 1e-4
    _, mat2 = kinematics.glass_pose(q[None])
    tip = kinematics.rotation_error(mat2, mat)[0]
    tip /= np.linalg.norm(tip)
    side = np.cross([0.0, 0.0, 1.0], tip)
    side /= np.linalg.norm(side)
    return pos[0], mat[0], tip, side


def pose_target(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Glass centre [N, 3] and orientation [N, 3, 3] of commanded poses [N, 6]."""
    pos0, mat0, tip, side = home_frame()
    rot = (
        kinematics.rot_z(pose[:, 4])
        @ kinematics.rot_axis(side, pose[:, 5])
        @ kinematics.rot_axis(tip, -pose[:, 3])
        @ mat0
    )
    return pos0 + pose[:, :3], rot


def pose_limits(config: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds [6] of the commanded pose (the action's -1 and +1)."""
    px, py, pz = config.pose_position_range
    t0, t1 = config.pose_tilt_range
    turn = config.pose_turn_range
    return np.array([-px, -py, -pz, t0, -turn, -turn]), np.array([px, py, pz, t1, turn, turn])


def pose_from_action(action: np.ndarray, config: TaskConfig) -> np.ndarray:
    """The glass pose [N, 6] an action [N, 6] in [-1, 1] asks for: -1 and +1 are the ends of
    :func:`pose_limits`; 0 is their middle (``TaskConfig.pose_zero = "mid"``: a tilt of 1.1 rad,
    near the flow threshold) or the home pose (``"home"``: upright, no offset), each component
    linear on either side of it."""
    lo, hi = pose_limits(config)
    zero = _zero(config, lo, hi)
    a = np.clip(action, -1.0, 1.0)
    return np.where(a >= 0, zero + a * (hi - zero), zero + a * (zero - lo))


def action_from_pose(pose: np.ndarray, config: TaskConfig) -> np.ndarray:
    """The action [N, 6] that asks for glass poses ``pose`` [N, 6] (the inverse of
    :func:`pose_from_action`, clipped to the pose range)."""
    lo, hi = pose_limits(config)
    zero = _zero(config, lo, hi)
    p = np.clip(pose, lo, hi)
    return np.where(p >= zero, (p - zero) / (hi - zero), (p - zero) / (zero - lo))


def _zero(config: TaskConfig, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return (lo + hi) / 2 if config.pose_zero == "mid" else np.zeros_like(lo)


def initial_command(q: np.ndarray, config: TaskConfig) -> Command:
    """The command at an episode start from joint angles ``q`` [N, 7]: hold still there."""
    pose = np.zeros((len(q), 6))
    pose[:, 3] = config.init_tilt
    last = np.zeros((len(q), action_dim(config)))
    return Command(np.array(q, dtype=np.float64), pose, pose.copy(), last, np.zeros((len(q), 7)))


def command_observation(command: Command, config: TaskConfig) -> np.ndarray:
    """[N, A] the controller's state scaled to about [-1, 1], for the observation (the rate
    limiter and the filter make it hidden state): the commanded pose (``glass_pose``), the
    joint targets (``joint_delta``) or the last action (``torque``)."""
    if config.action_mode == "glass_pose":
        lo, hi = pose_limits(config)
        return (command.pose - (lo + hi) / 2) / ((hi - lo) / 2)
    if config.action_mode == "joint_delta":
        return (command.target_q - robot.Q_MID) / robot.Q_HALF
    return command.last


def action_to_ctrl(
    action: np.ndarray, command: Command, config: TaskConfig, dt: float
) -> np.ndarray:
    """Actuator controls [N, 7] for actions [N, A] in [-1, 1]; advances ``command`` in place
    (``dt``: the control period, for the ``glass_pose`` rate limits)."""
    action = np.clip(action, -1.0, 1.0)
    command.last = action
    if config.action_mode == "torque":
        return action * config.torque_scale
    if config.action_mode == "joint_delta":
        command.target_q = np.clip(
            command.target_q + action * config.joint_delta_max, robot.Q_MIN, robot.Q_MAX
        )
        return command.target_q
    wanted = pose_from_action(action, config)
    alpha = 1.0 if config.pose_filter_s <= 0 else min(1.0, dt / config.pose_filter_s)
    command.goal = command.goal + alpha * (wanted - command.goal)
    up = np.array([config.pose_speed] * 3 + [config.pose_turn_rate] * 3) * dt
    down = up.copy()
    down[3] = config.pose_untilt_rate * dt  # tipping back, to stop the flow, may be quicker
    command.pose = command.pose + np.clip(command.goal - command.pose, -down, up)
    wanted_q = kinematics.ik_step(command.target_q, *pose_target(command.pose))
    command.target_q, command.target_qd = limit_joints(
        command.target_q, command.target_qd, wanted_q, dt
    )
    return command.target_q


def limit_joints(
    q: np.ndarray, qd: np.ndarray, wanted: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Move joint targets ``q`` [N, 7] (velocity ``qd``) towards ``wanted`` within the Panda's
    joint velocity and acceleration limits (:data:`robot.QD_MAX`, :data:`robot.QDD_MAX`).

    Time-optimal braking: the velocity asked for is the largest from which the joint can still
    stop at ``wanted`` (``sqrt(2 a_max |error|)``, at most ``v_max``, and no more than reaches it
    in one step), approached within the acceleration limit. So the servo targets never ask for
    more than the robot can do, and an abrupt command becomes the fastest motion the Panda
    makes. Returns the new ``(q, qd)``."""
    err = wanted - q
    v_max, a_max = robot.QD_MAX, robot.QDD_MAX
    brake = np.sqrt(2.0 * a_max * np.abs(err))
    v_want = np.sign(err) * np.minimum(np.minimum(v_max, brake), np.abs(err) / dt)
    qd = qd + np.clip(v_want - qd, -a_max * dt, a_max * dt)
    qd = np.clip(qd, -v_max, v_max)
    q = np.clip(q + qd * dt, robot.Q_MIN, robot.Q_MAX)
    return q, qd
