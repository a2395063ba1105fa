"""The fast / base / slow boundary rule at its edges."""

import json

import numpy as np
import pytest

from evorew.behaviour.speed import ZONE, SpeedReference, fit_speed_rule

REF = SpeedReference(3.4, "given")


def labels(times, ref=REF):
    rule = fit_speed_rule(np.array(times), ref)
    return [rule.label(t) for t in times], rule


def test_with_no_pour_in_a_zone_the_boundary_is_its_middle():
    _, rule = labels([3.4])
    mid = np.sqrt(ZONE[0] * ZONE[1])
    assert rule.fast_below == pytest.approx(3.4 / mid)
    assert rule.slow_above == pytest.approx(3.4 * mid)
    assert rule.label(3.4 / ZONE[1] - 0.01) == "fast pour"  # beyond the zone: always fast
    assert rule.label(3.4 / ZONE[0] + 0.01) == "base pour"  # within the inner factor: base
    assert rule.label(3.4 * ZONE[1] + 0.01) == "slow pour"
    assert rule.label(float("nan")) == "slow pour"  # never reached: slow


def test_the_boundary_goes_through_the_widest_gap_of_the_zone():
    times = [1.7, 1.8, 1.9, 3.0, 3.2, 3.4, 3.6, 3.8, 5.0, 5.5]
    names, rule = labels(times)
    assert names == ["fast pour"] * 3 + ["base pour"] * 5 + ["slow pour"] * 2
    assert rule.fast_below == pytest.approx(np.sqrt(1.9 * 3.0))
    assert rule.slow_above == pytest.approx(np.sqrt(3.8 * 5.0))


def test_pours_five_percent_apart_stay_together():
    """A fixed ratio (fast below 0.7 x 3.4 = 2.38 s) would split 2.35 s from 2.47 s; the gap rule
    puts both on the side of the wider gap and moves with the run's times."""
    names, rule = labels([1.95, 2.35, 2.47, 2.95, 3.4])
    assert names == ["fast pour"] + ["base pour"] * 4  # the gap 1.95 -> 2.35 is the widest
    assert 1.95 < rule.fast_below < 2.35
    names, rule = labels([2.35, 2.47, 3.2, 3.4, 3.5])
    assert names[0] == names[1] == "fast pour"  # now 2.47 -> 3.2 is
    assert 2.47 < rule.fast_below < 3.2
    # nudging a pour by 5 % that is not next to the widest gap changes nothing
    base = labels([1.7, 1.8, 1.9, 3.0, 3.2, 3.4, 3.6, 3.8, 5.0, 5.5])[0]
    assert labels([1.7, 1.8, 1.9 * 1.05, 3.0, 3.2, 3.4, 3.6, 3.8, 5.0 * 0.95, 5.5])[0] == base


def test_a_run_of_fast_pours_is_fast_against_the_baseline_not_base():
    """Issue 12: against the run's own median, a run whose pours are all fast calls them base."""
    names, _ = labels([1.6, 1.7, 1.75, 1.8, 1.9], SpeedReference(3.4, "baseline configuration"))
    assert set(names) == {"fast pour"}


def test_a_rule_without_reference_cannot_label():
    rule = fit_speed_rule(np.array([]), SpeedReference(float("nan"), "run median", "no pour"))
    assert not rule.defined
    with pytest.raises(ValueError, match="no reference"):
        rule.label(3.0)
    assert json.loads(json.dumps(rule.to_dict()))["fast_below_s"] is None


def test_reference_validation_and_description():
    with pytest.raises(ValueError, match="source"):
        SpeedReference(3.0, "guess")
    with pytest.raises(ValueError, match="> 0"):
        SpeedReference(-1.0, "given")
    ref = SpeedReference(3.4, "baseline configuration", "c0004: 9/10 episodes")
    assert ref.describe() == "3.40 s, the baseline configuration's pours (c0004: 9/10 episodes)"
    _, rule = labels([3.4], ref)
    d = rule.to_dict()
    assert d["reference_s"] == 3.4 and d["source"] == "baseline configuration"
    assert rule.describe().startswith("reference 3.40 s, the baseline configuration's pours")


def test_without_a_faster_group_no_gap_inside_the_base_group_splits_it():
    """The fastest base pour, 12 % faster than the reference and 2 % from its neighbour, stays
    base: the empty stretch down to the zone's end (no pour beyond it) is wider than twice any
    gap inside the group."""
    names, _ = labels([3.0, 3.06, 3.1, 3.4, 3.6, 3.8])
    assert set(names) == {"base pour"}


def test_a_faster_group_inside_the_zone_is_split_off_at_its_gap():
    """The synthetic zoo's fast pours reach the target at 0.71-0.75 x the reference: 0.19 (log)
    below the base group but 0.25 above the zone's outer end."""
    times = [3.22, 3.3, 3.38, 4.08, 4.4, 4.51, 4.7, 4.96]
    names, rule = labels(times, SpeedReference(4.51, "given"))
    assert names == ["fast pour"] * 3 + ["base pour"] * 5
    assert rule.fast_below == pytest.approx(np.sqrt(3.38 * 4.08))
