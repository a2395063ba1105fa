"""Forward kinematics, Jacobian and differential inverse kinematics of the glass, vectorised.

The same modified-DH chain that :mod:`evorew.pour.robot` builds in MJCF (link ``i`` at
``TransX(a) RotX(alpha) TransZ(d)`` from its parent, joint ``i`` about the new z axis), then the
flange and the glass held on it (:data:`evorew.pour.scene.GLASS_IN_FLANGE_POS` / ``_QUAT``), in
numpy over ``N`` configurations at once. Tests check it against MuJoCo's own kinematics.

:func:`ik_step` is one damped-least-squares resolved-rate step with a null-space pull towards the
home posture: scripted behaviours and the ``glass_pose`` action mode both move joint targets
with it, and the joint servos track them.
"""

from __future__ import annotations

import numpy as np

from evorew.pour import robot, scene

#: Damping of the least-squares solve (m^2 / rad^2 scale).
DAMPING = 1e-3
#: Gain of the null-space pull towards the home posture, per step.
NULLSPACE_GAIN = 0.05
#: Joint targets stay this far (rad) inside the joint limits.
JOINT_MARGIN = 0.05


def rot_axis(axis: np.ndarray, angle) -> np.ndarray:
    """Rotation(s) by ``angle`` (scalar or [N]) about the unit vector(s) ``axis`` ([3] or
    [N, 3]), Rodrigues' formula; [3, 3] or [N, 3, 3]."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    a = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    a, th = np.broadcast_arrays(a, angle[..., None])
    th = th[..., 0]
    k = np.zeros((*a.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -a[..., 2], a[..., 1], -a[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    s, c = np.sin(th)[..., None, None], np.cos(th)[..., None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def rot_x(angle) -> np.ndarray:
    return rot_axis([1.0, 0.0, 0.0], angle)


def rot_y(angle) -> np.ndarray:
    return rot_axis([0.0, 1.0, 0.0], angle)


def rot_z(angle) -> np.ndarray:
    return rot_axis([0.0, 0.0, 1.0], angle)


def _quat_to_mat(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


#: Fixed transform of each link body from its parent: (rotation [3, 3], translation [3]).
_LINKS = [(rot_x(al), np.array(robot.dh_pose(a, d, al)[0])) for a, d, al in robot.DH]
_GLASS_R = _quat_to_mat(scene.GLASS_IN_FLANGE_QUAT)
_GLASS_P = np.array(scene.GLASS_IN_FLANGE_POS) + np.array([0.0, 0.0, robot.FLANGE_D])


def glass_pose(q: np.ndarray, jacobian: bool = False):
    """Glass centre position [N, 3] and orientation [N, 3, 3] for joint angles ``q`` [N, 7];
    with ``jacobian``, also the geometric Jacobian [N, 6, 7] (linear rows, then angular)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    n = len(q)
    rot = np.tile(np.eye(3), (n, 1, 1))
    pos = np.zeros((n, 3))
    axes, origins = [], []
    for i, (r_fixed, p_fixed) in enumerate(_LINKS):
        pos = pos + rot @ p_fixed
        rot = rot @ r_fixed
        axes.append(rot[:, :, 2])
        origins.append(pos)
        c, s = np.cos(q[:, i]), np.sin(q[:, i])
        rz = np.zeros((n, 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
        rot = rot @ rz
    gpos = pos + rot @ _GLASS_P
    gmat = rot @ _GLASS_R
    if not jacobian:
        return gpos, gmat
    z = np.stack(axes, axis=-1)  # [N, 3, 7]
    o = np.stack(origins, axis=-1)
    lin = np.cross(z, gpos[:, :, None] - o, axis=1)
    return gpos, gmat, np.concatenate([lin, z], axis=1)


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation vector [N, 3] (world frame) that turns ``current`` [N, 3, 3] into ``target``."""
    err = target @ np.swapaxes(current, -1, -2)
    vee = 0.5 * np.stack(
        [err[:, 2, 1] - err[:, 1, 2], err[:, 0, 2] - err[:, 2, 0], err[:, 1, 0] - err[:, 0, 1]],
        axis=-1,
    )
    s = np.linalg.norm(vee, axis=-1)
    c = 0.5 * (np.trace(err, axis1=1, axis2=2) - 1.0)
    angle = np.arctan2(s, c)
    scale = np.where(s > 1e-9, angle / np.maximum(s, 1e-12), 1.0)
    return vee * scale[:, None]


def ik_step(
    q: np.ndarray, target_pos: np.ndarray, target_mat: np.ndarray, iters: int = 2
) -> np.ndarray:
    """Joint targets [N, 7] moved from ``q`` towards the glass poses ``target_pos`` [N, 3] and
    ``target_mat`` [N, 3, 3]: ``iters`` damped-least-squares steps, each with a null-space pull
    to :data:`robot.Q_HOME`, clipped :data:`JOINT_MARGIN` inside the joint limits."""
    q = np.array(q, dtype=np.float64)
    eye6, eye7 = np.eye(6), np.eye(7)
    for _ in range(iters):
        pos, mat, jac = glass_pose(q, jacobian=True)
        err = np.concatenate([target_pos - pos, rotation_error(target_mat, mat)], axis=-1)
        jt = np.swapaxes(jac, 1, 2)
        jjt = jac @ jt + DAMPING * eye6
        dq = (jt @ np.linalg.solve(jjt, err[..., None]))[..., 0]
        null = eye7 - jt @ np.linalg.solve(jjt, jac)
        dq += (null @ (NULLSPACE_GAIN * (robot.Q_HOME - q))[..., None])[..., 0]
        q = np.clip(q + dq, robot.Q_MIN + JOINT_MARGIN, robot.Q_MAX - JOINT_MARGIN)
    return q
