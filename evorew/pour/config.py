"""Configuration of the pouring task."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

#: How actions become controls (``evorew.pour.actions``).
ACTION_MODES = ("glass_pose", "torque", "joint_delta")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The pouring task. Lengths in metres, masses in kg, times in seconds.

    The liquid is a volume in the glass that sloshes and pours over the lip as a stream of
    particles (``evorew.pour.liquid``), the only liquid model.
    """

    #: Keys of earlier versions, with the value that meant today's task and why the key went
    #: (``evorew.config.from_dict`` drops the first and refuses any other value with the reason).
    RETIRED_KEYS: ClassVar[dict[str, tuple[object, str]]] = {
        "liquid": (
            "stream",
            "the first liquid, 'particles' (contact spheres from the start, emptying as one "
            "avalanche), was retired; the stream liquid (evorew.pour.liquid) is the only "
            "model: remove the key, and re-run what was made with the particle liquid",
        )
    }

    n_particles: int = 84
    """Number of liquid particles (spheres on three slide joints each). 84 makes one particle
    2 % of the 120 g target, so the accuracy credit is close to continuous; spheres still in the
    glass are contact-free, so the step cost is that of the ones poured
    (benchmarks/env_throughput.py)."""
    particle_radius: float = 0.009
    """Radius of each particle."""
    liquid_mass: float = 0.2
    """Nominal mass of the liquid in the glass at the start (an episode draws its own,
    ``liquid_mass_spread``); the target is ``target_fraction`` of this nominal mass."""
    target_fraction: float = 0.6
    """Target pour mass as a share of the nominal ``liquid_mass`` (must be below 1)."""
    discharge_coefficient: float = 0.15
    """Nominal weir discharge coefficient of the liquid over the glass's lip (0.6 is water over
    a sharp lip; smaller pours more slowly at the same tilt, like a more viscous liquid). 0.15
    gives a 2 s stream to the target at a steady 0.25 rad/s tip (water 1.5 s;
    benchmarks/liquid_flow.py). Episodes draw theirs from ``discharge_range``."""
    viscosity: float = 1.0e-4
    """Nominal kinematic viscosity of the liquid, m^2/s (1e-4: a light syrup, 100 cSt; water is
    1e-6). It sets the slosh damping (``evorew.pour.liquid``): damping ratio 0.06 here, 0.006
    for water. Episodes draw theirs from ``viscosity_range``."""
    slosh: bool = True
    """The liquid's surface sloshes (its first mode, a damped oscillator driven by the glass's
    motion; ``evorew.pour.liquid``); False: it is perpendicular to the effective gravity at
    once."""
    randomise: bool = True
    """Episodes differ, as real pours do (ManiSkill2's Pour draws its liquid per episode): each
    draws, from its own seed, the amount of liquid (``liquid_mass_spread``), its discharge
    coefficient and viscosity (``discharge_range``, ``viscosity_range``) and the container's
    position (``container_jitter``). None of it is in the policy's observation. False: every
    episode has the nominal liquid and container."""
    liquid_mass_spread: float = 0.1
    """Relative half-range of the per-episode liquid amount (uniform, 0.1: +-10 %)."""
    discharge_range: tuple[float, float] = (0.10, 0.22)
    """Per-episode discharge coefficient, uniform in this range (a syrup thinner or thicker
    than the nominal 0.15 by about half)."""
    viscosity_range: tuple[float, float] = (5.0e-5, 2.0e-4)
    """Per-episode kinematic viscosity, log-uniform in this range, m^2/s (50-200 cSt)."""
    container_jitter: float = 0.02
    """Half-range of the container's per-episode displacement in x and y, m (uniform)."""
    scale_rate_hz: float = 0.0
    """Output rate of the scale's load-cell ADC, conversions per second (0: a continuous
    reading, smoothed by ``scale_filter_s``). A kitchen scale's HX711 runs at 10 samples/s
    (its RATE pin low; Avia Semiconductor, *HX711 24-bit ADC for weigh scales*, datasheet:
    output data rate 10 SPS): each conversion integrates the load over its 0.1 s period (a
    sigma-delta converter averages over its conversion time) and the display holds it until
    the next (``evorew.pour.load_cell``). The conversions run on the scale's own clock: with
    ``randomise`` every episode draws their phase against the control steps, so a reading is
    0-0.1 s old when the policy sees it. 10 is the more faithful scale; the default stays 0
    until the task is next revised, since the shipped baseline, the zoo and the stored speed
    reference were made with the 0.1 s filter (BENCHMARKS.md, "Session 6")."""
    scale_filter_s: float = 0.1
    """Time constant of the first-order low-pass filter on the scale's display, s (0: none).
    With ``scale_rate_hz`` 0 it stands for the ADC's averaging (a kitchen scale's HX711 at 10
    samples/s shows a reading averaged over about 0.1 s; the impact transients of the first
    drops still show); with the conversions modelled, it is a firmware's extra smoothing on top
    (0 for none). The policy observes the display; the accuracy term reads the scale's force
    itself."""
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
    pose_zero: str = "mid"
    """``glass_pose``: what an action of 0 asks for: ``"mid"``, the middle of every range (a
    tilt of 1.1 rad, near the flow threshold, the usual rescaling of [-1, 1]), or ``"home"``,
    the home pose (upright). An untrained policy's actions are near 0: from ``"home"`` its
    exploration never tips the glass far enough to pour and PPO learns nothing in 1.2M steps
    (BENCHMARKS.md)."""
    pose_turn_range: float = 0.6
    """``glass_pose``: yaw and side roll at an action of +-1, rad."""
    pose_filter_s: float = 0.3
    """``glass_pose``: time constant of the first-order filter on the asked-for pose, s (0: none).
    It averages per-step exploration noise (gain 0.15 at the liquid's 3.6 Hz slosh mode, 0.4
    at 0.1 s), so that the deterministic policy does what the stochastic one learnt to do.
    Behind 0.1 s the learnt pour leant on the surges its noise made and its mean stopped at
    0.3-0.8 x the target, even with the noise annealed; 0.3 s with the noise annealed gives the
    shipped 10/10 baseline. It also smooths the tip-back, which makes pours up to 1.4 rad/s
    accurate (BENCHMARKS.md, "Make the weights matter")."""
    pose_speed: float = 1.7
    """``glass_pose``: the commanded centre moves at most this fast, m/s: the Panda's Cartesian
    translation limit (Franka FCI documentation, "Limits for Panda": 1.7 m/s). The joint
    velocity and acceleration limits (``evorew.pour.robot``) bind first."""
    pose_turn_rate: float = 2.5
    """``glass_pose``: the commanded tilt towards the container, the yaw and the roll turn at most
    this fast, rad/s: the Panda's Cartesian rotation limit (FCI, 2.5 rad/s). The robot, not the
    task, sets the pace: joint 7 reaches 2.61 rad/s at 20 rad/s^2."""
    pose_untilt_rate: float = 2.5
    """``glass_pose``: the commanded tilt turns back at most this fast, rad/s (the same
    Cartesian rotation limit)."""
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
    effort_reference: float = 0.25
    """One unit of effort is this share of every joint's torque limit held for one second: the
    effort term is ``E = dt * mean_j (tau_j / (effort_reference * tau_max_j))^2`` per control
    step, so an episode's effort does not depend on the control rate. ``tau`` is the torque the
    motors apply (``effort_gravity``): holding the arm and the full glass still at the home
    pose costs 0.30 per second, 3.0 per episode, so at the grid's largest w_e = 1 a whole
    episode of holding costs about a third of the best accuracy credit (w_a = 10); the grid
    spans from effort ignored (w_e = 0) to effort a real part of the return. Holding the glass
    15 cm nearer the robot halves the holding cost, the motion's inertial torques add to it."""
    effort_gravity: bool = True
    """E counts the torques the arm's motors apply, its own weight, the glass's and the
    liquid's included, as the paper's Isaac Lab Panda (gravity on, torque actions) and a real
    Panda's joint torque sensors do. False: only the servo torques on top of the gravity
    compensation (the controller's share)."""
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
            isinstance(self.n_particles, int) and 1 <= self.n_particles <= 256,
            f"n_particles must be an integer in [1, 256], got {self.n_particles!r}",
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
            len(self.pose_tilt_range) == 2
            and self.pose_tilt_range[0] < 0 < self.pose_tilt_range[1],
            f"pose_tilt_range must be (low, high) with low < 0 < high (an action of 0 is "
            f"upright), got {self.pose_tilt_range}",
        )
        need(self.pose_turn_range > 0, "pose_turn_range must be > 0")
        need(
            self.pose_zero in ("mid", "home"),
            f"pose_zero must be 'mid' or 'home', got {self.pose_zero!r}",
        )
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
        need(self.viscosity > 0, f"viscosity must be > 0 m^2/s, got {self.viscosity}")
        need(
            0 <= self.liquid_mass_spread < 0.5,
            f"liquid_mass_spread must be in [0, 0.5), got {self.liquid_mass_spread}",
        )
        for name, lo, hi in (
            ("discharge_range", 0.0, 1.0),
            ("viscosity_range", 0.0, 1.0),
        ):
            v = tuple(float(x) for x in getattr(self, name))
            object.__setattr__(self, name, v)
            need(
                len(v) == 2 and lo < v[0] <= v[1] <= hi,
                f"{name} must be (low, high) with {lo} < low <= high <= {hi}, got {v}",
            )
        need(
            0 <= self.container_jitter <= 0.05,
            f"container_jitter must be in [0, 0.05] m, got {self.container_jitter}",
        )
        need(self.scale_filter_s >= 0, "scale_filter_s must be >= 0 (0: no filter)")
        need(
            self.scale_rate_hz == 0 or 1.0 <= self.scale_rate_hz <= 1000.0,
            f"scale_rate_hz must be 0 (a continuous reading) or in [1, 1000] conversions per "
            f"second, got {self.scale_rate_hz}",
        )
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
