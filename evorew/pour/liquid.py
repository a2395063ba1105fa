"""The liquid: a volume in the glass that pours over the lip as a stream of particles.

A glass of 24 contact spheres does not pour like a liquid: a layer of spheres is a third of the
glass, so once the top layer clears the lip it all leaves at once (0.3-0.5 s from the first
particle out to the target in the container, whatever the tilt rate; BENCHMARKS.md). Real
liquid is metered by the head over the lip, a fraction of a particle's size. This module
models the liquid *in the glass* as a volume and lets the particles take over once they leave:

* **Free surface, sloshing.** The glass holds a volume ``V`` whose surface is a plane. Its
  normal is not the effective gravity's at once: the surface's slope ``s`` (world horizontal,
  the tangent of its tilt from level) is the first sloshing mode of the liquid, a damped
  oscillator driven by the horizontal acceleration ``a_h`` of the glass at the liquid's
  surface centre (a point fixed in the glass, so the tilting glass's rotation about the wrist
  counts and the level dropping as liquid leaves does not):

      s'' + 2 zeta omega s' + omega^2 s = omega^2 a_h / g,

  the equivalent-pendulum model of lateral sloshing (H. N. Abramson (ed.), *The Dynamic
  Behavior of Liquids in Moving Containers*, NASA SP-106, 1966, ch. 6; F. T. Dodge, *The New
  "Dynamic Behavior of Liquids in Moving Containers"*, SwRI, 2000, ch. 3; the same pendulum is
  the plant of slosh-free robot transport, e.g. L. Moriello et al., "Manipulating liquids with
  robots: a sloshing-free solution", Control Eng. Practice 78, 2018). Held still, ``s`` settles
  at ``a_h / g``: the quasi-static surface perpendicular to ``g - a``. The natural frequency is
  the rectangular tank's first mode, ``omega^2 = (g pi / L) tanh(pi h / L)`` (``L`` the glass's
  inner width, ``h`` the liquid's depth: 3.6 Hz half full), and the damping ratio that of a
  viscous liquid in a smooth tank, ``zeta = delta / (2 pi)`` with the logarithmic decrement
  ``delta = 4.98 nu^(1/2) R^(-3/4) g^(-1/4)`` (Stephens, Leonard and Perry, NASA TN D-1367,
  1962; SP-106 eq. 4.7; ``R`` the tank's half width, ``nu`` the kinematic viscosity): 0.006 for
  water, 0.06 for a 100 cSt syrup. The oscillator is advanced exactly over each control step
  (zero-order hold on the forcing), so it is stable at 25 Hz. The surface's level ``c`` along its
  normal ``n`` (glass frame) solves ``vol{x in glass : n . x <= c} = V`` (closed form for a box
  cut by a plane; safeguarded Newton in c). So a fast tilt, a jerk or an abrupt stop surges
  liquid over the lip.
* **Outflow over the lip** (sharp-crested weir): where the surface stands a head ``h`` above the
  rim, liquid leaves at ``q = (2/3) Cd sqrt(2 g) h^(3/2)`` per metre of rim; the rate ``Q`` is its
  integral over the rim, capped by the orifice flow of the whole mouth ``Cd A sqrt(2 g h_max)``.
  So the rate grows with the tilt, a held tilt pours until the surface reaches the lip and then
  stops, and tipping back stops the flow at once.
* **The stream is particles.** Every particle's worth of outflow turns one of the liquid's
  spheres into a physical body just past the deepest point of the lip, moving with the glass
  plus the stream's speed ``sqrt(g h)``. From then on it is ordinary MuJoCo contact physics: it
  falls, lands in the container (the scale weighs it), on the rim, or beside it.
* **Ghosts.** Spheres still in the glass are not simulated: the simulation keeps them parked,
  weightless, without contacts and asleep (``evorew.pour.batch.pour_liquid``), and
  :meth:`Pourer.ghost_positions` gives their places in the lowest slots of a lattice inside the
  glass (lowest along ``-n``), so records, renderings and the outcome classes show the liquid
  where it is.

Everything here is numpy, vectorised over ``N`` simulations, and deterministic.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evorew.pour import props

#: Density of the liquid, kg / m^3 (water; the volume follows from ``liquid_mass``).
DENSITY = 1000.0
GRAVITY = np.array([0.0, 0.0, -9.81])
#: Rim samples per edge of the square mouth for the outflow integral.
RIM_SAMPLES = 16
#: Gap between a new stream particle and the lip, m.
SPAWN_GAP = 0.001
#: Most stream particles released per simulation and control step (at the rim points with the
#: most head; a backlog waits for the next step). 12 a step is 720 g/s of the 200 g liquid,
#: above the mouth's orifice flow at full tilt (about 410 g/s at Cd 0.15, 600 g/s at 0.22), so
#: the cap never holds the stream back.
MAX_SPAWN = 12
#: Time constant of the low-pass filter on the glass acceleration that sets the effective
#: gravity's magnitude in the weir law (finite differences of the glass position are noisy at
#: the control rate), s. The surface's direction follows the slosh oscillator instead.
ACCEL_FILTER = 0.05
#: Kinematic viscosity of water, m^2/s (the 4.98 nu^0.5 decrement's reference liquid).
WATER_VISCOSITY = 1.0e-6
#: The effective gravity never drops below this share of g (a glass in free fall would
#: otherwise give an undefined surface).
MIN_GRAVITY_SHARE = 0.2
#: Corners of the unit box and their inclusion-exclusion signs (for the volume under a plane).
_CORNERS = np.array(list(np.ndindex(2, 2, 2)), dtype=float)
_SIGNS = (-1.0) ** _CORNERS.sum(-1)


@dataclasses.dataclass(frozen=True)
class LiquidModel:
    """Constants of the liquid model for one task configuration (SI units).

    Attributes:
      half, half_height: inner half-width and half-height of the glass (its frame: z the axis,
        origin the centre, mouth at z = +half_height).
      wall: glass wall thickness.
      radius, n_particles: the spheres.
      volume0: the nominal liquid volume at the start (an episode draws its own,
        :class:`LiquidState.volume0`).
      discharge: nominal weir discharge coefficient ``Cd`` (0.6 for water over a sharp lip;
        smaller is a more viscous liquid).
      viscosity: nominal kinematic viscosity, m^2/s (sets the slosh damping).
      slosh: whether the free surface sloshes (False: it is perpendicular to the effective
        gravity at once, the quasi-static surface).
    """

    half: float
    half_height: float
    wall: float
    radius: float
    n_particles: int
    volume0: float
    discharge: float
    viscosity: float = 1.0e-4
    slosh: bool = True

    @classmethod
    def from_config(cls, config) -> LiquidModel:
        """The model for a :class:`~evorew.pour.config.TaskConfig`."""
        return cls(
            half=props.GLASS_INNER_HALF,
            half_height=props.GLASS_INNER_HALF_HEIGHT,
            wall=props.GLASS_WALL,
            radius=config.particle_radius,
            n_particles=config.n_particles,
            volume0=config.liquid_mass / DENSITY,
            discharge=config.discharge_coefficient,
            viscosity=config.viscosity,
            slosh=config.slosh,
        )

    def __post_init__(self) -> None:
        box = (2 * self.half) ** 2 * 2 * self.half_height
        if not 0 < self.volume0 < box:
            raise ValueError(
                f"the liquid ({self.volume0 * 1e6:.0f} mL) must fit in the glass "
                f"({box * 1e6:.0f} mL); lower liquid_mass"
            )

    # -- geometry -------------------------------------------------------------------------------
    @property
    def extents(self) -> np.ndarray:
        """[3] full inner size of the glass."""
        return np.array([2 * self.half, 2 * self.half, 2 * self.half_height])

    @property
    def particle_volume(self) -> float:
        """Volume of one particle of the nominal liquid."""
        return self.volume0 / self.n_particles

    def rim(self) -> tuple[np.ndarray, float]:
        """Sample points [R, 3] along the mouth's rim (glass frame) and the rim length per point."""
        a, k = self.half, RIM_SAMPLES
        s = (np.arange(k) + 0.5) / k * 2 * a - a
        side, top = np.full(k, a), np.full(k, self.half_height)
        edges = [(s, side), (s, -side), (side, s), (-side, s)]
        return np.concatenate([np.stack([x, y, top], -1) for x, y in edges]), 2 * a / k

    def slots(self) -> np.ndarray:
        """[S, 3] lattice points inside the glass (glass frame) for the particles still in it,
        S >= n_particles; the spacing shrinks below a diameter only if the glass is too small."""
        r, a, h = self.radius, self.half, self.half_height
        spacing = 2 * r + 0.0005
        while True:
            per_row = max(1, int((2 * a - 2 * r) // spacing) + 1)
            layers = max(1, int((2 * h - 2 * r) // spacing) + 1)
            if per_row * per_row * layers >= self.n_particles:
                break
            spacing *= 0.9
        xy = (np.arange(per_row) - (per_row - 1) / 2) * spacing
        z = -h + r + np.arange(layers) * spacing
        gx, gy, gz = np.meshgrid(xy, xy, z, indexing="ij")
        return np.stack([gx.ravel(), gy.ravel(), gz.ravel()], -1)

    def depth(self, volume: np.ndarray) -> np.ndarray:
        """[N] depth of the liquid in the upright glass, m (at least 1 mm)."""
        return np.clip(np.asarray(volume) / (2 * self.half) ** 2, 1e-3, 2 * self.half_height)

    # -- sloshing -------------------------------------------------------------------------------
    def slosh_omega(self, volume: np.ndarray, g: np.ndarray) -> np.ndarray:
        """[N] natural frequency of the first sloshing mode, rad/s:
        ``omega^2 = (g pi / L) tanh(pi h / L)`` (rectangular tank of width ``L``, depth ``h``;
        Abramson, NASA SP-106, eq. 2.18). 22.6 rad/s (3.6 Hz) for 200 mL in this glass."""
        width = 2 * self.half
        k = np.pi / width
        return np.sqrt(g * k * np.tanh(k * self.depth(volume)))

    def slosh_zeta(self, viscosity: np.ndarray) -> np.ndarray:
        """[N] damping ratio of the first mode for kinematic viscosities [N] (m^2/s):
        ``delta / (2 pi)`` with ``delta = 4.98 nu^(1/2) R^(-3/4) g^(-1/4)`` (Stephens, Leonard and
        Perry 1962, NASA SP-106 eq. 4.7, smooth walls, deep liquid; ``R`` the half width)."""
        g = float(np.linalg.norm(GRAVITY))
        delta = 4.98 * np.sqrt(np.asarray(viscosity)) * self.half**-0.75 * g**-0.25
        return np.minimum(delta / (2 * np.pi), 0.99)

    # -- the free surface -----------------------------------------------------------------------
    def volume_below(
        self, up: np.ndarray, level: np.ndarray, with_area: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Volume [N] of the glass interior below the plane ``up . x = level`` (and, with
        ``with_area``, the plane's cross-section area [N] inside the glass, dV / dlevel).

        ``up``: [N, 3] unit vectors in the glass frame. Closed form for a box cut by a plane
        (inclusion-exclusion over the box's eight corners), exact up to a 1e-4 floor on the
        normal's components.
        """
        m = np.maximum(np.abs(up), 1e-4) * self.extents  # [N, 3] the plane in unit-box terms
        shifted = level + m.sum(-1) / 2
        depth = np.maximum(shifted[:, None] - m @ _CORNERS.T, 0.0)  # [N, 8]
        prod = m.prod(-1)
        vol = (depth**3 @ _SIGNS) / (6.0 * prod) * self.extents.prod()
        if not with_area:
            return vol
        return vol, (depth**2 @ _SIGNS) / (2.0 * prod) * self.extents.prod()

    def level(self, up: np.ndarray, volume: np.ndarray, iters: int = 12) -> np.ndarray:
        """Level [N] of the free surface along ``up`` [N, 3] (glass frame) for volumes [N].

        Safeguarded Newton on the closed-form volume (bisection whenever a Newton step leaves
        the bracket); 12 iterations reach well under a micrometre.
        """
        hi = (np.abs(up) * self.extents / 2).sum(-1)
        lo = -hi
        c = lo + (hi - lo) * volume / self.extents.prod()
        for _ in range(iters):
            v, area = self.volume_below(up, c, with_area=True)
            low = v < volume
            lo, hi = np.where(low, c, lo), np.where(low, hi, c)
            step = c - (v - volume) / np.maximum(area, 1e-12)
            c = np.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
        return c

    def outflow(
        self,
        up: np.ndarray,
        g: np.ndarray,
        volume: np.ndarray,
        discharge: np.ndarray | float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Outflow rate [N] (m^3/s) and the head over every rim sample [N, R] (m, >= 0).

        ``up``: [N, 3] glass-frame normal of the surface; ``g``: [N] effective gravity, m/s^2;
        ``discharge``: [N] coefficients (default: the model's).
        """
        cd = self.discharge if discharge is None else np.asarray(discharge)
        rim, ds = self.rim()
        level = self.level(up, volume)
        head = np.maximum(level[:, None] - up @ rim.T, 0.0)
        weir = (2.0 / 3.0) * cd * np.sqrt(2.0 * g) * (head**1.5).sum(-1) * ds
        orifice = cd * (2 * self.half) ** 2 * np.sqrt(2.0 * g * head.max(-1))
        rate = np.where(volume > 0, np.minimum(weir, orifice), 0.0)
        return rate, head


def oscillator_step(
    y: np.ndarray, v: np.ndarray, omega: np.ndarray, zeta: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact step ``dt`` of ``y'' + 2 zeta omega y' + omega^2 y = 0`` (underdamped, zeta < 1).

    ``y``, ``v``: [N, K] displacement and rate; ``omega``, ``zeta``: [N]. Returns the new
    ``(y, v)``; exact for any ``omega dt`` (the state-transition matrix in closed form)."""
    w, z = np.asarray(omega)[:, None], np.asarray(zeta)[:, None]
    wd = w * np.sqrt(1.0 - z**2)
    e = np.exp(-z * w * dt)
    c, s = np.cos(wd * dt), np.sin(wd * dt)
    y1 = e * ((c + z * w / wd * s) * y + s / wd * v)
    v1 = e * (-(w**2) / wd * s * y + (c - z * w / wd * s) * v)
    return y1, v1


@dataclasses.dataclass
class LiquidState:
    """Per-simulation state of the liquid (arrays over ``N``; mutated by :class:`Pourer`).

    Attributes:
      volume: [N] liquid still in the glass, m^3.
      volume0, discharge, viscosity: [N] this episode's liquid: its volume at the start (m^3),
        weir discharge coefficient and kinematic viscosity (m^2/s).
      active: [N, P] bool, spheres that have left the glass (physical bodies).
      prev_pos, vel, acc: [N, 3] the glass centre's last position, velocity and filtered
        acceleration (finite differences at the control rate).
      prev_mat: [N, 3, 3] the glass's last orientation.
      surf_vel: [N, 3] the last velocity of the glass-fixed point at the liquid surface's centre
        (the equivalent pendulum's hinge, whose acceleration drives the slosh).
      slope, slope_rate: [N, 2] the sloshing surface's world-horizontal slope (dz/dx, dz/dy
        of its normal's tilt, as ``n ~ (slope, 1)``) and its rate, 1/s.
      rate: [N] the last outflow rate, m^3/s.
    """

    volume: np.ndarray
    volume0: np.ndarray
    discharge: np.ndarray
    viscosity: np.ndarray
    active: np.ndarray
    prev_pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    prev_mat: np.ndarray
    surf_vel: np.ndarray
    slope: np.ndarray
    slope_rate: np.ndarray
    rate: np.ndarray

    @classmethod
    def empty(cls, n: int, p: int) -> LiquidState:
        z = lambda *shape: np.zeros((n, *shape))  # noqa: E731
        return cls(
            z(),
            z(),
            z(),
            z(),
            np.zeros((n, p), bool),
            z(3),
            z(3),
            z(3),
            np.tile(np.eye(3), (n, 1, 1)),
            z(3),
            z(2),
            z(2),
            z(),
        )

    @property
    def particle_volume(self) -> np.ndarray:
        """[N] volume of one particle of each simulation's liquid."""
        return self.volume0 / self.active.shape[1]


@dataclasses.dataclass(frozen=True)
class Release:
    """Spheres to turn into physical stream particles this step (``K`` of them)."""

    sim: np.ndarray  # [K] simulation index
    particle: np.ndarray  # [K] particle index
    pos: np.ndarray  # [K, 3] world position
    vel: np.ndarray  # [K, 3] world velocity


class Pourer:
    """Advances the liquid of ``N`` simulations by one control step at a time.

    The caller (the batched env or the dm_env task) owns the physics; per control step it calls
    :meth:`step` with the glass pose and particle positions and applies what comes back: the
    released spheres get contacts, positions and velocities; the ghosts get positions.
    """

    def __init__(self, model: LiquidModel, n: int, dt: float):
        self.model, self.dt = model, dt
        self.state = LiquidState.empty(n, model.n_particles)
        self._rim, _ = model.rim()
        self._slots = model.slots()

    def reset(
        self,
        ids: np.ndarray,
        glass_pos: np.ndarray,
        glass_mat: np.ndarray | None = None,
        volume0: np.ndarray | None = None,
        discharge: np.ndarray | None = None,
        viscosity: np.ndarray | None = None,
    ) -> None:
        """Full glasses for simulations ``ids`` whose glass centres are at ``glass_pos`` [K, 3]
        (orientation ``glass_mat`` [K, 3, 3], default upright), with this episode's liquid:
        ``volume0``, ``discharge``, ``viscosity`` [K] (default: the model's nominal liquid)."""
        m, s, k = self.model, self.state, len(ids)
        nominal = lambda v, x: np.full(k, x) if v is None else np.asarray(v, float)  # noqa: E731
        s.volume0[ids] = nominal(volume0, m.volume0)
        s.discharge[ids] = nominal(discharge, m.discharge)
        s.viscosity[ids] = nominal(viscosity, m.viscosity)
        s.volume[ids] = s.volume0[ids]
        s.active[ids] = False
        s.prev_pos[ids] = glass_pos
        s.vel[ids] = 0.0
        s.acc[ids] = 0.0
        mat = np.tile(np.eye(3), (k, 1, 1)) if glass_mat is None else glass_mat
        s.prev_mat[ids] = mat
        s.surf_vel[ids] = 0.0
        s.slope[ids] = 0.0
        s.slope_rate[ids] = 0.0
        s.rate[ids] = 0.0

    def _surface_point(self, glass_pos, glass_mat, volume) -> np.ndarray:
        """[N, 3] world position of the liquid surface's centre (upright-equivalent depth along
        the glass axis): the equivalent pendulum's hinge, whose acceleration drives the slosh."""
        m = self.model
        along = m.depth(volume) - m.half_height
        return glass_pos + glass_mat[:, :, 2] * along[:, None]

    def hinge_velocity(self, glass_pos, glass_mat, prev_pos, prev_mat) -> np.ndarray:
        """[N, 3] velocity over the last control step of the glass-fixed point at the liquid
        surface's centre. The point is fixed in the glass for the difference: the tank's motion
        drives the slosh (the pendulum model's forcing is the container's acceleration), not the
        hinge sliding down the glass as the level drops. (Differencing the moving point fed the
        outflow back into the forcing: a surge lowered the level, the sliding hinge read as an
        acceleration and drove a larger surge; with water's light damping the slosh grew
        without bound in a 0.05 rad/s pour; BENCHMARKS.md, "Session 6".)"""
        volume = self.state.volume
        now = self._surface_point(glass_pos, glass_mat, volume)
        before = self._surface_point(prev_pos, prev_mat, volume)
        return (now - before) / self.dt

    def ghost_positions(self, glass_pos: np.ndarray, glass_mat: np.ndarray) -> np.ndarray:
        """[N, P, 3] world positions for every sphere as if it were in the glass: the inactive
        ones, in index order, take the slots lowest along gravity (the others get slot 0)."""
        s = self.state
        up_local = np.einsum("nji,j->ni", glass_mat, -GRAVITY / np.linalg.norm(GRAVITY))
        order = np.argsort(self._slots @ up_local.T, axis=0, kind="stable").T  # [N, S]
        ghosts = ~s.active
        rank = np.clip(np.cumsum(ghosts, axis=1) - 1, 0, None)
        slot = np.take_along_axis(order, rank, axis=1)  # [N, P]
        local = self._slots[slot]  # [N, P, 3]
        return glass_pos[:, None, :] + np.einsum("nij,npj->npi", glass_mat, local)

    def surface_normal(self, g_eff: np.ndarray) -> np.ndarray:
        """[N, 3] world unit normal of the free surface: the sloshing slope, or (no slosh) the
        normal of the effective gravity ``g_eff`` [N, 3]."""
        if not self.model.slosh:
            return -g_eff / np.linalg.norm(g_eff, axis=-1, keepdims=True)
        s = self.state.slope
        n = np.concatenate([s, np.ones((len(s), 1))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def step(
        self, glass_pos: np.ndarray, glass_mat: np.ndarray, particle_pos: np.ndarray
    ) -> Release:
        """Advance one control step.

        Args:
          glass_pos: [N, 3] glass centre; glass_mat: [N, 3, 3] orientation (columns: axes).
          particle_pos: [N, P, 3] current particle positions (to keep new ones apart).
        Returns:
          the spheres to release; :attr:`state` holds the new volumes and ``active`` flags.
        """
        m, s, dt = self.model, self.state, self.dt
        vel = (glass_pos - s.prev_pos) / dt
        acc = (vel - s.vel) / dt
        s.acc += (acc - s.acc) * min(1.0, dt / ACCEL_FILTER)
        hinge_vel = self.hinge_velocity(glass_pos, glass_mat, s.prev_pos, s.prev_mat)
        s.vel, s.prev_pos, s.prev_mat = vel, glass_pos.copy(), glass_mat.copy()
        g_eff = GRAVITY - s.acc
        g_mag = np.linalg.norm(g_eff, axis=-1)
        floor = MIN_GRAVITY_SHARE * np.linalg.norm(GRAVITY)
        g_eff = np.where((g_mag < floor)[:, None], GRAVITY, g_eff)
        g_mag = np.maximum(g_mag, floor)
        self._slosh(hinge_vel, g_mag)
        up_world = self.surface_normal(g_eff)
        up = np.einsum("nji,nj->ni", glass_mat, up_world)
        rate, head = m.outflow(up, g_mag, s.volume, s.discharge)
        s.rate = rate
        s.volume = np.maximum(s.volume - rate * dt, 0.0)
        poured = s.volume0 - s.volume
        due = np.floor(poured / s.particle_volume + 0.5).astype(int)
        owed = np.clip(due, 0, m.n_particles) - s.active.sum(-1)
        # the stream leaves along the gravity's up (the slosh tilts the surface, not the fall)
        fall_up = -g_eff / g_mag[:, None]
        return self._release(
            np.flatnonzero(owed > 0),
            owed,
            head,
            glass_pos,
            glass_mat,
            fall_up,
            g_mag,
            particle_pos,
        )

    def _slosh(self, hinge_vel, g_mag) -> None:
        """Advance the first sloshing mode by one control step (module docstring), driven by
        the hinge's acceleration (``hinge_vel`` [N, 3], this step's velocity)."""
        m, s, dt = self.model, self.state, self.dt
        a_h = (hinge_vel - s.surf_vel)[:, :2] / dt
        s.surf_vel = hinge_vel
        if not m.slosh:
            return
        eq = a_h / g_mag[:, None]
        omega = m.slosh_omega(s.volume, g_mag)
        y, s.slope_rate = oscillator_step(
            s.slope - eq, s.slope_rate, omega, m.slosh_zeta(s.viscosity), dt
        )
        s.slope = y + eq

    def _release(self, sims, owed, head, glass_pos, glass_mat, up_world, g_mag, particle_pos):
        # Liquid parcels do not collide with each other (props.LIQUID_CONAFFINITY), so a new
        # particle needs no clearance from the others: each leaves at one of the rim points
        # with the most head, at most MAX_SPAWN per step (``particle_pos`` is not needed).
        m, s = self.model, self.state
        out_sim, out_p, out_pos, out_vel = [], [], [], []
        lift = np.array([0.0, 0.0, m.radius + SPAWN_GAP])
        for i in sims:
            wet = np.flatnonzero(head[i] > 0)
            if len(wet) == 0:  # owed from rounding while nothing flows: wait for the flow
                continue
            # the stream's speed over the lip ~ sqrt(g h) at the mean head, leaving along the
            # mouth's axis with any upward part removed
            h_mean = float((head[i, wet] ** 2.5).sum() / (head[i, wet] ** 1.5).sum())
            axis = glass_mat[i][:, 2]
            axis = axis - max(0.0, float(axis @ up_world[i])) * up_world[i]
            norm = np.linalg.norm(axis)
            direction = axis / norm if norm > 1e-6 else np.zeros(3)
            v = s.vel[i] + np.sqrt(g_mag[i] * h_mean) * direction
            take = wet[np.argsort(-head[i, wet], kind="stable")][: min(owed[i], MAX_SPAWN)]
            picked = glass_pos[i] + (self._rim[take] + lift) @ glass_mat[i].T
            ghosts = np.flatnonzero(~s.active[i])[::-1]  # the top of the liquid leaves first
            for p, j in zip(picked, ghosts):
                s.active[i, j] = True
                out_sim.append(i)
                out_p.append(j)
                out_pos.append(p)
                out_vel.append(v)
        k = len(out_sim)
        return Release(
            sim=np.asarray(out_sim, int),
            particle=np.asarray(out_p, int),
            pos=np.asarray(out_pos, float).reshape(k, 3),
            vel=np.asarray(out_vel, float).reshape(k, 3),
        )
