"""The batched pouring environment for training: N simulations, plain arrays in and out.

``BatchEnv`` implements the ``VecEnv`` protocol of ``evorew.ppo``: ``reset(seed)`` and
``step(action) -> (obs, terms, done, info)`` with auto-reset. Rewards are not computed here (the
learner applies each member's weights to the terms); the dm_env task
(:class:`~evorew.pour.task.PourTask`) and the Gymnasium env run one simulation of it.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from evorew.pour import actions, load_cell, props, robot, scene
from evorew.pour import liquid as liquid_lib
from evorew.pour import measure as measure_lib
from evorew.pour.config import TaskConfig
from evorew.pour.episode import CONTAINER, RIM, SPILLED
from evorew.pour.observation import obs_dim, observe
from evorew.pour.sim import Simulator

#: A poured particle that stays slower than this (m/s) in the container or on the table for
#: ``SETTLE_STEPS`` control steps has settled and is frozen (:func:`freeze_settled`).
SETTLE_SPEED = 0.02
SETTLE_STEPS = 5


class BatchEnv:
    """``num_envs`` pouring simulations stepped together.

    Args:
      num_envs: N.
      seed: an int, or an int array [N] of per-simulation seeds. Simulation ``i``'s ``k``-th
        episode (its initial pose and, with ``TaskConfig.randomise``, its liquid and container)
        is drawn from ``(seed, i, k)`` for an int seed and from ``(seed[i], k)`` for an array,
        so it depends on nothing else: not on N, nor on the other simulations.
        ``reset(seed)`` reseeds.
      config: the task; defaults to ``TaskConfig()``.
      backend: ``"batch"`` (mujoco.batch) or ``"loop"`` (a loop over MjData).
      autoreset: reset finished simulations inside :meth:`step` (training); evaluators turn it
        off to read the final state.
      threads: physics threads of the batch backend (0: every CPU); results do not depend on it.
      sleep: let the particles that are not in flight sleep (MuJoCo's per-tree sleeping,
        :func:`let_particles_sleep`); results agree within 1e-5 either way, only the step's
        cost differs.
    """

    def __init__(
        self,
        num_envs: int,
        seed: int | np.ndarray = 0,
        config: TaskConfig | None = None,
        backend: str = "batch",
        autoreset: bool = True,
        threads: int = 1,
        sleep: bool = True,
    ):
        self.config = config or TaskConfig()
        self.model, self.layout, _ = scene.compile_scene(self.config)
        self.geometry = measure_lib.make_geometry(self.config, self.layout)
        lay, cfg = self.layout, self.config
        # the controller is told the nominal payload: the glass's gravity compensation lifts it
        self.model.body_gravcomp[lay.glass_body] = 1.0 + cfg.liquid_mass / float(
            self.model.body_mass[lay.glass_body]
        )
        # a particle not poured waits, parked and weightless, until it is released
        self.model.body_gravcomp[lay.particle_bodies] = 1.0
        if sleep:
            let_particles_sleep(self.model, lay)
        self._container_body = self.model.body("scale/base").id
        self._pan_body = self.model.body("scale/container").id
        self.sim = Simulator(self.model, lay, num_envs, backend, threads)
        self.num_envs, self.obs_dim = num_envs, obs_dim(cfg)
        self.act_dim = actions.action_dim(cfg)
        self.control_dt = cfg.control_dt
        self.autoreset = autoreset
        n = num_envs
        self.pourer = liquid_lib.Pourer(liquid_lib.LiquidModel.from_config(cfg), n, self.control_dt)
        self.steps = np.zeros(n, dtype=np.int64)
        self.credit = np.zeros(n)
        self.scale = load_cell.ScaleDisplay(
            n, self.control_dt, self.config.scale_rate_hz, self.config.scale_filter_s
        )
        self.container_centre = np.tile(self.geometry.container_centre, (n, 1))
        self.command = actions.initial_command(np.tile(robot.Q_HOME, (n, 1)), cfg)
        self.episode_count = np.zeros(n, dtype=np.int64)
        p = cfg.n_particles
        self.frozen = np.zeros((n, p), bool)
        self.frozen_in = np.zeros((n, p), bool)
        self._still = np.zeros((n, p), np.int32)
        self.last: measure_lib.Measurement | None = None
        self.diverged_total = 0
        self.reset(seed)

    # -- resets ---------------------------------------------------------------------------------
    def reset(self, seed: int | np.ndarray | None = None) -> np.ndarray:
        """Reset every simulation; returns the first observations [N, obs_dim] float32.

        With a ``seed`` (see the class docstring) the episode counts restart from 0."""
        if seed is not None:
            self._entropy = _sim_entropy(seed, self.num_envs)
            self.episode_count[:] = 0
        self.reset_sims(np.arange(self.num_envs))
        self.last = self._measure()
        return self._obs()

    def episode_start(self) -> np.ndarray | None:
        """The episode counts [N] when every simulation has just started a new episode (no step
        taken in it yet), else None: the points at which :meth:`restart` can rebuild the
        state."""
        return self.episode_count.copy() if (self.steps == 0).all() else None

    def restart(self, episode_count: np.ndarray) -> np.ndarray:
        """Put every simulation at the start of its ``episode_count[i]``-th episode (counting
        from 1, as :attr:`episode_count` does after a reset) and return the observations.

        An episode is drawn from the simulation's seed and count alone and a reset leaves no
        trace of the episode before it, so this is the state an automatic reset in :meth:`step`
        left when :meth:`episode_start` gave these counts: bit for bit, which lets a training
        run killed between updates go on where it stopped (:mod:`evorew.ppo.train_state`)."""
        counts = np.asarray(episode_count)
        if counts.shape != (self.num_envs,) or not np.issubdtype(counts.dtype, np.integer):
            raise ValueError(
                f"episode_count must be {self.num_envs} integers, got {counts.dtype} {counts.shape}"
            )
        if (counts < 1).any():
            raise ValueError("episode_count counts from 1 (the first episode after a reset)")
        self.episode_count[:] = counts - 1
        self.reset_sims(np.arange(self.num_envs))
        self.last = self._measure()
        return self._obs()

    def episode_rng(self, i: int) -> np.random.Generator:
        """The generator of simulation ``i``'s current episode (its seed and episode count)."""
        return np.random.default_rng([*self._entropy[i], int(self.episode_count[i])])

    def reset_sims(self, ids: np.ndarray) -> None:
        """Start a new episode in simulations ``ids``, each drawn from its own seed and episode
        count (:meth:`episode_rng`); the others are untouched."""
        ids = np.asarray(ids, dtype=int)
        cfg, lay = self.config, self.layout
        draws = [_draw_episode(self.episode_rng(i), cfg) for i in ids]
        qpos = (
            np.stack([initial_qpos(self.model, lay, cfg, d.rng) for d in draws])
            if len(ids)
            else np.zeros((0, self.model.nq))
        )
        fresh = actions.initial_command(qpos[:, lay.arm_qpos], cfg)
        self.command.restart(ids, fresh)
        ctrl = fresh.target_q if cfg.action_mode != "torque" else np.zeros((len(ids), 7))
        if len(ids):
            # the episode's container place and particle mass, given to the reset itself
            volume0 = np.array([d.liquid_mass for d in draws]) / liquid_lib.DENSITY
            shift = np.array([[d.container_dx, d.container_dy, 0.0] for d in draws])
            self.container_centre[ids] = self.geometry.container_centre + shift
            m, pb, k = self.model, lay.particle_bodies, len(ids)
            body_pos = np.repeat(m.body_pos[None], k, axis=0)
            body_pos[:, self._container_body] += shift
            pm = volume0 * liquid_lib.DENSITY / cfg.n_particles
            body_mass = np.repeat(m.body_mass[None], k, axis=0)
            body_mass[:, pb] = pm[:, None]
            body_inertia = np.repeat(m.body_inertia[None], k, axis=0)
            body_inertia[:, pb] = (0.4 * pm * cfg.particle_radius**2)[:, None, None]
            fields = {"body_pos": body_pos, "body_mass": body_mass, "body_inertia": body_inertia}
            self.sim.reset(ids, qpos, ctrl, fields)
            gpos, gmat = self.glass_pose()
            self.pourer.reset(
                ids,
                gpos[ids],
                gmat[ids],
                volume0=volume0,
                discharge=np.array([d.discharge for d in draws]),
                viscosity=np.array([d.viscosity for d in draws]),
            )
            hang_liquid(self.sim, lay, self.pourer, cfg)
        self.frozen[ids] = False
        self.frozen_in[ids] = False
        self._still[ids] = 0
        self.steps[ids] = 0
        self.credit[ids] = 0.0
        self.scale.reset(ids, np.array([d.scale_phase for d in draws]))
        self.episode_count[ids] += 1

    def episode_params(self, i: int) -> dict:
        """What simulation ``i``'s current episode drew (for its record's ``meta``): liquid
        mass and particle mass (kg), discharge coefficient, viscosity (m^2/s) and the
        container's centre (m). The policy observes none of it."""
        s = self.pourer.state
        return {
            "liquid_mass": float(s.volume0[i] * liquid_lib.DENSITY),
            "particle_mass": float(s.volume0[i] * liquid_lib.DENSITY / self.config.n_particles),
            "discharge_coefficient": float(s.discharge[i]),
            "viscosity": float(s.viscosity[i]),
            "container_centre": [float(v) for v in self.container_centre[i]],
        }

    # -- stepping -------------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """Apply ``action`` [N, act_dim] in [-1, 1] for one control step (see the module
        docstring and ``evorew.pour.actions``)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.num_envs, self.act_dim):
            raise ValueError(
                f"action must have shape {(self.num_envs, self.act_dim)}, got {action.shape}"
            )
        if not np.isfinite(action).all():
            raise ValueError(
                "action contains NaN or inf: the policy diverged; check its training "
                "metrics (losses, log-std) or restore an earlier checkpoint"
            )
        cfg = self.config
        self.sim.ctrl[:] = actions.action_to_ctrl(action, self.command, cfg, self.control_dt)
        diverged = self.sim.step(cfg.n_substeps)
        self.steps += 1
        if diverged.any():
            self.diverged_total += int(diverged.sum())
        pour_liquid(self.sim, self.layout, self.pourer, *self.glass_pose())
        hang_liquid(self.sim, self.layout, self.pourer, cfg)
        m = self._measure()
        self.last = m
        self._freeze_settled(m)
        terms = m.terms()
        terms[diverged] = 0.0  # a diverged step earns nothing
        done = (self.steps >= cfg.episode_steps) | diverged
        info = {
            "poured_fraction": m.fraction.copy(),
            # outside the container: spilled or on the rim band (the rubric's spill)
            "spilled_fraction": (m.counts[:, SPILLED] + m.counts[:, RIM]) / cfg.n_particles,
            "diverged": diverged,
            "episode_step": self.steps.copy(),
        }
        if self.autoreset and done.any():
            self.reset_sims(np.flatnonzero(done))
            self._measure()
        return self._obs(), terms, done, info

    def _freeze_settled(self, m: measure_lib.Measurement) -> None:
        """Freeze the poured particles that have settled (see :func:`freeze_settled`)."""
        lay = self.layout
        speed = np.linalg.norm(self.sim.qvel[:, lay.particle_dof], axis=-1)
        resting = (m.classes == CONTAINER) | (m.classes == SPILLED)
        slow = self.pourer.state.active & ~self.frozen & resting & (speed < SETTLE_SPEED)
        self._still = np.where(slow, self._still + 1, 0)
        new = self._still >= SETTLE_STEPS
        if new.any():
            freeze_settled(self.sim, lay, new)
            self.frozen |= new
            self.frozen_in |= new & (m.classes == CONTAINER)
        weight = self.frozen_in.sum(-1) * self.pourer.state.particle_volume * liquid_lib.DENSITY
        self.sim.xfrc_applied[:, self._pan_body, 2] = weight * liquid_lib.GRAVITY[2]

    @property
    def target_q(self) -> np.ndarray:
        """[N, 7] the joint servos' targets (``joint_delta`` and ``glass_pose`` modes)."""
        return self.command.target_q

    def set_joint_targets(self, q: np.ndarray) -> None:
        """Set absolute joint targets [N, 7] (``joint_delta`` mode; used by scripted behaviours:
        step with zero actions to hold them)."""
        if self.config.action_mode != "joint_delta":
            raise ValueError("set_joint_targets needs action_mode='joint_delta'")
        self.command.target_q = np.clip(np.asarray(q, dtype=np.float64), robot.Q_MIN, robot.Q_MAX)

    # -- measurement and observation --
    def glass_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Glass centre [N, 3] and orientation [N, 3, 3]."""
        s = self.layout.glass_site
        return self.sim.site_xpos[:, s].copy(), self.sim.site_xmat[:, s].reshape(-1, 3, 3).copy()

    def particle_pos(self) -> np.ndarray:
        """[N, P, 3] particle world positions: the simulated ones of the poured particles, and
        for the liquid still in the glass its spheres' slots in the glass as it stands now
        (``Pourer.ghost_positions``; the simulation keeps those parked, :func:`pour_liquid`)."""
        pos = self.sim.qpos[:, self.layout.particle_qpos]
        ghosts = ~self.pourer.state.active
        if ghosts.any():
            pos[ghosts] = self.pourer.ghost_positions(*self.glass_pose())[ghosts]
        return pos

    def normalised_torque(self) -> np.ndarray:
        """[N, 7] the servos' torques over their limits (on top of the gravity compensation)."""
        return self.sim.actuator_force / robot.TAU_MAX

    def motor_torque(self) -> np.ndarray:
        """[N, 7] the torques the arm's motors apply, N m: the servos' plus the gravity
        compensation of the links, the glass and its nominal payload."""
        return self.sim.actuator_force + self.sim.qfrc_gravcomp[:, self.layout.arm_dof]

    def _measure(self) -> measure_lib.Measurement:
        gpos, gmat = self.glass_pose()
        # the scale reports its reading averaged over the control step (an integrating ADC)
        raw = scene.load_reading(
            self.sim.sensor_mean, self.layout.load_sensor_adr, self.layout.glass_contact_adr
        )
        tau = self.motor_torque() if self.config.effort_gravity else self.sim.actuator_force
        m = measure_lib.measure(
            self.particle_pos(),
            gpos,
            gmat,
            raw,
            tau / robot.TAU_MAX,
            self.steps * self.control_dt,
            self.credit,
            self.geometry,
            self.container_centre,
        )
        self.credit = m.credit
        stepped = self.steps > self.scale.steps  # not a measurement after a reset
        if stepped.all():
            self.scale.update(m.fraction)
        elif stepped.any():
            raise RuntimeError("BatchEnv: its simulations and their scales fell out of step")
        return m

    @property
    def scale_display(self) -> np.ndarray:
        """[N] the scale's display (mass / target mass, ``evorew.pour.load_cell``): what the
        policy observes."""
        return self.scale.display

    @property
    def critic_dim(self) -> int:
        """Size of :meth:`critic_state` (:data:`CRITIC_STATE`)."""
        return len(CRITIC_STATE)

    def critic_state(self) -> np.ndarray:
        """[N, len(CRITIC_STATE)] the state an asymmetric critic may see and the policy does not
        (``PPOConfig.privileged_critic``), in :data:`CRITIC_STATE` order: the share of the
        episode's liquid still in the glass, the accuracy credited so far, the shares of the
        particles released and settled in the container, the drawn liquid (its mass over the
        target, discharge coefficient, log10 viscosity), the container's drawn shift (/ 2 cm),
        the slosh (surface slope and its rate, ``evorew.pour.liquid``) and the outflow (share of
        the liquid per second). Read after :meth:`reset` or :meth:`step`, it describes the
        simulations as the returned observations do (after any automatic reset)."""
        s, cfg = self.pourer.state, self.config
        p = cfg.n_particles
        shift = (self.container_centre - self.geometry.container_centre)[:, :2] / 0.02
        return np.concatenate(
            [
                np.stack(
                    [
                        s.volume / s.volume0,
                        self.credit,
                        s.active.sum(-1) / p,
                        self.frozen_in.sum(-1) / p,
                        s.volume0 * liquid_lib.DENSITY / cfg.target_mass,
                        s.discharge,
                        np.log10(s.viscosity),
                    ],
                    axis=-1,
                ),
                shift,
                s.slope,
                s.slope_rate,
                (s.rate / s.volume0)[:, None],
            ],
            axis=-1,
        ).astype(np.float32)

    def fill_left(self) -> np.ndarray:
        """[N] share of this episode's liquid still in the glass (privileged: scripts and tests
        may read it, the policy does not observe it)."""
        s = self.pourer.state
        return s.volume / s.volume0

    def _obs(self) -> np.ndarray:
        lay = self.layout
        gpos, gmat = self.glass_pose()
        return observe(
            self.sim.qpos[:, lay.arm_qpos],
            self.sim.qvel[:, lay.arm_dof],
            gpos,
            gmat,
            self.sim.actuator_force,
            self.scale_display,
            self.steps,
            actions.command_observation(self.command, self.config),
            self.config,
            self.geometry,
        )


