"""Vectorised kinematics against MuJoCo's, differential IK, and the glass-pose action mode."""

import mujoco
import numpy as np
import pytest

from evorew.pour import actions, kinematics, robot, scene
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig


def test_forward_kinematics_and_jacobian_match_mujoco():
    model, lay, _ = scene.compile_scene(TaskConfig(n_particles=2))
    data = mujoco.MjData(model)
    q = np.random.default_rng(0).uniform(robot.Q_MIN, robot.Q_MAX, (8, 7))
    pos, mat, jac = kinematics.glass_pose(q, jacobian=True)
    for i in range(len(q)):
        data.qpos[lay.arm_qpos] = q[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, lay.glass_site)
        np.testing.assert_allclose(pos[i], data.site_xpos[lay.glass_site], atol=1e-12)
        np.testing.assert_allclose(mat[i].ravel(), data.site_xmat[lay.glass_site], atol=1e-12)
        want = np.vstack([jp[:, lay.arm_dof], jr[:, lay.arm_dof]])
        np.testing.assert_allclose(jac[i], want, atol=1e-12)


def test_rotation_error_is_the_rotation_vector():
    axis = np.array([[0.0, 0.6, 0.8]])
    err = kinematics.rotation_error(kinematics.rot_axis(axis, np.array([0.7])), np.eye(3)[None])
    np.testing.assert_allclose(err, 0.7 * axis, atol=1e-12)


def test_ik_reaches_a_nearby_glass_pose():
    pos0, mat0 = kinematics.glass_pose(robot.Q_HOME[None])
    target_pos = pos0 + [0.05, -0.03, 0.02]
    target_mat = kinematics.rot_x(np.array([0.4])) @ mat0
    q = robot.Q_HOME[None].copy()
    for _ in range(30):
        q = kinematics.ik_step(q, target_pos, target_mat)
    pos, mat = kinematics.glass_pose(q)
    np.testing.assert_allclose(pos, target_pos, atol=1e-4)
    assert np.linalg.norm(kinematics.rotation_error(target_mat, mat)) < 1e-3


def test_glass_pose_actions_map_to_the_pose_range_and_are_rate_limited():
    cfg = TaskConfig(pose_filter_s=0.0)
    q = np.tile(robot.Q_HOME, (2, 1))
    cmd = actions.initial_command(q, cfg)
    lo, hi = actions.pose_limits(cfg)
    act = np.array([[1.0, -1.0, 0.0, 1.0, 0.0, 0.0], [0.0] * 6])
    dt = cfg.control_dt
    actions.action_to_ctrl(act, cmd, cfg, dt)
    assert cmd.pose[0, 0] == pytest.approx(cfg.pose_speed * dt)
    assert cmd.pose[0, 1] == pytest.approx(-cfg.pose_speed * dt)
    assert cmd.pose[0, 3] == pytest.approx(cfg.pose_turn_rate * dt)
    for _ in range(400):
        actions.action_to_ctrl(act, cmd, cfg, dt)
    np.testing.assert_allclose(cmd.pose[0], [hi[0], lo[1], 0.0, hi[3], 0.0, 0.0])
    assert cmd.pose[1, 3] == pytest.approx((lo[3] + hi[3]) / 2), "action 0 is mid-range"
    np.testing.assert_allclose(
        actions.action_from_pose(actions.pose_from_action(act, cfg), cfg), act, atol=1e-12
    )


def test_an_action_of_zero_can_mean_the_home_pose():
    cfg = TaskConfig(pose_zero="home")
    act = np.array([[0.0] * 6, [1.0, -1.0, 0.5, -0.5, 0.25, 1.0]])
    pose = actions.pose_from_action(act, cfg)
    np.testing.assert_array_equal(pose[0], 0.0)
    lo, hi = actions.pose_limits(cfg)
    assert pose[1, 0] == hi[0] and pose[1, 1] == lo[1] and pose[1, 3] == pytest.approx(0.5 * lo[3])
    np.testing.assert_allclose(actions.action_from_pose(pose, cfg), act, atol=1e-12)
    with pytest.raises(ValueError, match="pose_zero"):
        TaskConfig(pose_zero="upright")


def test_the_tilt_action_tips_the_glass_towards_the_container():
    env = BatchEnv(1, seed=0, config=TaskConfig(episode_seconds=2.0), autoreset=False)
    pos0, mat0 = env.glass_pose()
    pose = np.zeros((1, 6))
    pose[0, 3] = 1.1
    act = actions.action_from_pose(pose, env.config)
    for _ in range(60):
        env.step(act)
    _, mat = env.glass_pose()
    axis = mat[0][:, 2]  # the glass axis leans towards the container (world +x)
    towards = env.layout.container_centre[:2] - pos0[0, :2]
    assert axis[:2] @ towards / np.linalg.norm(towards) > 0.8
    assert np.arccos(axis[2]) == pytest.approx(1.1, abs=0.1)
