"""The pouring task as a dm_control composer task, and ``load`` for a dm_env environment.

The task shares everything with the batched environment: the same scene, the same initial
state (:func:`~evorew.pour.batch.initial_qpos`), the same action mapping, the same measurement
function and the same observation vector. Its reward is the paper's formula applied to the
measured terms with the task's :class:`~evorew.reward.RewardWeights`.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from evorew import reward as reward_lib
from evorew.pour import actions
from evorew.pour import liquid as liquid_lib
from evorew.pour import measure as measure_lib
from evorew.pour import scene as scene_lib
from evorew.pour.batch import initial_qpos, pour_liquid
from evorew.pour.config import TaskConfig
from evorew.pour.observation import observe
from evorew.pour.scene import load_reading
from evorew.pour.sim import PER_SIM_FIELDS as _PER_SIM_FIELDS


class PourTask(composer.Task):
    """Pour ``target_fraction`` of the glass into the container on the scale."""

    def __init__(
        self, config: TaskConfig | None = None, weights: reward_lib.RewardWeights | None = None
    ):
        self.config = config or TaskConfig()
        self.weights = weights or reward_lib.RewardWeights()
        self._scene = scene_lib.build_scene(self.config)
        self.set_timesteps(
            control_timestep=self.config.control_dt, physics_timestep=self.config.physics_dt
        )
        self._layout = None
        self._geometry = None
        self._command: actions.Command | None = None
        self._pourer: liquid_lib.Pourer | None = None
        self._credit = np.zeros(1)
        self._steps = 0
        self.last: measure_lib.Measurement | None = None
        self._state = observable.Generic(self._observe)
        self._state.enabled = True

    @property
    def root_entity(self):
        return self._scene.arena

    @property
    def task_observables(self):
        return {"state": self._state}

    def action_spec(self, physics):
        a = actions.action_dim(self.config)
        return specs.BoundedArray((a,), np.float64, -np.ones(a), np.ones(a), name="action")

    # -- helpers --------------------------------------------------------------------------------
    def _ensure_layout(self, physics) -> None:
        if self._layout is None:
            self._layout = scene_lib.make_layout(self._scene, physics, self.config)
            self._geometry = measure_lib.make_geometry(self.config, self._layout)
            model = physics.model._model
            self._compiled = {k: getattr(model, k).copy() for k in _PER_SIM_FIELDS}
            if self.config.liquid == "stream":
                liquid = liquid_lib.LiquidModel.from_config(self.config)
                self._pourer = liquid_lib.Pourer(liquid, 1, self.config.control_dt)

    def _measure(self, physics) -> measure_lib.Measurement:
        lay, d = self._layout, physics.data
        gpos = d.site_xpos[lay.glass_site][None].copy()
        gmat = d.site_xmat[lay.glass_site].reshape(1, 3, 3).copy()
        m = measure_lib.measure(
            d.qpos[lay.particle_qpos][None],
            gpos,
            gmat,
            load_reading(d.sensordata[None], lay.load_sensor_adr, lay.glass_contact_adr),
            (d.actuator_force / scene_lib.robot.TAU_MAX)[None],
            np.array([self._steps * self.config.control_dt]),
            self._credit,
            self._geometry,
        )
        return m

    def _observe(self, physics) -> np.ndarray:
        self._ensure_layout(physics)
        lay, d = self._layout, physics.data
        m = self.last if self.last is not None else self._measure(physics)
        if self._command is None:  # observed before the first episode (e.g. for the spec)
            self._command = actions.initial_command(d.qpos[lay.arm_qpos][None], self.config)
        if self._pourer is not None:
            fill = self._pourer.state.volume / self._pourer.model.volume0
        else:
            fill = m.counts[:, 0] / self.config.n_particles
        return observe(
            d.qpos[lay.arm_qpos][None],
            d.qvel[lay.arm_dof][None],
            d.site_xpos[lay.glass_site][None],
            d.site_xmat[lay.glass_site].reshape(1, 3, 3),
            m,
            fill,
            np.array([self._steps]),
            actions.command_observation(self._command, self.config),
            self.config,
            self._geometry,
        )[0]

    # -- composer hooks --
    def initialize_episode(self, physics, random_state):
        self._ensure_layout(physics)
        model = physics.model._model
        rng = np.random.default_rng(random_state.randint(2**31))
        qpos = initial_qpos(model, self._layout, self.config, rng, mujoco.MjData(model))
        lay = self._layout
        for name, compiled in self._compiled.items():  # the stream changed these
            getattr(model, name)[:] = compiled
        with physics.reset_context():
            physics.data.qpos[:] = qpos
            physics.data.qvel[:] = 0.0
        self._command = actions.initial_command(qpos[lay.arm_qpos][None], self.config)
        self._credit = np.zeros(1)
        self._steps = 0
        physics.data.ctrl[:] = (
            self._command.target_q[0] if self.config.action_mode != "torque" else 0.0
        )
        if self._pourer is not None:
            self._pourer.reset(np.array([0]), physics.data.site_xpos[lay.glass_site][None])
        self.last = None

    def before_step(self, physics, action, random_state):
        ctrl = actions.action_to_ctrl(
            np.asarray(action)[None], self._command, self.config, self.config.control_dt
        )
        physics.set_control(ctrl[0])

    def after_step(self, physics, random_state):
        self._steps += 1
        if self._pourer is not None:
            d, lay = physics.data, self._layout
            pour_liquid(
                _PhysicsArrays(physics),
                lay,
                self._pourer,
                d.site_xpos[lay.glass_site][None].copy(),
                d.site_xmat[lay.glass_site].reshape(1, 3, 3).copy(),
            )
        self.last = self._measure(physics)
        self._credit = self.last.credit

    def get_reward(self, physics):
        m = self.last
        return float(reward_lib.reward(m.accuracy, m.time, m.effort, self.weights)[0])

    def get_discount(self, physics):
        return 1.0

    def should_terminate_episode(self, physics):
        return self._steps >= self.config.episode_steps


class _PhysicsArrays:
    """A dm_control physics seen as one simulation of :class:`~evorew.pour.sim.Simulator`'s
    arrays (what :func:`~evorew.pour.batch.pour_liquid` reads and writes)."""

    def __init__(self, physics):
        self._model = self.model = physics.model._model
        self.qpos = physics.data.qpos[None]  # views: writes reach the physics
        self.qvel = physics.data.qvel[None]
        self.body_gravcomp = self._model.body_gravcomp[None]

    def set_contacts(self, sims, geoms, bodies, contype: int, conaffinity: int) -> None:
        m = self._model
        m.geom_contype[geoms], m.geom_conaffinity[geoms] = contype, conaffinity
        m.body_contype[bodies], m.body_conaffinity[bodies] = contype, conaffinity


def load(
    config: TaskConfig | None = None,
    weights: reward_lib.RewardWeights | None = None,
    seed: int | None = None,
) -> composer.Environment:
    """A dm_env environment of the pouring task (observation ``{"state": [obs_dim]}``,
    ``evorew.pour.observation``)."""
    task = PourTask(config, weights)
    return composer.Environment(
        task,
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        raise_exception_on_physics_error=False,
    )


__all__ = ["PourTask", "load"]
