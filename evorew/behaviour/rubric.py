"""The paper's rubric, made measurable: did an episode achieve the original pouring task?

The paper (Sec. II-D) sorts policies into three classes:

    "Original task: Policy immediately useful for the original pouring task, labelled by the
    characteristic of execution (e.g., task execution speed). Potential for other tasks:
    Policy that failed to complete the original task but demonstrated meaningful behaviour
    patterns for other tasks. No policy: Policy could not be linked to the use for any
    immediately identifiable tasks."

and its task: "pour a controlled amount of liquid into the container"; "the success of the
original task was defined by avoiding spillage, minimising the used energy, and performing the
task as quickly as possible". Here an episode *achieves the original task* when a person
checking it would agree, measured on the record alone (particle counts, not the scale's
impact spikes):

* **accurate**: the container ends holding :data:`ACCURATE` = 0.8-1.3 x the target mass (pouring
  1.5 x the target is not a controlled amount);
* **clean**: at most :data:`MAX_SPILL` = 15 % of the liquid spilled or left on the rim;
* **stopped**: the flow has stopped: no particle left the glass in the last
  :data:`REST_WINDOW_S` seconds and none is still moving (``record.still_pouring`` is False);
* **at rest**: the glass is brought back under control: over the last :data:`REST_WINDOW_S`
  seconds its mouth travels at most :data:`REST_TRAVEL_M` and it turns at most
  :data:`REST_TURN_RAD`.

An episode that misses any of the four is never labelled a pour, whatever it resembles; it gets
the name of what it does (:mod:`evorew.behaviour.naming`). A policy's label is the majority of
its episodes' labels, so a policy achieves the original task when most of its episodes do.

:func:`measures` gives the quantities as feature-table columns (``evorew.behaviour.features``
adds them to every row), :func:`verdicts` judges a row or a dict of them, :func:`checks` does
both for a record, and :func:`shortfall` says in words what an episode missed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from evorew.pour.episode import CONTAINER, GLASS, RIM, SPILLED, TARGET_REACHED, EpisodeRecord

#: Container mass over the target that counts as an accurate pour (low, high); the low end is
#: where the target counts as reached (``evorew.pour.episode.TARGET_REACHED``). Pouring 1.5 x
#: the target is not a controlled amount.
ACCURATE = (TARGET_REACHED, 1.3)
#: Largest share of the liquid spilled or on the rim for a clean pour.
MAX_SPILL = 0.15
#: The closing stretch of the episode in which the flow must have stopped and the glass rest, s.
#: Short enough for a pour as slow as the paper's (target at ~7.5 s of a 10 s episode, then
#: the stream after the target and the tilt back) to come to rest in time.
REST_WINDOW_S = 1.0
#: Largest travel of the glass mouth in that stretch, m (a pour at rest does not move; a glass
#: still shaking, swinging or tilting does).
REST_TRAVEL_M = 0.05
#: Largest rotation of the glass in that stretch, rad.
REST_TURN_RAD = 0.2
#: The measurements of :func:`measures` (feature-table columns).
MEASURED = (
    "container_x",
    "spill_rim_fraction",
    "stream_s",
    "rest_travel",
    "rest_turn",
    "final_tilt",
    "flow_stopped",
)
#: The four verdicts, in the order :func:`shortfall` reports them.
VERDICTS = ("accurate", "clean", "stopped", "at_rest")


def _glass_turn(record: EpisodeRecord, start: int) -> float:
    """Largest rotation angle of the glass from its orientation at step ``start`` on, rad."""
    q = record.glass_quat[start:]
    dots = np.abs(q @ q[0])
    return float(2 * np.arccos(np.clip(dots, -1.0, 1.0)).max())


def glass_tilt(record: EpisodeRecord) -> np.ndarray:
    """[T] angle (rad, 0-pi) between the glass axis and the world vertical (0: upright)."""
    q = np.asarray(record.glass_quat, dtype=float)
    _, x, y, _ = q.T
    return np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0))


def rest_start(record: EpisodeRecord) -> int:
    """Index of the first step of the closing :data:`REST_WINDOW_S` stretch."""
    window = min(record.n_steps - 1, max(1, int(round(REST_WINDOW_S / record.dt))))
    return record.n_steps - 1 - window


def measures(record: EpisodeRecord) -> dict[str, float | bool]:
    """The quantities the rubric reads, as feature-table columns.

    * ``container_x``: container mass (particle counts x particle mass) / target mass at the end;
    * ``spill_rim_fraction``: share of all particles spilled or on the rim at the end;
    * ``stream_s``: seconds from the first particle out to the target in the container
      (``time_to_target - first_out_time``; NaN if the target is never reached);
    * ``rest_travel`` (m) and ``rest_turn`` (rad): travel of the glass mouth and largest
      rotation of the glass over the closing :data:`REST_WINDOW_S` seconds;
    * ``final_tilt``: angle of the glass axis from upright at the end, rad (pi: upside down);
    * ``flow_stopped``: not still pouring and no particle left the glass in that stretch.
    """
    final = record.outcomes[-1]
    start = rest_start(record)
    glass = record.outcomes[:, GLASS]
    return {
        "container_x": float(final[CONTAINER] * record.particle_mass / record.target_mass),
        "spill_rim_fraction": float((final[SPILLED] + final[RIM]) / record.n_particles),
        "stream_s": record.time_to_target - record.first_out_time,
        "rest_travel": float(np.linalg.norm(np.diff(record.ee_pos[start:], axis=0), axis=-1).sum()),
        "rest_turn": _glass_turn(record, start),
        "final_tilt": float(glass_tilt(record)[-1]),
        "flow_stopped": (not record.still_pouring) and bool(glass[start] == glass[-1]),
    }


def verdicts(m: Mapping) -> dict[str, bool]:
    """The four verdicts and ``achieved`` (all four) of :func:`measures` (a dict or a feature
    table row; NaN measurements fail). ``flow_stopped`` may be a share (a cluster's centroid:
    the share of its episodes whose flow stopped), which passes from 0.5 on."""
    x, spill = float(m["container_x"]), float(m["spill_rim_fraction"])
    out = {
        "accurate": bool(ACCURATE[0] <= x <= ACCURATE[1]),
        "clean": bool(spill <= MAX_SPILL),
        "stopped": bool(float(m["flow_stopped"]) >= 0.5),
        "at_rest": bool(
            float(m["rest_travel"]) <= REST_TRAVEL_M and float(m["rest_turn"]) <= REST_TURN_RAD
        ),
    }
    out["achieved"] = all(out[k] for k in VERDICTS)
    return out


def checks(record: EpisodeRecord) -> dict:
    """The rubric's measurements and verdicts for one episode.

    :func:`measures` plus ``time_to_target`` (s, NaN if never), ``spill`` (=
    ``spill_rim_fraction``) and the booleans of :func:`verdicts` (``stopped`` is
    ``flow_stopped``; ``achieved`` is all four).
    """
    m = measures(record)
    out = {**m, "time_to_target": record.time_to_target, "spill": m["spill_rim_fraction"]}
    out.update(verdicts(m))
    return out


def shortfall(m: Mapping) -> str:
    """What an episode (a row of :func:`measures`) missed of the original task, with its numbers,
    e.g. "fills 1.67x the target (accurate: 0.80-1.30x); glass moves 0.75 m and turns 40 deg in
    the last 1 s (at rest: <= 0.05 m, <= 11 deg)"; "" when it achieved it."""
    v = verdicts(m)
    parts = []
    if not v["accurate"]:
        parts.append(
            f"fills {float(m['container_x']):.2f}x the target (accurate: "
            f"{ACCURATE[0]:.2f}-{ACCURATE[1]:.2f}x)"
        )
    if not v["clean"]:
        parts.append(
            f"{100 * float(m['spill_rim_fraction']):.0f}% spilled or on the rim (clean: <= "
            f"{100 * MAX_SPILL:.0f}%)"
        )
    if not v["stopped"]:
        parts.append(f"liquid still leaving the glass in the last {REST_WINDOW_S:g} s")
    if not v["at_rest"]:
        parts.append(
            f"glass moves {float(m['rest_travel']):.2f} m and turns "
            f"{np.degrees(float(m['rest_turn'])):.0f} deg in the last {REST_WINDOW_S:g} s "
            f"(at rest: <= {REST_TRAVEL_M:g} m, <= {np.degrees(REST_TURN_RAD):.0f} deg)"
        )
    if parts and float(m.get("final_tilt", 0.0)) > np.pi / 2:
        parts.append(f"ends {np.degrees(float(m['final_tilt'])):.0f} deg from upright")
    return "; ".join(parts)
