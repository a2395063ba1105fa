"""The scale's display: what its load-cell ADC shows the robot, vectorised over N simulations.

A kitchen scale's load cell is read by an HX711, a sigma-delta ADC that outputs 10 conversions
per second (RATE pin low; Avia Semiconductor, *HX711 24-bit analog-to-digital converter for
weigh scales*, datasheet: output data rate 10 SPS). A sigma-delta conversion integrates its
input over the conversion period, so each reading is the load averaged over the 0.1 s before
it, and the display holds it until the next conversion. The ADC runs on its own clock, not the
robot's: the phase of its conversions against the control steps is drawn per episode, so a
reading the policy sees is 0-0.1 s old. An optional first-order filter after the conversions
stands for a firmware's extra smoothing (``TaskConfig.scale_filter_s``).

The env hands :meth:`ScaleDisplay.update` the load averaged over each control step
(``sensor_mean``); the load between control-step ends is taken as linear in its running
integral, which is exact for the piecewise-constant step averages.
"""

from __future__ import annotations

import numpy as np


class ScaleDisplay:
    """The displayed reading [N] (mass / target mass) of N scales.

    Args:
      num: N.
      control_dt: the control step, s.
      rate_hz: conversions per second (0: the display is the step's reading itself).
      filter_s: time constant of the first-order filter after the conversions, s (0: none).
    """

    def __init__(self, num: int, control_dt: float, rate_hz: float, filter_s: float):
        self.dt, self.rate_hz, self.filter_s = float(control_dt), float(rate_hz), float(filter_s)
        self.period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        # running integral of the load at the last `depth` control-step ends, newest first
        self.depth = int(np.ceil(self.period / self.dt)) + 2 if rate_hz > 0 else 1
        self.integral = np.zeros((num, self.depth))
        self.steps = np.zeros(num, dtype=np.int64)
        self.phase = np.zeros(num)
        self.reading = np.zeros(num)  # the last conversion
        self.display = np.zeros(num)

    def reset(self, ids: np.ndarray, phase: np.ndarray | float = 0.0) -> None:
        """Tare scales ``ids``; their first conversion ends ``phase`` s (in [0, period)) after
        the episode starts (the next ones every period)."""
        ids = np.asarray(ids, dtype=int)
        self.integral[ids] = 0.0
        self.steps[ids] = 0
        self.phase[ids] = phase
        self.reading[ids] = 0.0
        self.display[ids] = 0.0

    def update(self, load: np.ndarray) -> np.ndarray:
        """Advance every scale by one control step whose mean load was ``load`` [N]; returns the
        display [N] at the step's end."""
        load = np.asarray(load, dtype=float)
        self.steps += 1
        if self.period == 0:
            self.reading = load.copy()
        else:
            self.integral = np.roll(self.integral, 1, axis=1)
            self.integral[:, 0] = self.integral[:, 1] + load * self.dt
            now = self.steps * self.dt
            # the newest conversion that ended in this step: (now - dt, now]
            last = self.phase + np.floor((now - self.phase) / self.period + 1e-9) * self.period
            done = (last > now - self.dt + 1e-9) & (last >= 0)
            if done.any():
                i = np.flatnonzero(done)
                mean = (
                    self._integral_at(i, now[i] - last[i])
                    - self._integral_at(i, now[i] - last[i] + self.period)
                ) / self.period
                self.reading[i] = mean
        if self.filter_s > 0:
            alpha = 1.0 - np.exp(-self.dt / self.filter_s)
            self.display += alpha * (self.reading - self.display)
        else:
            self.display = self.reading.copy()
        return self.display

    def _integral_at(self, ids: np.ndarray, age: np.ndarray) -> np.ndarray:
        """The running integral of scales ``ids``, ``age`` s [len(ids)] before the step's end
        (0 before the episode began)."""
        x = age / self.dt  # in control steps back
        lo = np.clip(np.floor(x).astype(int), 0, self.depth - 2)
        w = np.clip(x - lo, 0.0, 1.0)
        val = (1 - w) * self.integral[ids, lo] + w * self.integral[ids, lo + 1]
        before = age >= self.steps[ids] * self.dt - 1e-12  # at or before the episode's start
        return np.where(before, 0.0, val)
