"""The dm_env and Gymnasium interfaces."""

import unittest

import dm_env
import numpy as np
import pytest
from dm_env import test_utils

from evorew.pour import task
from evorew.pour.batch import BatchEnv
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
    m, w = env.last, env.weights
    want = np.exp(-m.time[0] / w.w_t) * w.w_a * m.accuracy[0] - w.w_e * m.effort[0]
    assert ts.reward == pytest.approx(want)
    assert m.effort[0] > 0


def test_dm_env_episode_is_the_batched_env_episode():
    """The dm_env task is a one-simulation BatchEnv: the same seed and actions give the same
    observations, terms and particles; the episode ends by truncation (discount 1) at the
    time limit."""
    cfg = TaskConfig(n_particles=6, episode_seconds=2.0, init_tilt=1.5)
    env = task.load(cfg, seed=0)
    ts = env.reset(seed=5)
    batch = BatchEnv(1, seed=5, config=cfg, backend="batch", autoreset=False)
    np.testing.assert_allclose(ts.observation["state"], batch.reset(5)[0], atol=1e-6)
    action = np.full(env.action_spec().shape, 0.3)
    steps = 0
    while not ts.last():
        ts = env.step(action)
        obs, terms, _, _ = batch.step(action[None])
        steps += 1
        assert ts.discount == 1.0
    assert steps == cfg.episode_steps and ts.step_type == dm_env.StepType.LAST
    np.testing.assert_allclose(ts.observation["state"], obs[0], atol=1e-4)
    np.testing.assert_allclose(env.terms, terms[0], atol=1e-6)
    pos = env.env.particle_pos()[0]
    np.testing.assert_allclose(pos, batch.particle_pos()[0], atol=1e-4)
    assert env.last.counts[0, 0] < 6, "the tipped glass must pour"
    assert (pos[:, 2] > 0.0).all(), "released spheres must collide with the world"
    assert env.step(action).first(), "a step after the last starts a new episode"


def test_dm_env_renders_its_simulation():
    from evorew.pour.render import Renderer

    env = task.load(SMALL, seed=0)
    env.reset()
    r = Renderer(SMALL, width=64, height=48)
    try:
        frame = r.frame_from_data(env.data)
    finally:
        r.close()
    assert frame.shape == (48, 64, 3) and frame.std() > 1.0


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
    assert env.observation_space.shape == (32 + 6,)  # the base layout and the glass command
