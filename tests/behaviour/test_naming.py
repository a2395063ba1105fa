"""Naming rules on hand-built centroids, and the label taxonomy."""

import numpy as np
import pandas as pd

from evorew.behaviour import naming as N
from evorew.behaviour.speed import SpeedReference, fit_speed_rule

POUR = {
    "poured_fraction": 0.6,
    "container_fraction": 0.58,
    "spilled_fraction": 0.02,
    "rim_fraction": 0.0,
    "mass_fraction": 0.97,
    "reach_rate": 1.0,
    "time_to_target": 5.0,
    "shake_rms": 0.0002,
    "pour_shake_rms": 0.0002,
    "pour_shake_share": 0.1,
    "twist": 0.0,
    "spread_ratio": 1.3,
    "flow_bursts": 1.0,
    "flow_cv": 0.2,
}


def test_families():
    # a pour-like centroid reaches the rules only when it missed the original task: it is no
    # known skill then (rule 2e decides novel or no policy on the whole cluster)
    assert N.family(POUR) == ""
    assert N.family({**POUR, "poured_fraction": 0.01}) == "no policy"
    shaking = {"pour_shake_rms": 2 * N.SHAKE_RMS_MIN, "pour_shake_share": 0.9}
    assert N.family({**POUR, **shaking}) == "mixing"
    # a swing that leaks into the band while pouring is not a shake
    assert N.family({**POUR, **shaking, "pour_shake_share": 0.1}) == ""
    # swinging once the liquid is out (shaking over the episode, not while pouring) is not
    assert N.family({**POUR, "shake_rms": 2 * N.SHAKE_RMS_MIN}) == ""
    # turning while pouring is watering only if liquid also lands outside the container
    assert N.family({**POUR, "twist": 2 * N.TWIST_MIN}) == ""
    turning = {**POUR, "twist": 2 * N.TWIST_MIN, "spilled_fraction": 0.3, "container_fraction": 0.3}
    assert N.family(turning) == "watering"
    # a glass turned about while pouring mostly into the container (random flailing) is not
    jitter = {**POUR, "twist": 0.5, "spilled_fraction": 0.1, "container_fraction": 0.5}
    assert N.family(jitter) != "watering"
    wide = {**POUR, "spilled_fraction": 0.4, "container_fraction": 0.2, "spread_ratio": 3.0}
    assert N.family(wide) == "watering"
    rim = {**POUR, "rim_fraction": 0.5, "container_fraction": 0.25}
    assert N.family(rim) == "rim cleaning"
    # a sloppy pour: some on the rim but most of it in the container
    assert N.family({**rim, "rim_fraction": 0.2, "container_fraction": 0.45}) == ""
    # spills a lot close by, no twist, not on the rim: no known skill
    assert N.family({**POUR, "spilled_fraction": 0.4, "container_fraction": 0.2}) == ""
    # shaking that throws the liquid out is not mixing
    shaky_spill = {
        **POUR,
        "pour_shake_rms": 0.01,
        "pour_shake_share": 0.9,
        "container_fraction": 0.1,
        "spilled_fraction": 0.5,
    }
    assert N.family(shaky_spill) != "mixing"


def test_label_classes():
    for lab in N.ORIGINAL:
        assert N.label_class(lab) == "original"
    for lab in (*N.OTHER, "novel-1", "novel-12"):
        assert N.label_class(lab) == "other"
    assert N.label_class("no policy") == "none"
    assert N.label_class("slow pour, dosed") == "original"
    for lab in (
        "base pour, not at rest",
        "slow pour, dosed, not at rest",
        "base pour, then shakes",
        "base pour, keeps pouring",
    ):
        assert N.label_class(lab) == "none", lab


#: A pour that achieves the rubric (the rubric's measurements of a base pour at the reference).
DONE = {
    **POUR,
    "container_x": 1.1,
    "spill_rim_fraction": 0.0,
    "stream_s": 1.2,
    "rest_travel": 0.01,
    "rest_turn": 0.05,
    "final_tilt": 0.2,
    "flow_stopped": 1.0,
    "time_to_target": 3.4,
    "doses": 1.0,
}


