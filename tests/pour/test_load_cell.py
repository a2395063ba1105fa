"""The scale's display: 10 conversions a second, each the load's mean over its period, held."""

import dataclasses

import numpy as np
import pytest

from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.load_cell import ScaleDisplay

DT = 0.04


def _run(scale: ScaleDisplay, load_at, steps: int) -> np.ndarray:
    """[steps, N] displays for a load given as a function of the step's end time."""
    return np.array([scale.update(load_at(k * DT)).copy() for k in range(1, steps + 1)])


def test_a_step_in_load_shows_at_the_next_conversion_as_the_period_mean():
    scale = ScaleDisplay(3, DT, 10.0, 0.0)
    scale.reset(np.arange(3), np.array([0.0, 0.05, 0.099]))
    shown = _run(scale, lambda t: np.full(3, 1.0 if t > 0.2 + 1e-9 else 0.0), 12)
    # the load is 1 from 0.2 s on (the step that ends at 0.24 s)
    assert shown[:6] == pytest.approx(np.zeros((6, 3)))  # nothing before 0.24 s
    # phase 0: the conversion ending 0.3 s averages (0.2, 0.3] = 1; first seen at 0.32 s
    assert shown[6, 0] == pytest.approx(0) and shown[7, 0] == pytest.approx(1.0)
    # phase 0.05: the conversion ending 0.25 s averages (0.15, 0.25]: half of it loaded
    assert shown[6, 1] == pytest.approx(0.5)
    assert shown[8, 1] == pytest.approx(1.0)
    # phase 0.099: (0.199, 0.299] is 99 % loaded
    assert shown[7, 2] == pytest.approx(0.99)


def test_the_display_holds_between_conversions_and_averages_a_ramp():
    scale = ScaleDisplay(1, DT, 10.0, 0.0)
    scale.reset(np.arange(1), 0.0)
    shown = _run(scale, lambda t: np.array([t]), 25)[:, 0]  # load = t, piecewise per step
    changes = np.flatnonzero(np.diff(shown) != 0) + 1
    # 10 conversions a second at 25 Hz: the display changes every 2 or 3 steps, never twice
    # in a row
    assert set(np.diff(changes)) <= {2, 3}
    # the conversion ending at 0.5 s is the mean of the step averages over (0.4, 0.5]
    # (steps ending 0.44 and 0.48 fully, half of the one ending 0.52)
    k = round(0.52 / DT) - 1
    assert shown[k] == pytest.approx((0.44 * 0.04 + 0.48 * 0.04 + 0.52 * 0.02) / 0.1)


def test_rate_zero_is_a_continuous_reading_and_the_filter_smooths_it():
    plain = ScaleDisplay(1, DT, 0.0, 0.0)
    plain.reset(np.arange(1))
    assert _run(plain, lambda t: np.array([1.0]), 3)[:, 0] == pytest.approx([1, 1, 1])
    smooth = ScaleDisplay(1, DT, 0.0, 0.1)
    smooth.reset(np.arange(1))
    a = 1 - np.exp(-DT / 0.1)
    assert _run(smooth, lambda t: np.array([1.0]), 2)[:, 0] == pytest.approx([a, a + a * (1 - a)])


HX711 = TaskConfig(scale_rate_hz=10.0, scale_filter_s=0.0)


def test_episodes_draw_the_conversions_phase_and_a_fixed_task_does_not():
    env = BatchEnv(4, seed=0, config=HX711)
    phases = env.scale.phase.copy()
    assert len(set(np.round(phases, 6))) == 4
    assert ((0 <= phases) & (phases < 0.1)).all()
    env.reset(seed=0)
    assert env.scale.phase == pytest.approx(phases)  # drawn from the episode seed
    fixed = BatchEnv(2, seed=0, config=dataclasses.replace(HX711, randomise=False))
    assert (fixed.scale.phase == 0).all()


def test_scale_rate_is_checked():
    with pytest.raises(ValueError, match="scale_rate_hz"):
        TaskConfig(scale_rate_hz=0.5)
    with pytest.raises(ValueError, match="scale_rate_hz"):
        TaskConfig(scale_rate_hz=-10.0)


def test_the_env_shows_the_policy_the_held_conversion():
    """In a pour, the observed display changes only at conversions (every 2-3 control steps),
    and lags the scale's own reading."""
    env = BatchEnv(1, seed=3, config=HX711)
    tilt = np.zeros((1, env.act_dim))
    shown, raw = [], []
    for k in range(100):
        tilt[0, 3] = min(1.0, -0.5 + 0.03 * k)  # tip on towards the container
        env.step(tilt)
        shown.append(env.scale_display[0])
        raw.append(env.last.fraction[0])
    shown, raw = np.array(shown), np.array(raw)
    assert raw.max() > 0.2  # it poured
    moves = np.flatnonzero(np.diff(shown) != 0)
    assert len(moves) and np.diff(moves).min() >= 2
