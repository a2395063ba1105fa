"""The one source of truth for what the task measures, vectorised over a batch of simulations.

The batched training environment, the dm_env task, the Gymnasium wrapper and every evaluator call
:func:`measure` on plain physics arrays; nothing else computes accuracy, effort or particle
outcomes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evorew import reward as reward_lib
from evorew.pour import props
from evorew.pour.episode import CONTAINER, GLASS, OUTCOMES, RIM, SPILLED

GRAVITY = 9.81
#: Particles within this many radii of the glass interior still count as in the glass (at the lip).
GLASS_MARGIN_RADII = 0.5
#: Particles up to this many radii above the container's rim, inside its walls, count as in it.
CONTAINER_MARGIN_RADII = 1.0
#: Particles higher than this many radii above the rim are in flight, not on the rim band.
RIM_HEIGHT_RADII = 3.0


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Constants that :func:`measure` needs (all SI)."""

    container_centre: np.ndarray  # [3] inner floor centre, world
    container_inner_half: float
    container_wall_height: float
    container_wall: float
    rim_band: float
    glass_inner_half: float
    glass_inner_half_height: float
    particle_radius: float
    particle_mass: float
    n_particles: int
    target_mass: float
    effort_scale: float  # control_dt / effort_reference^2: E = effort_scale * mean (tau/tau_max)^2
    tare: float  # N
    overfill_penalty: float

    def to_meta(self) -> dict:
        """The container description stored in every EpisodeRecord's ``meta``."""
        return {
            "center": [float(v) for v in self.container_centre],
            "inner_half": [self.container_inner_half, self.container_inner_half],
            "wall_height": self.container_wall_height,
            "wall": self.container_wall,
            "rim_band": self.rim_band,
        }


def make_geometry(config, layout) -> Geometry:
    """Geometry for a :class:`~evorew.pour.config.TaskConfig` and a compiled scene layout."""
    return Geometry(
        container_centre=np.asarray(layout.container_centre, dtype=np.float64),
        container_inner_half=props.CONTAINER_INNER_HALF,
        container_wall_height=props.CONTAINER_WALL_HEIGHT,
        container_wall=props.CONTAINER_WALL,
        rim_band=config.rim_band,
        glass_inner_half=props.GLASS_INNER_HALF,
        glass_inner_half_height=props.GLASS_INNER_HALF_HEIGHT,
        particle_radius=config.particle_radius,
        particle_mass=config.particle_mass,
        n_particles=config.n_particles,
        target_mass=config.target_mass,
        effort_scale=config.control_dt / config.effort_reference**2,
        tare=layout.tare,
        overfill_penalty=config.overfill_penalty,
    )


@dataclasses.dataclass(frozen=True)
class Measurement:
    """Per-simulation measurements of one control step (shapes ``[N]`` unless noted)."""

    time: np.ndarray  # s since the episode start
    scale_force: np.ndarray  # tared scale z-force, N
    mass: np.ndarray  # (force - tare) / g, kg
    fraction: np.ndarray  # mass / target mass
    credit: np.ndarray  # credited_fraction(fraction): the running accuracy credit
    accuracy: np.ndarray  # A: credit - previous credit
    effort: np.ndarray  # E: dt * mean_j (tau_j / (ref * tau_max_j))^2 (see TaskConfig)
    classes: np.ndarray  # [N, P] int8 outcome class per particle (episode.OUTCOMES)
    counts: np.ndarray  # [N, 4] particles per class

    def terms(self) -> np.ndarray:
        """[N, 3] float32 reward terms in ``evorew.reward.TERMS`` order."""
        return np.stack([self.accuracy, self.time, self.effort], axis=-1).astype(np.float32)


def classify(
    particle_pos: np.ndarray,
    glass_pos: np.ndarray,
    glass_mat: np.ndarray,
    geom: Geometry,
    container_centre: np.ndarray | None = None,
) -> np.ndarray:
    """Outcome class of every particle.

    Args:
      particle_pos: [N, P, 3] world positions.
      glass_pos: [N, 3] glass centre; glass_mat: [N, 3, 3] glass orientation (columns = axes).
      container_centre: [N, 3] each simulation's container inner floor centre (default: the
        geometry's nominal one).
    Returns:
      [N, P] int8 in (GLASS, CONTAINER, RIM, SPILLED).
    """
    r = geom.particle_radius
    local = np.einsum("nji,npj->npi", glass_mat, particle_pos - glass_pos[:, None, :])
    in_glass = (
        (np.abs(local[..., 0]) <= geom.glass_inner_half + GLASS_MARGIN_RADII * r)
        & (np.abs(local[..., 1]) <= geom.glass_inner_half + GLASS_MARGIN_RADII * r)
        & (np.abs(local[..., 2]) <= geom.glass_inner_half_height + GLASS_MARGIN_RADII * r)
    )
    centre = geom.container_centre if container_centre is None else container_centre[:, None, :]
    rel = particle_pos - centre
    cheb = np.maximum(np.abs(rel[..., 0]), np.abs(rel[..., 1]))
    top = geom.container_wall_height
    in_container = (
        (cheb <= geom.container_inner_half)
        & (rel[..., 2] >= -r)
        & (rel[..., 2] <= top + CONTAINER_MARGIN_RADII * r)
    )
    on_rim = (cheb <= geom.container_inner_half + geom.container_wall + geom.rim_band) & (
        rel[..., 2] <= top + RIM_HEIGHT_RADII * r
    )
    out = np.full(particle_pos.shape[:2], SPILLED, dtype=np.int8)
    out[on_rim] = RIM
    out[in_container] = CONTAINER
    out[in_glass] = GLASS
    return out


def measure(
    particle_pos: np.ndarray,
    glass_pos: np.ndarray,
    glass_mat: np.ndarray,
    scale_raw: np.ndarray,
    torque: np.ndarray,
    time: np.ndarray,
    prev_credit: np.ndarray,
    geom: Geometry,
    container_centre: np.ndarray | None = None,
) -> Measurement:
    """Measure a batch of simulations after a control step.

    Args:
      particle_pos: [N, P, 3]; glass_pos: [N, 3]; glass_mat: [N, 3, 3] (see :func:`classify`).
      scale_raw: [N] raw scale z-force, N (the tare is removed here).
      torque: [N, 7] the joint torques the effort counts, over their limits (tau / tau_max):
        the motors' torques (``TaskConfig.effort_gravity``) or the servos' alone.
      time: [N] seconds since the episode start.
      prev_credit: [N] the credit returned for the previous step (0 at an episode start).
      container_centre: [N, 3] each simulation's container (default: the nominal one).
    """
    force = np.asarray(scale_raw, dtype=np.float64) - geom.tare
    mass = force / GRAVITY
    fraction = mass / geom.target_mass
    credit = reward_lib.credited_fraction(fraction, geom.overfill_penalty)
    classes = classify(particle_pos, glass_pos, glass_mat, geom, container_centre)
    counts = np.stack([(classes == k).sum(-1) for k in range(len(OUTCOMES))], axis=-1)
    effort = geom.effort_scale * np.mean(np.square(torque), axis=-1)
    return Measurement(
        time=np.asarray(time, dtype=np.float64),
        scale_force=force,
        mass=mass,
        fraction=fraction,
        credit=credit,
        accuracy=credit - prev_credit,
        effort=effort,
        classes=classes,
        counts=counts.astype(np.int32),
    )


__all__ = [
    "CONTAINER",
    "GLASS",
    "RIM",
    "SPILLED",
    "Geometry",
    "Measurement",
    "classify",
    "make_geometry",
    "measure",
]
