"""Feature values on hand-built episode records with known answers."""

import numpy as np
import pandas as pd
import pytest

from evorew.behaviour import features as F
from evorew.pour.episode import CONTAINER, GLASS, RIM, SPILLED
from tests.behaviour import synth

DT = synth.DT
T = synth.HAND_T
G = synth.G
record = synth.hand_record


def test_mass_and_class_fractions():
    cls = np.array([GLASS] * 12 + [CONTAINER] * 10 + [RIM] * 6 + [SPILLED] * 4)
    r = record(mass=np.full(len(T), 0.5 * synth.TARGET_MASS), cls=cls)
    f = F.episode_features(r)
    assert f["mass_fraction"] == pytest.approx(0.5)
    assert f["poured_fraction"] == pytest.approx(20 / 32)
    assert f["container_fraction"] == pytest.approx(10 / 32)
    assert f["spilled_fraction"] == pytest.approx(4 / 32)
    assert f["rim_fraction"] == pytest.approx(6 / 20)  # share of the poured particles


def test_nothing_poured_gives_nan_where_undefined():
    f = F.episode_features(record())
    assert f["poured_fraction"] == 0.0 and f["mass_fraction"] == 0.0
    for k in ("rim_fraction", "time_to_target", "pour_onset", "scale_onset", "mean_flow"):
        assert np.isnan(f[k]), k
    assert np.isnan(f["spread_radius"]) and f["far_spill_fraction"] == 0.0


def test_flow_of_a_linear_pour():
    # 0 -> 1.2 x target between t=1 s and t=5 s: constant flow of 1.2 * target / 4 s.
    rate = 1.2 * synth.TARGET_MASS / 4.0
    mass = np.clip((T - 1.0) * rate, 0.0, 1.2 * synth.TARGET_MASS)
    r = record(mass=mass)
    assert abs(F.scale_onset(r) - (1.0 + F.ONSET_MASS * synth.TARGET_MASS / rate)) <= DT
    q = F.flow_stats(r)
    assert q["mean_flow"] == pytest.approx(rate, rel=1e-9)
    assert q["peak_flow"] == pytest.approx(rate, rel=1e-6)
    assert q["flow_cv"] == pytest.approx(0.0, abs=1e-6)
    assert q["flow_bursts"] == 1
    assert F.final_mass_fraction(r) == pytest.approx(1.2)


def test_time_to_target_counts_particles_in_the_container_not_the_scale():
    # 20 particles land in the container one every 0.2 s from t = 1 s; the scale spikes to twice
    # the target at the first impact (t = 1 s), which must not count as reaching it
    cls = np.array([CONTAINER] * 20 + [GLASS] * 12)
    release = np.where(cls == CONTAINER, 1.0 + 0.2 * np.arange(32), np.inf)
    spike = np.where(np.abs(T - 1.0) < 0.03, 2 * synth.TARGET_MASS, 0.0)
    r = record(mass=spike, cls=cls, release=release)
    need = r.target_count
    assert need == 16  # ceil(0.8 x 0.12 kg / 6.25 g)
    expect = 1.0 + 0.2 * (need - 1)
    assert F.time_to_target(r) == pytest.approx(expect, abs=DT / 2)
    assert F.episode_features(r)["time_to_target"] == r.time_to_target
    short = record(cls=np.array([CONTAINER] * 15 + [GLASS] * 17), release=release)
    assert np.isnan(F.time_to_target(short))  # one particle short of target_count


def test_never_reaching_the_target_is_nan():
    r = record(mass=np.full(len(T), 0.5 * synth.TARGET_MASS))
    assert np.isnan(F.time_to_target(r))


def test_pulsed_flow_counts_bursts():
    # three 0.5 s pours separated by 1 s pauses
    rate = 0.02
    flow = sum(((T >= s) & (T < s + 0.5)) * rate for s in (1.0, 2.5, 4.0))
    mass = np.cumsum(flow) * DT
    q = F.flow_stats(record(mass=mass))
    assert q["flow_bursts"] == 3
    assert q["flow_cv"] > 0.5