#: The columns of :meth:`BatchEnv.critic_state`.
CRITIC_STATE = (
    "fill_left",
    "credit",
    "released",
    "settled_in",
    "liquid_over_target",
    "discharge",
    "log10_viscosity",
    "container_dx",
    "container_dy",
    "slope_x",
    "slope_y",
    "slope_rate_x",
    "slope_rate_y",
    "outflow",
)


@dataclasses.dataclass(frozen=True)
class EpisodeDraw:
    """What one episode draws (``TaskConfig.randomise``), and the generator it goes on with
    (the initial joint perturbation)."""

    rng: np.random.Generator
    liquid_mass: float
    discharge: float
    viscosity: float
    container_dx: float
    container_dy: float
    scale_phase: float = 0.0


def _draw_episode(rng: np.random.Generator, cfg: TaskConfig) -> EpisodeDraw:
    if not cfg.randomise:
        return EpisodeDraw(rng, cfg.liquid_mass, cfg.discharge_coefficient, cfg.viscosity, 0, 0)
    u = rng.uniform(-1.0, 1.0, 3)
    lo, hi = np.log(cfg.viscosity_range)
    return EpisodeDraw(
        rng,
        liquid_mass=cfg.liquid_mass * (1.0 + cfg.liquid_mass_spread * u[0]),
        discharge=float(rng.uniform(*cfg.discharge_range)),
        viscosity=float(np.exp(rng.uniform(lo, hi))),
        container_dx=cfg.container_jitter * u[1],
        container_dy=cfg.container_jitter * u[2],
        scale_phase=float(rng.uniform(0.0, 1.0 / cfg.scale_rate_hz)) if cfg.scale_rate_hz else 0.0,
    )


