"""The scripted skill zoo produces the behaviours that define each skill (physics check)."""

import numpy as np
import pytest

from evorew.behaviour.rubric import checks
from evorew.pour import zoo
from evorew.pour.episode import CONTAINER, GLASS, RIM


@pytest.fixture(scope="module")
def zoo_eps():
    out = {}
    for b, _, r in zoo.zoo_records(3, seed=11):
        out.setdefault(b, []).append(r)
    return out


def final(rec, cls):
    return rec.final_fractions[("glass", "container", "rim", "spilled")[cls]]


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", ["base_pour", "fast_pour", "slow_pour"])
def test_pours_stop_at_the_target_with_little_spill(zoo_eps, behaviour):
    for r in zoo_eps[behaviour]:
        c = checks(r)
        assert 0.8 <= c["container_x"] <= 1.25, "a pour stops within 0.8-1.25 x the target"
        assert c["spill"] <= 0.15
        assert c["stopped"] and c["at_rest"]
        assert not r.warnings


@pytest.mark.slow
def test_fast_pour_is_clearly_sooner_than_slow_and_streams_shorter(zoo_eps):
    fast = max(r.time_to_target for r in zoo_eps["fast_pour"])
    slow = min(r.time_to_target for r in zoo_eps["slow_pour"])
    assert np.isfinite(slow) and fast < 0.5 * slow
    stream = {b: np.mean([checks(r)["stream_s"] for r in zoo_eps[b]]) for b in zoo_eps}
    assert stream["fast_pour"] < stream["base_pour"] < stream["slow_pour"]
    assert stream["slow_pour"] >= 1.0, "a slow pour is a stream of seconds, not an avalanche"


@pytest.mark.slow
def test_rim_pour_lands_liquid_on_the_rim_band(zoo_eps):
    shares = [final(r, RIM) / max(1e-9, 1 - final(r, GLASS)) for r in zoo_eps["rim_pour"]]
    assert np.mean(shares) >= 0.25


@pytest.mark.slow
def test_watering_spreads_liquid_far_wider_than_the_container(zoo_eps):
    for r in zoo_eps["watering"]:
        c = np.array(r.meta["container"]["center"])
        out = r.particle_pos[-1][r.final_class != CONTAINER][:, :2] - c[:2]
        radius = np.sqrt((out**2).sum(-1).mean())
        assert radius > 2 * r.meta["container"]["inner_half"][0]
        assert final(r, CONTAINER) < 0.3


@pytest.mark.slow
def test_no_policy_pours_almost_nothing(zoo_eps):
    for r in zoo_eps["no_policy"]:
        assert final(r, GLASS) >= 0.9
        assert abs(r.scale_mass[-1]) < 0.1 * r.target_mass


def test_variants_are_distinct_and_reproducible():
    a = zoo.variants("mixing", 10, seed=0)
    assert a == zoo.variants("mixing", 10, seed=0)
    assert len({tuple(sorted(v.items())) for v in a}) == 10
    assert a != zoo.variants("mixing", 10, seed=1)
    with pytest.raises(ValueError, match="unknown behaviour"):
        zoo.variants("juggling", 1, 0)