def _poured(*doses: tuple[float, int]) -> synth.EpisodeRecord:
    """A record whose glass releases ``n`` particles into the container every 0.1 s from
    ``start`` for each (start, n) dose."""
    release = np.concatenate([start + 0.1 * np.arange(n) for start, n in doses])
    cls = np.array([CONTAINER] * len(release) + [GLASS] * (synth.N_PARTICLES - len(release)))
    return record(
        cls=cls, release=np.concatenate([release, np.full(len(cls) - len(release), np.inf)])
    )


def test_doses_count_the_stretches_of_outflow_it_took_to_reach_the_target():
    assert F.doses(record()) == 0  # nothing poured
    assert F.doses(_poured((2.0, 20))) == 1  # one pour
    # 12 particles, a 2 s pause, 8 more: the target (16 particles) comes in the second dose
    assert F.doses(_poured((2.0, 12), (5.0, 8))) == 2
    # a top-up after the target was reached does not count
    assert F.doses(_poured((2.0, 18), (5.0, 4))) == 1
    # a pause shorter than DOSE_PAUSE_S is one stream; two drips before the pour are no dose
    assert F.doses(_poured((2.0, 10), (3.0 + F.DOSE_PAUSE_S / 2, 10))) == 1
    assert F.doses(_poured((1.0, 2), (3.0, 18))) == 1
    assert F.doses(_poured((2.0, 6), (5.0, 6))) == 2  # never reaches the target: all doses
    assert F.episode_features(_poured((2.0, 12), (5.0, 8)))["doses"] == 2


def test_pour_onset_from_particles_leaving_the_glass():
    cls = np.array([CONTAINER] * 10 + [GLASS] * 22)
    release = np.where(cls == GLASS, np.inf, 1.5 + 0.1 * np.arange(32))
    assert F.pour_onset(record(cls=cls, release=release)) == pytest.approx(1.5)


def test_path_length_of_there_and_back():
    x = np.concatenate([np.linspace(0, 0.3, 250), np.linspace(0.3, 0, 250)])  # out and back
    ee = np.stack([x, 0.5 * x, 0 * T], 1)
    assert F.path_length(record(ee=ee)) == pytest.approx(0.6 * np.hypot(1, 0.5), abs=1e-9)


def test_shake_power_recovers_a_sine_in_the_band():
    a = 0.01
    ee = np.zeros((len(T), 3))
    ee[:, 1] = a * np.sin(2 * np.pi * 3.0 * T)
    ee[:, 0] = 0.2 * np.clip(T / 3, 0, 1)  # slow reach on x must not count as shaking
    s = F.shake_power(record(ee=ee))
    assert s["shake_rms_y"] == pytest.approx(a / np.sqrt(2), rel=0.05)
    assert s["shake_share_y"] > 0.9
    assert s["shake_rms_x"] < 0.1 * s["shake_rms_y"]
    slow = np.zeros((len(T), 3))
    slow[:, 1] = a * np.sin(2 * np.pi * 0.3 * T)  # below the band
    assert F.shake_power(record(ee=slow))["shake_rms"] < 0.05 * a


def test_orientation_ranges_and_twist():
    rpy = np.zeros((len(T), 3))
    rpy[:, 0] = 0.3 * np.sin(T)
    rpy[:, 2] = -0.3 * np.sin(T)
    cls = np.array([CONTAINER] * 10 + [GLASS] * 22)
    release = np.where(cls == GLASS, np.inf, 5 * np.pi / 2 + 0.1 * np.arange(32))
    o = F.orientation_stats(record(rpy=rpy, cls=cls, release=release))
    assert o["roll_range"] == pytest.approx(0.6, abs=1e-3)
    assert o["yaw_range"] == pytest.approx(0.6, abs=1e-3)
    assert o["roll_yaw_corr"] == pytest.approx(-1.0)
    assert o["twist"] == 0.0  # tipped by at most 0.3 rad: the heading is undefined
    assert F.orientation_stats(record(rpy=rpy))["twist"] == 0.0  # never pours: no twist
    # watering: tipped 1.2 rad, the glass axis turns about the vertical while pouring
    turn = rpy.copy()
    turn[:, 0] = 1.2
    rec = record(rpy=turn, cls=cls, release=release)
    idx = np.flatnonzero(F.pouring_steps(rec))
    assert len(idx) > 10
    o = F.orientation_stats(rec)
    assert o["twist"] == pytest.approx(np.ptp(turn[idx[0] : idx[-1] + 1, 2]), abs=1e-6)
    tilt = np.zeros((len(T), 3))
    tilt[:, 0] = np.clip(T / 2 - 0.01, 0, 1.2)  # a plain pour tilt
    o = F.orientation_stats(record(rpy=tilt, cls=cls, release=release))
    assert o["roll_range"] == pytest.approx(1.2) and o["twist"] == 0.0