def _sim_entropy(seed: int | np.ndarray, n: int) -> list[tuple[int, ...]]:
    """Per-simulation seed entropy: ``(seed, i)`` for an int, ``(seed[i],)`` for an array."""
    if np.ndim(seed) == 0:
        if int(seed) < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        return [(int(seed), i) for i in range(n)]
    seeds = np.asarray(seed)
    if seeds.shape != (n,) or not np.issubdtype(seeds.dtype, np.integer) or (seeds < 0).any():
        raise ValueError(
            f"seed must be an int or {n} non-negative ints (one per simulation), got {seed!r}"
        )
    return [(int(v),) for v in seeds]


def pour_liquid(
    sim: Simulator,
    layout: scene.Layout,
    pourer: liquid_lib.Pourer,
    glass_pos: np.ndarray,
    glass_mat: np.ndarray,
) -> None:
    """One control step of the liquid on ``sim``'s arrays: release the spheres that left the
    glass (contacts on, gravity on, placed past the lip with the stream's velocity). The rest
    stay parked (:func:`evorew.pour.scene.park_positions`, weightless and without contacts):
    the liquid in the glass is the pourer's volume, and its spheres' places in the glass are
    computed when read (``BatchEnv.particle_pos``), so they cost the simulation nothing."""
    q, qd = layout.particle_qpos, layout.particle_dof
    rel = pourer.step(glass_pos, glass_mat, sim.qpos[:, q])
    if len(rel.sim):
        bodies = layout.particle_bodies[rel.particle]
        sim.set_contacts(
            rel.sim,
            layout.particle_geoms[rel.particle],
            bodies,
            props.LIQUID_CONTYPE,
            props.LIQUID_CONAFFINITY,
        )
        sim.body_gravcomp[rel.sim, bodies] = 0.0
        # writing a sleeping body's state wakes it (MuJoCo's sleep)
        sim.qpos[rel.sim[:, None], q[rel.particle]] = rel.pos
        sim.qvel[rel.sim[:, None], qd[rel.particle]] = rel.vel


