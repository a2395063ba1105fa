"""The batched pouring environment for training: N simulations, plain arrays in and out.

``BatchEnv`` implements the ``VecEnv`` protocol of ``evorew.ppo``: ``reset(seed)`` and
``step(action) -> (obs, terms, done, info)`` with auto-reset. Rewards are not computed here (the
learner applies each member's weights to the terms); the dm_env task
(:class:`~evorew.pour.task.PourTask`) and the Gymnasium env run one simulation of it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from evorew.pour import actions, props, robot, scene
from evorew.pour import liquid as liquid_lib
from evorew.pour import measure as measure_lib
from evorew.pour.config import TaskConfig
from evorew.pour.episode import RIM, SPILLED
from evorew.pour.observation import obs_dim, observe
from evorew.pour.sim import Simulator


class BatchEnv:
    """``num_envs`` pouring simulations stepped together.

    Args:
      num_envs: N.
      seed: seed of the initial-pose randomisation (``reset(seed)`` reseeds).
      config: the task; defaults to ``TaskConfig()``.
      backend: ``"batch"`` (mujoco.batch) or ``"loop"`` (a loop over MjData).
      autoreset: reset finished simulations inside :meth:`step` (training); evaluators turn it
        off to read the final state.
      threads: physics threads of the batch backend (0: every CPU); results do not depend on it.
    """

    def __init__(
        self,
        num_envs: int,
        seed: int = 0,
        config: TaskConfig | None = None,
        backend: str = "batch",
        autoreset: bool = True,
        threads: int = 1,
    ):
        self.config = config or TaskConfig()
        self.model, self.layout, _ = scene.compile_scene(self.config)
        self.geometry = measure_lib.make_geometry(self.config, self.layout)
        self.sim = Simulator(self.model, self.layout, num_envs, backend, threads)
        self.num_envs, self.obs_dim = num_envs, obs_dim(self.config)
        self.act_dim = actions.action_dim(self.config)
        self.control_dt = self.config.control_dt
        self.autoreset = autoreset
        self._rng = np.random.default_rng(seed)
        self._kin = None  # scratch MjData for forward kinematics at reset
        n = num_envs
        self.pourer = liquid_lib.Pourer(
            liquid_lib.LiquidModel.from_config(self.config), n, self.control_dt
        )
        self.steps = np.zeros(n, dtype=np.int64)
        self.credit = np.zeros(n)
        self.command = actions.initial_command(np.tile(robot.Q_HOME, (n, 1)), self.config)
        self.episode_count = np.zeros(n, dtype=np.int64)
        self.last: measure_lib.Measurement | None = None
        self.diverged_total = 0
        self.reset(seed)

    # -- resets ---------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every simulation; returns the first observations [N, obs_dim] float32."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.reset_sims(np.arange(self.num_envs))
        self.last = self._measure()
        return self._obs(self.last)

    def reset_sims(self, ids: np.ndarray) -> None:
        """Start new episodes in simulations ``ids`` (the others go on); :attr:`last` and the
        observations are refreshed by the next :meth:`step`."""
        ids = np.asarray(ids, dtype=int)
        if self._kin is None:
            self._kin = mujoco.MjData(self.model)
        qpos = (
            np.stack(
                [
                    initial_qpos(self.model, self.layout, self.config, self._rng, self._kin)
                    for _ in ids
                ]
            )
            if len(ids)
            else np.zeros((0, self.model.nq))
        )
        fresh = actions.initial_command(qpos[:, self.layout.arm_qpos], self.config)
        self.command.restart(ids, fresh)
        ctrl = fresh.target_q if self.config.action_mode != "torque" else np.zeros((len(ids), 7))
        self.sim.reset(ids, qpos, ctrl)
        gpos, _ = self.glass_pose()
        self.pourer.reset(ids, gpos[ids])
        self.steps[ids] = 0
        self.credit[ids] = 0.0
        self.episode_count[ids] += 1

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
        m = self._measure()
        self.last = m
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
            ids = np.flatnonzero(done)
            self.reset_sims(ids)
            m = self._measure()
        obs = self._obs(m)
        return obs, terms, done, info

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
        """[N, P, 3] particle world positions."""
        return self.sim.qpos[:, self.layout.particle_qpos]

    def normalised_torque(self) -> np.ndarray:
        """[N, 7] actuator torques over their limits."""
        return self.sim.actuator_force / robot.TAU_MAX

    def _measure(self) -> measure_lib.Measurement:
        gpos, gmat = self.glass_pose()
        raw = scene.load_reading(
            self.sim.sensordata, self.layout.load_sensor_adr, self.layout.glass_contact_adr
        )
        m = measure_lib.measure(
            self.particle_pos(),
            gpos,
            gmat,
            raw,
            self.normalised_torque(),
            self.steps * self.control_dt,
            self.credit,
            self.geometry,
        )
        self.credit = m.credit
        return m

    def fill_left(self) -> np.ndarray:
        """[N] share of the liquid still in the glass."""
        return self.pourer.state.volume / self.pourer.model.volume0

    def _obs(self, m: measure_lib.Measurement) -> np.ndarray:
        lay = self.layout
        gpos, gmat = self.glass_pose()
        return observe(
            self.sim.qpos[:, lay.arm_qpos],
            self.sim.qvel[:, lay.arm_dof],
            gpos,
            gmat,
            m,
            self.fill_left(),
            self.steps,
            actions.command_observation(self.command, self.config),
            self.config,
            self.geometry,
        )


def pour_liquid(
    sim: Simulator,
    layout: scene.Layout,
    pourer: liquid_lib.Pourer,
    glass_pos: np.ndarray,
    glass_mat: np.ndarray,
) -> None:
    """One control step of the ``stream`` liquid on ``sim``'s arrays: release the spheres that
    left the glass (contacts on, placed past the lip with the stream's velocity), put the
    rest back in their slots in the glass, moving with it, and hang the weight of the liquid
    still in the glass on the glass.

    The ghost spheres weigh nothing on the glass, so the liquid's weight is carried by the
    glass's gravity compensation. A Panda controller is told the full liquid as payload; with
    the liquid in the glass that exactly cancels, so a full glass is compensated for itself
    only (the compiled model), and the liquid that has left is added to it. The arm holds a
    full glass with zero torque and, as liquid leaves, the overcompensated lighter glass, as
    with a real arm told its full load."""
    q, qd = layout.particle_qpos, layout.particle_dof
    rel = pourer.step(glass_pos, glass_mat, sim.qpos[:, q])
    b = layout.glass_body
    gone = (pourer.model.volume0 - pourer.state.volume) * liquid_lib.DENSITY  # [N] kg poured
    sim.body_gravcomp[:, b] = 1.0 + gone / sim.model.body_mass[b]
    if len(rel.sim):
        sim.set_contacts(
            rel.sim,
            layout.particle_geoms[rel.particle],
            layout.particle_bodies[rel.particle],
            props.LIQUID_CONTYPE,
            props.LIQUID_CONAFFINITY,
        )
        sim.qpos[rel.sim[:, None], q[rel.particle]] = rel.pos
        sim.qvel[rel.sim[:, None], qd[rel.particle]] = rel.vel
    ghosts = ~pourer.state.active  # [N, P]
    pos = pourer.ghost_positions(glass_pos, glass_mat)
    vel = np.broadcast_to(pourer.state.vel[:, None, :], pos.shape)
    sim_i, part_i = np.nonzero(ghosts)
    sim.qpos[sim_i[:, None], q[part_i]] = pos[sim_i, part_i]
    sim.qvel[sim_i[:, None], qd[part_i]] = vel[sim_i, part_i]


def initial_qpos(
    model: mujoco.MjModel,
    layout: scene.Layout,
    config: TaskConfig,
    rng: np.random.Generator,
    kin: mujoco.MjData,
) -> np.ndarray:
    """[nq] a randomised initial state: the home pose perturbed by ``init_joint_noise`` and the
    liquid's spheres in their slots in the full glass. ``kin`` is a scratch MjData for forward
    kinematics."""
    home = robot.Q_HOME.copy()
    home[6] -= config.init_tilt  # joint 7 turning down tips the glass towards the container
    q = np.clip(home + rng.normal(0.0, config.init_joint_noise, 7), robot.Q_MIN, robot.Q_MAX)
    kin.qpos[layout.arm_qpos] = q
    mujoco.mj_kinematics(model, kin)
    gpos = kin.site_xpos[layout.glass_site]
    gmat = kin.site_xmat[layout.glass_site].reshape(3, 3)
    qpos = model.qpos0.copy()
    qpos[layout.arm_qpos] = q
    pourer = liquid_lib.Pourer(liquid_lib.LiquidModel.from_config(config), 1, 1.0)
    qpos[layout.particle_qpos] = pourer.ghost_positions(gpos[None], gmat[None])[0]
    return qpos
