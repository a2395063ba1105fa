"""The dm_env and Gymnasium interfaces."""

import unittest

import numpy as np
import pytest
from dm_env import test_utils

from evorew.pour import task
from evorew.pour.config import TaskConfig
from evorew.pour.gym_env import ENV_ID, PourEnv, register

SMALL = TaskConfig(n_particles=6, episode_seconds=0.5)


class TestDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return task.load(SMALL, seed=0)


def test_dm_env_reward_is_the_paper_formula():
    env = task.load(SMALL, seed=1)
    env.reset()
    ts = env.step(np.full(env.action_spec().shape, 0.5))
    m = env.task.last
    w = env.task.weights
    want = np.exp(-m.time[0] / w.w_t) * w.w_a * m.accuracy[0] - w.w_e * m.effort[0]
    assert ts.reward == pytest.approx(want)
    assert m.effort[0] > 0


def test_dm_env_pours_a_stream_that_lands():
    """The dm_env task runs the same liquid as the batched env: tipped, the glass releases
    spheres, and they collide (they end above the floor, not fallen through it)."""
    env = task.load(TaskConfig(n_particles=6, episode_seconds=2.0, init_tilt=1.5), seed=0)
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.full(env.action_spec().shape, 0.3))
    m, pos = env.task.last, env.physics.data.qpos[env.task._layout.particle_qpos]
    assert m.counts[0, 0] < 6, "the tipped glass must pour"
    assert (pos[:, 2] > 0.0).all(), "released spheres must collide with the world"


def test_gymnasium_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = PourEnv(SMALL)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    obs2, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, obs2)
    truncated = False
    steps = 0
    while not truncated:
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
    assert steps == SMALL.episode_steps and {"accuracy", "effort", "time"} <= set(info)


def test_gymnasium_registration():
    import gymnasium as gym

    register()
    env = gym.make(ENV_ID, config=SMALL)
    assert env.observation_space.shape == (26 + 6,)  # the base layout and the glass command
