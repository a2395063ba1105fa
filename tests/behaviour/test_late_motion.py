"""``benchmarks/late_motion.py``: which observation block keeps a policy's glass moving late."""

from __future__ import annotations

import numpy as np
import pytest

from evorew.pour import actions
from evorew.pour.config import TaskConfig
from evorew.pour.observation import obs_dim
from tests.scripts import load_script


def _bench():
    return load_script("benchmarks/late_motion.py")


def test_a_held_block_keeps_its_value_from_the_start_share_on_per_simulation():
    bench, config = _bench(), TaskConfig()
    cols = bench.blocks(config)
    seen = []
    wrapped = bench.held(lambda o: seen.append(o.copy()) or o[:, :6], config, "joint_pos", 0.5)
    rng = np.random.default_rng(0)
    for t in ((0.1, 0.2), (0.5, 0.3), (0.6, 0.5), (0.7, 0.6)):
        obs = rng.normal(size=(2, obs_dim(config))).astype(np.float32)
        obs[:, cols["time"].start] = t
        wrapped(obs)
        assert np.array_equal(seen[-1][:, cols["scale"]], obs[:, cols["scale"]])  # others pass
    q = [s[:, cols["joint_pos"]] for s in seen]
    # simulation 0 reaches the share at the second step, simulation 1 at the third
    assert not np.array_equal(q[0][0], q[1][0]) and np.array_equal(q[1][0], q[3][0])
    assert not np.array_equal(q[1][1], q[2][1]) and np.array_equal(q[2][1], q[3][1])
    pol = lambda o: o  # noqa: E731
    assert bench.held(pol, config, None, 0.5) is pol
    with pytest.raises(ValueError, match="no observation block 'nope'"):
        bench.held(pol, config, "nope", 0.5)


def _clock_sway(config: TaskConfig):
    """A scripted 'policy' that plays a trajectory of its time input: the glass upright, swayed
    4.5 cm back and forth once a second, to the end; never at rest unless its clock stops."""
    clock = _bench().blocks(config)["time"].start

    def policy(obs):
        t = obs[:, clock] * config.episode_seconds
        pose = np.zeros((len(obs), 6))
        pose[:, 0] = 0.045 * np.sin(2 * np.pi * t)
        return actions.action_from_pose(pose, config).astype(np.float32)

    return policy


def test_holding_the_clock_stops_a_clock_driven_sway_and_holding_the_pose_does_not():
    bench, config = _bench(), TaskConfig()
    pol = _clock_sway(config)
    as_is = bench.score(pol, config, episodes=2)
    clock = bench.score(bench.held(pol, config, "time", 0.6), config, episodes=2)
    pose = bench.score(bench.held(pol, config, "joint_pos", 0.6), config, episodes=2)
    assert as_is["fails"]["at_rest"] == 2 and pose["fails"]["at_rest"] == 2
    assert clock["fails"]["at_rest"] == 0
    assert clock["travel"] < 0.01 < as_is["travel"]
    assert "at_rest 2" in bench.line("(none: the policy)", as_is, 2)


def test_the_cli_refuses_a_share_outside_the_episode(capsys):
    with pytest.raises(SystemExit):
        _bench().main(["x.npz", "--from", "1.5"])
    assert "--from is a share of the episode" in capsys.readouterr().err
