"""``benchmarks/end_price.py``: a policy made to end as the rubric asks, and what the reward
pays for it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evorew.pour import actions
from evorew.pour.config import TaskConfig
from evorew.ppo.checkpoint import Checkpoint
from evorew.reward import RewardWeights
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
BASELINE = ROOT / "assets" / "baseline_pour.npz"


def _bench():
    return load_script("benchmarks/end_price.py")


def _sway(config: TaskConfig):
    """A scripted 'policy' that tilts the glass to 0.5 rad (no flow) and sways it 8 cm back and
    forth once a second to the end: never at rest."""
    k = {"n": 0}

    def policy(obs):
        t = k["n"] / config.control_hz
        k["n"] += 1
        pose = np.zeros((len(obs), 6))
        pose[:, 0] = 0.08 * np.sin(2 * np.pi * t)
        pose[:, 3] = 0.5
        return actions.action_from_pose(pose, config)

    return policy


@pytest.mark.slow
def test_holding_a_swaying_command_brings_the_glass_to_rest_and_upright_tips_it_back():
    bench, config = _bench(), TaskConfig()
    w = RewardWeights()
    as_is = bench.price(_sway(config), w, config, episodes=2)
    held = bench.price(_sway(config), w, config, episodes=2, start=8.0)
    up = bench.price(_sway(config), w, config, episodes=2, start=8.0, upright=True)
    assert as_is["at_rest"] == 0
    assert held["at_rest"] == 2 and up["at_rest"] == 2
    # nothing pours, so only the effort differs: the sway's inertial torques cost
    assert as_is["fill"] == held["fill"] == 0.0
    assert held["return"] > as_is["return"]
    assert held["late"] > as_is["late"]


def test_the_policy_variant_is_the_policy_and_a_held_one_repeats_its_action():
    bench, config = _bench(), TaskConfig()
    calls = iter(np.linspace(-0.5, 0.5, 300))

    def policy(obs):
        return np.full((len(obs), 6), next(calls), np.float32)

    as_is = bench.ended(policy, config)
    out = [as_is(None, np.zeros((2, 3)))[0, 0] for _ in range(3)]
    assert len(set(out)) == 3
    held = bench.ended(policy, config, start=2 / config.control_hz)
    out = [held(None, np.zeros((2, 3)))[0, 0] for _ in range(5)]
    assert out[2] == out[3] == out[4] != out[1]
    up = bench.ended(policy, config, start=0.0, upright=True)
    tilt = actions.pose_from_action(up(None, np.zeros((2, 3))), config)[:, 3]
    np.testing.assert_allclose(tilt, 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="glass_pose"):
        bench.ended(policy, TaskConfig(action_mode="torque"))


@pytest.mark.slow
def test_the_shipped_baseline_already_ends_as_the_rubric_asks():
    """Its pour is over and its glass still by 8 s: holding its command changes nothing."""
    bench, config = _bench(), TaskConfig()
    ck = Checkpoint.load(BASELINE)
    w = RewardWeights.from_array(ck.weights)
    as_is = bench.price(ck.policy(), w, config, episodes=3)
    held = bench.price(ck.policy(), w, config, episodes=3, start=8.0)
    assert as_is["achieved"] == held["achieved"] == 3
    assert abs(held["return"] - as_is["return"]) < 0.01