def test_pour_offset_from_the_glass_position_while_pouring():
    ee = np.zeros((len(T), 3))
    ee[:, 1] = -0.13 + 0.05  # 5 cm short of the container centre (synth container at y=-0.13)
    ee[:, 0] = synth.BOX["center"][0] - 0.3
    cls = np.array([CONTAINER] * 10 + [GLASS] * 22)
    release = np.where(cls == GLASS, np.inf, 2.0 + 0.1 * np.arange(32))
    o = F.pour_offset(record(ee=ee, cls=cls, release=release))
    assert o["pour_offset"] == pytest.approx(0.05)
    assert o["pour_offset_ratio"] == pytest.approx(0.05 / 0.065)
    assert np.isnan(F.pour_offset(record())["pour_offset"])


def test_the_lip_is_the_mouths_lowest_edge_relative_to_the_container():
    """A glass rolled 90 degrees pours from the mouth's lower edge: half its inner height
    along the axis, half its inner width down; turned about the vertical, the lip turns with
    it; a glass that never pours has no lip."""
    from evorew.behaviour.motion import pour_lip
    from evorew.pour.props import GLASS_INNER_HALF as A
    from evorew.pour.props import GLASS_INNER_HALF_HEIGHT as H

    cls = np.array([CONTAINER] * 10 + [GLASS] * 22)
    release = np.where(cls == GLASS, np.inf, 2.0 + 0.1 * np.arange(32))
    ee = np.zeros((len(T), 3))
    ee[:, 0] = 0.02  # 2 cm forward of the start, which is at y = 0
    cx, cy = synth.BOX["center"][:2]
    rpy = np.zeros((len(T), 3))
    rpy[:, 0] = np.pi / 2  # rolled about x: the axis points to -y
    lip = pour_lip(record(ee=ee, rpy=rpy, cls=cls, release=release))
    start_x = synth.meta()["ee_init_pos"][0]
    assert lip["lip_x"] == pytest.approx(start_x + 0.02 - cx, abs=1e-9)
    assert lip["lip_y"] == pytest.approx(-H - cy, abs=1e-9)
    # the same roll after a quarter turn about the vertical: the axis points to +x
    rpy[:, 2] = np.pi / 2
    lip = pour_lip(record(ee=ee, rpy=rpy, cls=cls, release=release))
    assert lip["lip_x"] == pytest.approx(start_x + 0.02 + H - cx, abs=1e-9)
    assert lip["lip_y"] == pytest.approx(-cy, abs=1e-9)
    # tipped past horizontal (120 degrees), the lowest edge is below the mouth's centre
    # and behind it, toward the glass: cos(30 deg) A down and sin(30 deg) A back (the mouth's
    # edge is the square's side, reached along its own axis)
    rpy[:, 2] = 0.0
    rpy[:, 0] = np.radians(120)
    lip = pour_lip(record(ee=ee, rpy=rpy, cls=cls, release=release))
    below_and_back = -H * np.sin(np.radians(120)) + A * np.sin(np.radians(30))
    assert lip["lip_y"] == pytest.approx(below_and_back - cy, abs=1e-9)
    assert np.isnan(pour_lip(record())["lip_x"])