def let_particles_sleep(model: mujoco.MjModel, layout: scene.Layout) -> None:
    """Enable MuJoCo's sleeping (``mjENBL_SLEEP``) for the particles only: a particle at rest
    (parked in waiting, or settled and frozen, :func:`freeze_settled`) drops out of the
    physics pipeline, and is woken by the write of its state when it is released. Every other
    kinematic tree (the arm with the glass, the scale) never sleeps. Without it, the 84 parked
    particles' 252 slide joints cost more than the rest of the scene (``mj_step`` 2.2x slower
    than with 24 particles, BENCHMARKS.md); asleep, they cost nothing, and the pour is the same
    as without sleeping within 2e-6 (a settled particle is held exactly at rest; tested)."""
    model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    model.tree_sleep_policy[:] = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)
    trees = model.body_treeid[layout.particle_bodies]
    model.tree_sleep_policy[trees] = int(mujoco.mjtSleepPolicy.mjSLEEP_ALLOWED)


def freeze_settled(sim: Simulator, layout: scene.Layout, new: np.ndarray) -> None:
    """Freeze particles ``new`` [N, P] that have come to rest in the container or on the table:
    contacts off, held where they are (gravity compensated, at rest). Liquid parcels do not
    collide with each other, so a settled one only presses on its support; the env puts the
    weight of those in the container on the scale's pan as an external force instead
    (``xfrc_applied``), which the scale's force sensor reads exactly as it read the contact.
    A settled particle costs no contact from then on. (Only a glass dipped into the container
    would have pushed it; frozen, it stays put.)"""
    sims, parts = np.nonzero(new)
    sim.set_contacts(sims, layout.particle_geoms[parts], layout.particle_bodies[parts], 0, 0)
    sim.body_gravcomp[sims, layout.particle_bodies[parts]] = 1.0
    sim.qvel[sims[:, None], layout.particle_dof[parts]] = 0.0


