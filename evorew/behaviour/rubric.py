"""The paper's rubric, made measurable: did an episode achieve the original pouring task?

The paper labels a policy "original task" when it is "immediately useful for the original
pouring task" (Sec. II-D). Here an episode achieves the original task when a person checking it
would agree, measured on the record alone:

* **accurate**: the container holds :data:`ACCURATE` = 0.8-1.3 x the target (particle counts,
  not the scale's impact spikes); pouring 1.5 x the target is not accurate pouring;
* **clean**: at most :data:`MAX_SPILL` = 15 % of the liquid spilled or left on the rim;
* **stopped**: the flow has stopped (no particle left the glass in the last
  :data:`REST_WINDOW_S` seconds, nothing still in flight; ``record.still_pouring`` is False);
* **at rest**: the glass is brought back under control: over the last :data:`REST_WINDOW_S`
  seconds its centre travels at most :data:`REST_TRAVEL_M` and it turns at most
  :data:`REST_TURN_RAD`.

A policy achieves the original task when most of its episodes do (its label's agreement).
"""

from __future__ import annotations

import numpy as np

from evorew.pour.episode import CONTAINER, GLASS, RIM, SPILLED, TARGET_REACHED, EpisodeRecord

#: Container mass over the target that counts as an accurate pour (low, high); the low end is
#: where the target counts as reached (``evorew.pour.episode.TARGET_REACHED``).
ACCURATE = (TARGET_REACHED, 1.3)
#: Largest share of the liquid spilled or on the rim for a clean pour.
MAX_SPILL = 0.15
#: The closing stretch of the episode in which the flow must have stopped and the arm rest, s.
REST_WINDOW_S = 2.0
#: Largest travel of the glass centre in that stretch, m.
REST_TRAVEL_M = 0.05
#: Largest rotation of the glass in that stretch, rad.
REST_TURN_RAD = 0.2


def _glass_turn(record: EpisodeRecord, start: int) -> float:
    """Largest rotation angle of the glass from its orientation at step ``start`` on, rad."""
    q = record.glass_quat[start:]
    dots = np.abs(q @ q[0])
    return float(2 * np.arccos(np.clip(dots, -1.0, 1.0)).max())


def checks(record: EpisodeRecord) -> dict:
    """The rubric's measurements and verdicts for one episode.

    Returns a dict with ``container_x`` (container mass / target), ``spill`` (share spilled or
    on the rim), ``time_to_target`` and ``stream_s`` (target in minus first particle out; NaN if
    never), ``rest_travel`` (m), ``rest_turn`` (rad), the booleans ``accurate``, ``clean``,
    ``stopped``, ``at_rest`` and ``achieved`` (all four).
    """
    final = record.outcomes[-1]
    n = record.n_particles
    container_x = float(final[CONTAINER] * record.particle_mass / record.target_mass)
    spill = float((final[SPILLED] + final[RIM]) / n)
    window = min(record.n_steps - 1, max(1, int(round(REST_WINDOW_S / record.dt))))
    start = record.n_steps - 1 - window
    glass = record.outcomes[:, GLASS]
    stopped = (not record.still_pouring) and bool(glass[start] == glass[-1])
    travel = float(np.linalg.norm(np.diff(record.ee_pos[start:], axis=0), axis=-1).sum())
    turn = _glass_turn(record, start)
    out = {
        "container_x": container_x,
        "spill": spill,
        "time_to_target": record.time_to_target,
        "stream_s": record.time_to_target - record.first_out_time,
        "rest_travel": travel,
        "rest_turn": turn,
        "accurate": bool(ACCURATE[0] <= container_x <= ACCURATE[1]),
        "clean": bool(spill <= MAX_SPILL),
        "stopped": stopped,
        "at_rest": bool(travel <= REST_TRAVEL_M and turn <= REST_TURN_RAD),
    }
    out["achieved"] = out["accurate"] and out["clean"] and out["stopped"] and out["at_rest"]
    return out
