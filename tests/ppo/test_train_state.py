"""A training run killed between updates goes on where it stopped, to the same result
(``train_population(state_file=...)``, :mod:`evorew.ppo.train_state`)."""

import dataclasses

import numpy as np
import pytest

from evorew.ppo import train_population
from evorew.ppo import train_state as ts_lib
from evorew.ppo.acting import per_sim_seeds
from tests.ppo.ppo_toy_env import PointMassEnv
from tests.ppo.test_train import TIMING, TINY

W = np.array([[1.0, 4.0, 0.0], [1.0, 4.0, 0.5]])
# 20-step episodes and 10-step rollouts: every simulation starts an episode after every 2nd
# update (1, 3, 5, 7); 8 updates in all; keep="best" so that the kept policy is restored too
CONFIG = dataclasses.replace(
    TINY, rollout_steps=10, total_env_steps=8 * 4 * 10, keep="best", keep_window=2
)


class RestartableEnv(PointMassEnv):
    """The point mass, counting its episodes, with ``episode_start`` and ``restart``: each
    simulation draws its episodes from its own generator in turn, so its k-th episode is its
    generator's k-th draw."""

    def reset(self, seed):
        self._seed = seed
        self.episode_count = np.zeros(self.num_envs, np.int64)
        return super().reset(seed)

    def _new(self, idx):
        super()._new(idx)
        self.episode_count[idx] += 1

    def episode_start(self):
        return self.episode_count.copy() if (self.t == 0).all() else None

    def restart(self, counts):
        self.reset(self._seed)
        for i, k in enumerate(counts):
            for _ in range(int(k) - 1):
                self._new(np.array([i]))
        return self._obs()


class Killed(Exception):
    pass


def _train(path=None, kill_after=None, make=RestartableEnv, weights=W):
    seen = []

    def callback(rows):
        seen.append(rows[0]["update"])
        if kill_after is not None and rows[0]["update"] == kill_after:
            raise Killed

    res = train_population(
        lambda n, s: make(n, s),
        weights,
        [0, 1],
        CONFIG,
        callback=callback,
        progress=False,
        state_file=path,
    )
    return res, seen


@pytest.fixture(scope="module")
def straight():
    return _train()[0]


def _same(a, b):
    assert a.checkpoints == b.checkpoints
    assert a.metrics.drop(columns=TIMING).equals(b.metrics.drop(columns=TIMING))


def test_a_run_killed_mid_training_resumes_from_its_last_episode_start(tmp_path, straight):
    path = tmp_path / "state.npz"
    with pytest.raises(Killed):
        _train(path, kill_after=4)  # saved after updates 1 and 3; killed after 4
    assert path.exists()
    res, seen = _train(path)
    assert seen == [4, 5, 6, 7]  # update 4 is trained again, from the state after update 3
    _same(res, straight)
    assert len(res.metrics) == 2 * CONFIG.num_updates


def test_a_run_killed_after_its_last_update_only_hands_back(tmp_path, straight):
    path = tmp_path / "state.npz"
    with pytest.raises(Killed):
        _train(path, kill_after=CONFIG.num_updates - 1)  # the last update's state is written first
    res, seen = _train(path)
    assert seen == []
    _same(res, straight)


def test_the_state_file_changes_nothing(tmp_path, straight):
    res, _ = _train(tmp_path / "state.npz")
    _same(res, straight)


@pytest.mark.parametrize("damage", ["truncate", "other_run", "foreign"])
def test_an_unusable_state_is_set_aside_and_the_run_trains_from_the_start(
    tmp_path, straight, damage
):
    path = tmp_path / "state.npz"
    if damage == "other_run":
        with pytest.raises(Killed):
            _train(path, kill_after=4, weights=W * [1.0, 2.0, 1.0])
    else:
        with pytest.raises(Killed):
            _train(path, kill_after=4)
        if damage == "truncate":
            path.write_bytes(path.read_bytes()[:200])
        else:
            np.savez(path, x=np.zeros(3))
    with pytest.warns(ts_lib.TrainStateWarning, match="training from the first update"):
        res, seen = _train(path)
    assert seen == list(range(CONFIG.num_updates))
    _same(res, straight)
    assert (tmp_path / "state.npz.unusable").exists()


def test_an_env_that_no_longer_restarts_to_the_saved_observations_is_caught(tmp_path, straight):
    path = tmp_path / "state.npz"
    with pytest.raises(Killed):
        _train(path, kill_after=4)

    class Changed(RestartableEnv):  # the task's code changed: its episodes are drawn otherwise
        def restart(self, counts):
            obs = super().restart(counts)
            return obs + 1e-3

    with pytest.warns(ts_lib.TrainStateWarning, match="does not give the saved observations"):
        res, seen = _train(path, make=Changed)
    assert seen == list(range(CONFIG.num_updates))
    _same(res, straight)


def test_an_env_that_cannot_restart_is_refused(tmp_path):
    with pytest.raises(ValueError, match="episode_start"):
        _train(tmp_path / "state.npz", make=PointMassEnv)


def test_restartable_toy_env_matches_its_own_resets():
    # the test env's restart is what the tests above lean on: check it against stepping
    a, b = RestartableEnv(3, per_sim_seeds(7, 3)), RestartableEnv(3, per_sim_seeds(7, 3))
    for _ in range(2 * a.episode_steps):
        obs, *_ = a.step(np.zeros((3, 2)))
    np.testing.assert_array_equal(b.restart(a.episode_start()), obs)


@pytest.mark.slow
def test_batch_env_restart_is_the_state_an_automatic_reset_leaves():
    from evorew.pour.batch import BatchEnv
    from evorew.pour.config import TaskConfig

    cfg = TaskConfig(episode_seconds=1.2)
    seeds = np.array([3, 5, 7])
    a = BatchEnv(3, seeds, cfg)
    act = np.random.default_rng(0).uniform(-1, 1, (3 * cfg.episode_steps, 3, a.act_dim))
    assert a.episode_start() is not None  # after the reset
    for t in range(2 * cfg.episode_steps):
        obs, *_ = a.step(act[t])
        at_start = (t + 1) % cfg.episode_steps == 0
        assert (a.episode_start() is not None) == at_start
    counts = a.episode_start()
    np.testing.assert_array_equal(counts, [3, 3, 3])
    b = BatchEnv(3, seeds, cfg)
    np.testing.assert_array_equal(b.restart(counts), obs)
    np.testing.assert_array_equal(b.critic_state(), a.critic_state())
    for t in range(2 * cfg.episode_steps, 3 * cfg.episode_steps):  # the next episode, bit for bit
        oa, ta, *_ = a.step(act[t])
        ob, tb, *_ = b.step(act[t])
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ta, tb)
    with pytest.raises(ValueError, match="counts from 1"):
        b.restart(np.zeros(3, np.int64))
    with pytest.raises(ValueError, match="3 integers"):
        b.restart(np.ones(2, np.int64))
