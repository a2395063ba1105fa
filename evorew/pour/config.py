"""Configuration of the pouring task."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

#: How actions become controls (``evorew.pour.actions``).
ACTION_MODES = ("glass_pose", "torque", "joint_delta")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The pouring task. Lengths in metres, masses in kg, times in seconds.

    The default particle count (24) was chosen by measurement: it gives a visible stream and a
    4 % mass resolution on the scale; contact cost grows faster than linearly with particles
    (32 cost 1.5x and 64 cost 3x as much per step; BENCHMARKS.md, benchmarks/env_throughput.py).

    The liquid is a volume in the glass that pours over the lip as a stream of particles
    (``evorew.pour.liquid``), the only liquid model.
    """

    #: Keys of earlier versions, with the value that meant today's task and why the key went
    #: (``evorew.config.from_dict`` drops the first and refuses any other value with the reason).
    RETIRED_KEYS: ClassVar[dict[str, tuple[object, str]]] = {
        "liquid": (
            "stream",
            "the first liquid, 'particles' (contact spheres from the start, emptying as one "
            "avalanche), was retired (issue 17); the stream liquid (evorew.pour.liquid) is the "
            "only model: remove the key, and re-run what was made with the particle liquid",
        )
    }

    n_particles: int = 24
    """Number of liquid particles (spheres on three slide joints each)."""
    particle_radius: float = 0.009
    """Radius of each particle."""
    liquid_mass: float = 0.2
    """Total mass of all particles (what the glass holds)."""
    target_fraction: float = 0.6
    """Target pour mass as a share of ``liquid_mass`` (must be below 1)."""
    discharge_coefficient: float = 0.15
    """Weir discharge coefficient of the liquid over the glass's lip (0.6 is water
    over a sharp lip; smaller pours more slowly at the same tilt, like a more viscous liquid).
    0.15 gives a 2 s stream to the target at a steady 0.25 rad/s tip (water 1.5 s;
    benchmarks/liquid_flow.py)."""
    control_hz: float = 25.0
    """Control rate; the policy acts once per control step. 25 Hz learns the controlled pour
    where 50 Hz did not (per-step exploration noise at 50 Hz jitters the glass and the
    deterministic policy then under-pours; BENCHMARKS.md) and still resolves the 2.5-4.5 Hz
    shaking of mixing."""
    physics_dt: float = 0.01
    """MuJoCo time step. 10 ms keeps particles stable and out of the walls at half the cost of
    5 ms; 20 ms lets particles tunnel through the container floor (benchmarks/physics_dt.py)."""
    episode_seconds: float = 10.0
    """Episode length; episodes never end early."""
    action_mode: str = "glass_pose"
    """``glass_pose``: actions are a pose of the glass (offset, tilt, yaw, side roll), rate
    limited and tracked through IK by the joint servos. ``torque``: joint torques over their
    limits, on top of gravity compensation (the paper's choice). ``joint_delta``: actions move
    joint targets tracked by the servos. See ``evorew.pour.actions``."""
    pose_position_range: tuple[float, float, float] = (0.15, 0.15, 0.12)
    """``glass_pose``: the glass centre's offset from home at an action of +-1 (x, y, z), m."""
    pose_tilt_range: tuple[float, float] = (-0.4, 2.6)
    """``glass_pose``: the tilt towards the container at actions -1 and +1, rad (liquid starts
    to flow near 1.2 rad with a full glass)."""
    pose_turn_range: float = 0.6
    """``glass_pose``: yaw and side roll at an action of +-1, rad."""
    pose_filter_s: float = 0.1
    """``glass_pose``: time constant of the first-order filter on the asked-for pose, s (0: none).
    It averages per-step exploration noise before the rate limiter, so that the deterministic
    policy does what the stochastic one learnt to do (BENCHMARKS.md)."""
    pose_speed: float = 0.3
    """``glass_pose``: the commanded centre moves at most this fast, m/s."""
    pose_turn_rate: float = 0.6
    """``glass_pose``: the commanded tilt towards the container, the yaw and the roll turn at most
    this fast, rad/s: a careful pour (the paper's liquid starts to flow after ~2 s)."""
    pose_untilt_rate: float = 2.0
    """``glass_pose``: the commanded tilt turns back at most this fast, rad/s: stopping the flow
    is quick (the Panda's wrist joints reach 2.6 rad/s)."""
    torque_scale: float = 0.1
    """In ``torque`` mode, an action of 1 commands this share of each joint's torque limit
    (8.7 N m on the shoulder, 1.2 N m on the wrist: plenty on top of gravity compensation; at
    0.25 random exploration flings the glass before anything is learned)."""
    joint_delta_max: float = 0.02
    """In ``joint_delta`` mode, the largest change of a joint target per control step, rad."""
    init_joint_noise: float = 0.02
    """Standard deviation of the per-episode initial joint perturbation, rad."""
    init_tilt: float = 0.0
    """Initial tilt of the glass towards the container, rad (joint 7 turned from the home pose);
    0 is upright, the paper's start."""
    effort_reference: float = 0.1
    """One unit of effort is this share of every joint's torque limit held for one second: the
    effort term is ``E = dt * mean_j (tau_j / (effort_reference * tau_max_j))^2`` per control
    step, so an episode's effort does not depend on the control rate. 0.1 is the torque action
    mode's full scale (8.7 N m shoulder, 1.2 N m wrist). The arm and glass are gravity
    compensated (the liquid's weight included as it pours), so effort is what the motion and
    the lightened glass ask of the servos: a smooth pour costs 0.04-0.09 whatever its pace
    (0.04 at 0.3 rad/s, 0.08 at 3 rad/s; most of it is holding the lighter glass after the
    pour), shaking the glass 1.3-2.4 (``evorew.reward``; ``benchmarks/reward_optimum.py``)."""
    overfill_penalty: float = 2.0
    """Slope of the accuracy credit past the target (``evorew.reward.credited_fraction``): an
    overfill costs twice an underfill of the same size, since liquid poured too much cannot be
    taken back (at 1, the learnt pours ended 1.2-1.4 x the target; BENCHMARKS.md)."""
    rim_band: float = 0.06
    """Width of the band outside the container's walls that counts as the rim."""
    container_offset: tuple[float, float] = (0.12, 0.0)
    """Container centre relative to the glass's initial position in the horizontal plane: where
    the liquid lands when joint 7 alone tips the glass (away from the robot, world +x)."""

    def __post_init__(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ValueError(f"TaskConfig: {msg}")

        need(
            isinstance(self.n_particles, int) and 1 <= self.n_particles <= 64,
            f"n_particles must be an integer in [1, 64], got {self.n_particles!r}",
        )
        need(
            0.004 <= self.particle_radius <= 0.015,
            f"particle_radius must be in [0.004, 0.015] m, got {self.particle_radius}",
        )
        need(self.liquid_mass > 0, f"liquid_mass must be > 0, got {self.liquid_mass}")
        need(
            0 < self.discharge_coefficient <= 1,
            f"discharge_coefficient must be in (0, 1], got {self.discharge_coefficient}",
        )
        need(
            0 < self.target_fraction < 1,
            f"target_fraction must be in (0, 1), got {self.target_fraction}",
        )
        need(self.physics_dt > 0 and self.control_hz > 0, "physics_dt and control_hz must be > 0")
        ratio = 1.0 / (self.control_hz * self.physics_dt)
        need(
            abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
            f"1 / (control_hz * physics_dt) must be a whole number of substeps, got {ratio:.3f}",
        )
        need(self.episode_seconds * self.control_hz >= 2, "episode_seconds too short")
        need(
            self.action_mode in ACTION_MODES,
            f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}",
        )
        need(0 < self.torque_scale <= 1, f"torque_scale must be in (0, 1], got {self.torque_scale}")
        need(self.joint_delta_max > 0, "joint_delta_max must be > 0")
        object.__setattr__(
            self, "pose_position_range", tuple(float(v) for v in self.pose_position_range)
        )
        object.__setattr__(self, "pose_tilt_range", tuple(float(v) for v in self.pose_tilt_range))
        need(
            len(self.pose_position_range) == 3 and min(self.pose_position_range) > 0,
            f"pose_position_range must be 3 positive lengths, got {self.pose_position_range}",
        )
        need(
            len(self.pose_tilt_range) == 2 and self.pose_tilt_range[0] < self.pose_tilt_range[1],
            f"pose_tilt_range must be (low, high) with low < high, got {self.pose_tilt_range}",
        )
        need(self.pose_turn_range > 0, "pose_turn_range must be > 0")
        need(self.pose_filter_s >= 0, "pose_filter_s must be >= 0 (0: no filter)")
        need(
            self.pose_speed > 0 and self.pose_turn_rate > 0 and self.pose_untilt_rate > 0,
            "pose_speed, pose_turn_rate and pose_untilt_rate must be > 0",
        )
        need(self.init_joint_noise >= 0, "init_joint_noise must be >= 0")
        need(0 <= self.init_tilt <= 1.5, f"init_tilt must be in [0, 1.5] rad, got {self.init_tilt}")
        need(self.overfill_penalty >= 0, "overfill_penalty must be >= 0")
        need(0 < self.effort_reference <= 1, "effort_reference must be in (0, 1]")
        need(self.rim_band > 0, "rim_band must be > 0")
        object.__setattr__(self, "container_offset", tuple(float(v) for v in self.container_offset))

    @property
    def n_substeps(self) -> int:
        return int(round(1.0 / (self.control_hz * self.physics_dt)))

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def episode_steps(self) -> int:
        return int(round(self.episode_seconds * self.control_hz))

    @property
    def particle_mass(self) -> float:
        return self.liquid_mass / self.n_particles

    @property
    def target_mass(self) -> float:
        return self.liquid_mass * self.target_fraction