def hang_liquid(
    sim: Simulator, layout: scene.Layout, pourer: liquid_lib.Pourer, config: TaskConfig
) -> None:
    """Put the load of the liquid still in the glass on the glass (``xfrc_applied``), since the
    ghost spheres weigh nothing on it: its weight and inertia, ``m (g - a)``, with the first
    sloshing mode's share ``m_1`` pushing as the sloshing surface does, ``-m_1 g s`` sideways
    instead of ``-m_1 a`` (the equivalent pendulum's force on its hinge; ``m_1 / m = (8 / pi^3)
    (L / h) tanh(pi h / L)``, Abramson, NASA SP-106, eq. 6.4, 0.28 for this glass half full).

    The controller compensates the glass and its nominal payload (the compiled gravity
    compensation), so the servos carry what differs: a full glass of this episode's liquid
    against the nominal amount, then the lightening glass as liquid leaves, and the slosh. The
    stream's recoil (about 0.03 N at the largest flow) is left out."""
    s = pourer.state
    m = pourer.model
    mass = s.volume * liquid_lib.DENSITY  # [N] kg in the glass
    h = m.depth(s.volume)
    width = 2 * m.half
    share = np.clip(8.0 / np.pi**3 * width / h * np.tanh(np.pi * h / width), 0.0, 1.0)
    force = mass[:, None] * (liquid_lib.GRAVITY - s.acc)
    if m.slosh:
        g = float(np.linalg.norm(liquid_lib.GRAVITY))
        m1 = (share * mass)[:, None]
        force[:, :2] += m1 * (s.acc[:, :2] - g * s.slope)
    sim.xfrc_applied[:, layout.glass_body, :3] = force
    sim.xfrc_applied[:, layout.glass_body, 3:] = 0.0


def initial_qpos(
    model: mujoco.MjModel,
    layout: scene.Layout,
    config: TaskConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """[nq] a randomised initial state: the home pose perturbed by ``init_joint_noise``, the
    particles parked (the liquid starts in the glass as the pourer's volume)."""
    home = robot.Q_HOME.copy()
    home[6] -= config.init_tilt  # joint 7 turning down tips the glass towards the container
    q = np.clip(home + rng.normal(0.0, config.init_joint_noise, 7), robot.Q_MIN, robot.Q_MAX)
    qpos = model.qpos0.copy()
    qpos[layout.arm_qpos] = q
    qpos[layout.particle_qpos] = scene.park_positions(config.n_particles)
    return qpos