def test_pour_variants_are_named_by_what_went_wrong_at_the_end():
    rule = fit_speed_rule([3.4], SpeedReference(3.4, "baseline configuration"))
    assert N.variant_name(DONE, rule) == ""  # achieved: a pour, not a variant
    assert N.variant_name({**DONE, "rest_turn": 0.6}, rule) == "base pour, not at rest"
    shakes = {**DONE, "rest_travel": 0.15, "shake_rms": 2 * N.SHAKE_RMS_MIN}
    assert N.variant_name(shakes, rule) == "base pour, then shakes"
    dripping = {**DONE, "flow_stopped": 0.0, "rest_turn": 0.4}
    assert N.variant_name(dripping, rule) == "base pour, keeps pouring"
    dosed = {**DONE, "time_to_target": 6.7, "doses": 2.0, "rest_turn": 0.6}
    assert N.variant_name(dosed, rule) == "slow pour, dosed, not at rest"
    # under- and overfills and spills are no pour variants, whatever the ending
    for miss in ({"container_x": 0.76}, {"container_x": 1.67}, {"spill_rim_fraction": 0.3}):
        assert N.variant_name({**DONE, "rest_turn": 0.6, **miss}, rule) == "", miss
    assert N.pour_name("base pour", {"doses": 2.0}) == "base pour, dosed"
    assert N.pour_name("base pour", {"doses": float("nan")}) == "base pour"  # not measured
    why = N.explain_variant("slow pour, dosed, not at rest", dosed, rule)
    assert why.startswith("slow pour, dosed, not at rest: pours the target cleanly (fills 1.10x")
    assert "target in the container at 6.7 s in 2 doses" in why
    assert "then keeps moving the glass; misses the original task: glass moves 0.01 m" in why


def test_distinct_motion_needs_a_tight_gap_from_every_reference():
    rng = np.random.default_rng(0)
    pours = pd.DataFrame(
        {
            "twist": rng.uniform(0, 0.1, 20),
            "pour_shake_rms": 0.0003,
            "pour_offset_ratio": rng.uniform(1.6, 2.2, 20),
        }
    )
    twirl = pours.iloc[:6].assign(twist=rng.uniform(0.5, 0.6, 6))
    found = N.distinct_motion(twirl, [pours])
    assert [k for k, *_ in found] == ["twist"]
    assert found[0][2] == float(pours["twist"].median())
    # not apart from the other failures when they twirl too
    assert N.distinct_motion(twirl, [pours, twirl.assign(twist=0.55)]) == []
    # a gap below the feature's floor is no pattern, nor is a loose group
    assert N.distinct_motion(pours.iloc[:6].assign(twist=0.25), [pours]) == []
    loose = pours.iloc[:6].assign(twist=[0.3, 0.9, 0.35, 1.0, 0.4, 1.1])
    assert N.distinct_motion(loose, [pours]) == []
    assert N.distinct_motion(twirl, [pours.iloc[:2]]) == []  # no reference large enough


def test_explanations_carry_the_distinguishing_numbers():
    rule = fit_speed_rule([3.1, 5.0], SpeedReference(5.0, "baseline configuration"))
    pour = {**POUR, "time_to_target": 3.1, "container_x": 1.04, "spill_rim_fraction": 0.02}
    assert N.explain_pour("fast pour", pour, rule) == (
        "fast pour: original task (fills 1.04x the target, 2% spilled or on the rim, flow "
        "stopped, glass at rest); target in the container at 3.1 s (base 5.0 s from baseline "
        f"configuration; fast < {rule.fast_below:.1f} s, slow > {rule.slow_above:.1f} s)"
    )
    assert N.explain("no policy", {**POUR, "poured_fraction": 0.01}) == (
        "no policy: only 1% of the liquid left the glass"
    )
    assert "shakes 6.0 mm" in N.explain("mixing", {**POUR, "pour_shake_rms": 0.006})
    assert "turns 23 deg about the vertical" in N.explain("watering", {**POUR, "twist": 0.4})
    # with the rubric's measurements, an explanation says what the episodes missed
    missed = {
        **POUR,
        "container_x": 1.67,
        "spill_rim_fraction": 0.0,
        "stream_s": 0.4,
        "rest_travel": 0.75,
        "rest_turn": 0.5,
        "final_tilt": 3.1,
        "flow_stopped": 1.0,
    }
    why = N.explain("no policy", missed)
    assert why.startswith("no policy: pours 60% of the liquid (1.67x the target in the container")
    assert "; misses the original task: fills 1.67x the target" in why
    assert why.endswith("ends 178 deg from upright")
    pattern = N.describe_motion([("twist", 0.5, 0.02)])
    assert pattern == "turns about the vertical 28.6 deg (the others: 1.1)"
    assert N.explain("novel-1", {**missed, "size": 5}, pattern).startswith(
        "novel-1: a pattern its 5 episodes repeat while pouring: turns about the vertical 28.6"
    )