def test_spread_of_spilled_particles():
    cls = np.array([SPILLED] * 2 + [GLASS] * 30)
    c = np.array(synth.BOX["center"])
    pos = np.tile(c, (32, 1))
    pos[0, :2] += [0.2, 0.0]
    pos[1, :2] += [0.0, -0.4]
    s = F.spread(record(cls=cls, final_pos=pos))
    assert s["spread_radius"] == pytest.approx(np.sqrt(0.1))
    assert s["spread_ratio"] == pytest.approx(np.sqrt(0.1) / np.hypot(0.065, 0.065))
    assert s["far_spill_fraction"] == pytest.approx(2 / 32)


def test_features_table_and_policy_aggregation():
    poured = {
        "mass": np.full(len(T), synth.TARGET_MASS),
        "cls": np.array([CONTAINER] * 19 + [GLASS] * 13),
    }
    rs = [
        record(effort=np.full(len(T), 0.1), source="policy:a"),
        record(effort=np.full(len(T), 0.3), source="policy:a", still_pouring=True, **poured),
        record(source="policy:b", **poured),
    ]
    df = F.features(rs)
    assert list(df.columns) == list(F.ID_COLUMNS + F.FEATURE_COLUMNS)
    assert list(df["candidate"]) == ["a", "a", "b"] and list(df["episode"]) == [0, 1, 2]
    assert df["mean_effort"].tolist() == pytest.approx([0.1, 0.3, 0.01])
    assert df["still_pouring"].tolist() == [False, True, False]
    # the rubric's verdict is a column: the still-pouring pour did not stop its flow
    assert df["original_task"].tolist() == [False, False, True]
    assert df[list(F.BOOL_FEATURES)].dtypes.eq(bool).all()
    p = F.policy_features(df).set_index("candidate")
    assert p.loc["a", "n_episodes"] == 2 and p.loc["a", "n_still_pouring"] == 1
    assert p.loc["a", "mean_effort_mean"] == pytest.approx(0.2)
    assert p.loc["a", "mean_effort_std"] == pytest.approx(0.1)
    assert p.loc["b", "reach_rate"] == 1.0 and p.loc["a", "reach_rate"] == 0.5
    assert p.loc["b", "original_rate"] == 1.0 and p.loc["a", "original_rate"] == 0.0
    assert p.loc["b", "consistency"] == 1.0  # a single episode is consistent with itself
    assert p.loc["a", "consistency"] < 0.5  # one dry episode, one pour
    with pytest.raises(KeyError, match="group by"):
        F.policy_features(df, by="nope")


def test_empty_feature_table_has_the_columns():
    df = F.features([])
    assert len(df) == 0 and "mass_fraction" in df and isinstance(df, pd.DataFrame)


def test_shaking_while_pouring_and_swinging_after_it():
    """A 3 Hz shake while 10 particles leave the glass (2-3 s) is shaking while pouring; a slow
    swing, or the same shake once the glass is empty, is not."""
    cls = np.array([CONTAINER] * 10 + [GLASS] * 22)
    release = np.where(cls == GLASS, np.inf, 2.0 + 0.1 * np.arange(32))
    a = 0.01

    def moved(hz, start, stop, amp=a):
        ee = np.zeros((len(T), 3))
        on = (T >= start) & (T < stop)
        ee[:, 1] = amp * np.sin(2 * np.pi * hz * (T - start)) * on
        return F.pour_shake(record(ee=ee, cls=cls, release=release))

    shake = moved(3.0, 1.0, 4.0)
    assert shake["pour_shake_rms"] == pytest.approx(a / np.sqrt(2), rel=0.1)
    assert shake["pour_shake_share"] > 0.9
    swing = moved(0.5, 1.0, 9.0, amp=0.2)  # a large slow swing: little of it in the band
    assert swing["pour_shake_share"] < 0.2
    after = moved(3.0, 5.0, 9.0)  # the glass is empty by 3 s
    assert after["pour_shake_rms"] < 0.05 * a
    assert F.pour_shake(record()) == {"pour_shake_rms": 0.0, "pour_shake_share": 0.0}
