"""N simulations of the compiled scene stepped together, with plain arrays in and out.

Two backends share one interface: ``mujoco.batch.Batch`` (MuJoCo 4's thread-pooled batch, live
array views) and a plain loop over ``MjData`` with ``mj_step(model, data, nstep)``. The batch is
the default; ``benchmarks/env_throughput.py`` compares them side by side.

Derived fields (site poses, sensors, actuator forces, body positions) describe the state before
the last physics substep, as with ``mj_step``; particle positions are read from ``qpos`` and are
current.
"""

from __future__ import annotations

import copy

import mujoco
import mujoco.batch
import numpy as np

from evorew.pour.scene import Layout

BACKENDS = ("batch", "loop")
#: Collision bits that can differ between simulations (the stream liquid switches a sphere's
#: contacts on when it leaves the glass).
COLLISION_FIELDS = ("geom_contype", "geom_conaffinity", "body_contype", "body_conaffinity")
#: Model fields each simulation holds its own copy of: the collision bits, the bodies' gravity
#: compensation (the controller's payload), and the bodies' masses, inertias and positions
#: (each episode draws its liquid's particle mass and the container's place).
PER_SIM_FIELDS = (*COLLISION_FIELDS, "body_gravcomp", "body_mass", "body_inertia", "body_pos")
#: Warnings that mean a simulation diverged (MuJoCo resets such a simulation itself).
_DIVERGENCE_WARNINGS = [
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
]


class Simulator:
    """Steps ``n`` copies of ``model``; exposes ``qpos``, ``qvel``, ``ctrl`` and derived arrays.

    ``threads``: the batch backend's thread pool (0: every CPU); the loop backend is serial.

    Attributes (after :meth:`step` or :meth:`reset`), all ``[N, ...]`` numpy arrays:
      qpos [N, nq], qvel [N, nv], ctrl [N, nu] (writable: the state the next step starts from),
      geom_contype, geom_conaffinity [N, ngeom], body_contype, body_conaffinity [N, nbody]
      (per-simulation collision bits; write them with :meth:`set_contacts`), body_gravcomp
      [N, nbody] (per-simulation gravity compensation, writable),
      site_xpos [N, nsite, 3], site_xmat [N, nsite, 9], sensordata [N, nsensordata],
      sensor_mean [N, nsensordata] (the last :meth:`step`'s average), actuator_force [N, nu],
      xpos [N, nbody, 3], qfrc_gravcomp [N, nv] (the gravity compensation's joint forces),
      xfrc_applied [N, nbody, 6] (writable: external forces on bodies for the next step).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        layout: Layout,
        n: int,
        backend: str = "batch",
        threads: int = 1,
    ):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if n < 1:
            raise ValueError(f"need at least one simulation, got n={n}")
        self.model, self.layout, self.n, self.backend = model, layout, n, backend
        if backend == "batch":
            # results are bit-identical at any thread count (mujoco.batch); a model that lets
            # bodies sleep needs one MjData per simulation, which holds the sleep bookkeeping
            sleeps = bool(model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP)
            self._batch = mujoco.batch.Batch(model, n, nthread=threads, persistent=sleeps)
            b = self._batch
            self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
            self.site_xpos, self.site_xmat = b.bind("site_xpos"), b.bind("site_xmat")
            self.sensordata = b.bind("sensordata")
            self.actuator_force, self.xpos = b.bind("actuator_force"), b.bind("xpos")
            self.qfrc_gravcomp = b.bind("qfrc_gravcomp")
            self.xfrc_applied = b.bind("xfrc_applied")
            for name in PER_SIM_FIELDS:
                setattr(self, name, b.expand(name))
            self._warn = b.warning
        else:
            # one model per simulation, so that PER_SIM_FIELDS can differ between them
            self._models = [copy.copy(model) for _ in range(n)]
            self._datas = [mujoco.MjData(m) for m in self._models]
            for name in PER_SIM_FIELDS:
                setattr(self, name, np.repeat(getattr(model, name)[None], n, axis=0))
            self.qpos = np.zeros((n, model.nq))
            self.qvel = np.zeros((n, model.nv))
            self.ctrl = np.zeros((n, model.nu))
            self.site_xpos = np.zeros((n, model.nsite, 3))
            self.site_xmat = np.zeros((n, model.nsite, 9))
            self.sensordata = np.zeros((n, model.nsensordata))
            self.actuator_force = np.zeros((n, model.nu))
            self.xpos = np.zeros((n, model.nbody, 3))
            self.qfrc_gravcomp = np.zeros((n, model.nv))
            self.xfrc_applied = np.zeros((n, model.nbody, 6))
        self.sensor_mean = np.zeros((n, model.nsensordata))

    def _warnings(self) -> np.ndarray:
        """[N] total count of divergence warnings so far."""
        if self.backend == "batch":
            # [N, mjNWARNING, 2]: (last info, number) per warning
            return np.asarray(self._warn)[:, _DIVERGENCE_WARNINGS, 1].sum(-1)
        return np.array(
            [sum(d.warning[k].number for k in _DIVERGENCE_WARNINGS) for d in self._datas]
        )

    def step(self, nstep: int) -> np.ndarray:
        """Advance every simulation by ``nstep`` physics steps with the current ``ctrl``.

        :attr:`sensor_mean` then holds the sensor readings averaged over the ``nstep`` steps
        (what an integrating ADC, such as a load cell's, reports for the interval), while
        ``sensordata`` is the last step's.

        Returns:
          [N] bool: simulations that diverged during the call (non-finite state or a MuJoCo
          divergence warning); their state is garbage until they are reset.
        """
        before = self._warnings()
        failed = np.zeros(self.n, bool)
        total = np.zeros_like(self.sensordata)
        for _ in range(nstep):
            failed |= self._step_once()
            total += self.sensordata
        self.sensor_mean = total / nstep
        bad = ~np.isfinite(self.qpos).all(-1) | ~np.isfinite(self.qvel).all(-1)
        return failed | bad | (self._warnings() > before)

    def _step_once(self) -> np.ndarray:
        failed = np.zeros(self.n, bool)
        if self.backend == "batch":
            try:
                self._batch.step(nstep=1)
            except mujoco.batch.SimulationError as e:
                failed[e.ids] = True
            return failed
        for i, (m, d) in enumerate(zip(self._models, self._datas)):
            self._push(i, m, d)
            try:
                mujoco.mj_step(m, d, 1)
            except mujoco.FatalError:
                failed[i] = True
            self._pull(i, d)
        return failed

    def _push(self, i: int, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        d.qpos[:], d.qvel[:], d.ctrl[:] = self.qpos[i], self.qvel[i], self.ctrl[i]
        d.xfrc_applied[:] = self.xfrc_applied[i]
        for name in PER_SIM_FIELDS:
            getattr(m, name)[:] = getattr(self, name)[i]

    def _pull(self, i: int, d: mujoco.MjData) -> None:
        self.qpos[i], self.qvel[i] = d.qpos, d.qvel
        self.site_xpos[i], self.site_xmat[i] = d.site_xpos, d.site_xmat
        self.sensordata[i], self.actuator_force[i] = d.sensordata, d.actuator_force
        self.xpos[i] = d.xpos
        self.qfrc_gravcomp[i] = d.qfrc_gravcomp

    def reset(
        self,
        ids: np.ndarray,
        qpos: np.ndarray,
        ctrl: np.ndarray,
        fields: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Reset simulations ``ids`` to rest at ``qpos`` [len(ids), nq] with controls ``ctrl``,
        and their per-simulation model fields (:data:`PER_SIM_FIELDS`) to the model's, or to
        ``fields[name]`` ([len(ids), ...]) for the episodes that draw their own. Give a new
        episode's fields here rather than writing them after: a model that lets bodies sleep
        computes the poses of its static bodies (the container, whose place an episode draws)
        only when a simulation is reset."""
        ids = np.asarray(ids, dtype=int)
        if len(ids) == 0:
            return
        for name in PER_SIM_FIELDS:
            getattr(self, name)[ids] = getattr(self.model, name)
        for name, value in (fields or {}).items():
            if name not in PER_SIM_FIELDS:
                raise ValueError(f"{name!r} is not a per-simulation field ({PER_SIM_FIELDS})")
            getattr(self, name)[ids] = value
        if self.backend == "batch":
            self._batch.reset(ids=ids, stage=mujoco.mjtStage.mjSTAGE_NONE.value)
            self.xfrc_applied[ids] = 0.0
            self.qpos[ids] = qpos
            self.qvel[ids] = 0.0
            self.ctrl[ids] = ctrl
            self._batch.forward(ids=ids)
        else:
            for k, i in enumerate(ids):
                m, d = self._models[i], self._datas[i]
                for name in PER_SIM_FIELDS:
                    getattr(m, name)[:] = getattr(self, name)[i]
                mujoco.mj_resetData(m, d)
                self.xfrc_applied[i] = 0.0
                d.qpos[:] = qpos[k]
                d.ctrl[:] = ctrl[k]
                mujoco.mj_forward(m, d)
                self._pull(i, d)
                self.ctrl[i] = ctrl[k]
        self.sensor_mean[ids] = self.sensordata[ids]

    def data(self, i: int) -> mujoco.MjData:
        """A standalone MjData holding simulation ``i``'s state (for rendering or Jacobians)."""
        if self.backend == "batch":
            return self._batch.get_data(i)
        return self._datas[i]

    def set_contacts(
        self,
        sims: np.ndarray,
        geoms: np.ndarray,
        bodies: np.ndarray,
        contype: int,
        conaffinity: int,
    ) -> None:
        """Give geom ``geoms[k]`` (of body ``bodies[k]``) of simulation ``sims[k]`` these collision
        bits from its next step on (MuJoCo filters by body bits before geom bits)."""
        self.geom_contype[sims, geoms] = contype
        self.geom_conaffinity[sims, geoms] = conaffinity
        self.body_contype[sims, bodies] = contype
        self.body_conaffinity[sims, bodies] = conaffinity

    def forward(self, ids: np.ndarray) -> None:
        """Recompute the derived fields of simulations ``ids`` from their state (after writes)."""
        ids = np.asarray(ids, dtype=int)
        if len(ids) == 0:
            return
        if self.backend == "batch":
            self._batch.forward(ids=ids)
            return
        for i in ids:
            m, d = self._models[i], self._datas[i]
            self._push(i, m, d)
            mujoco.mj_forward(m, d)
            self._pull(i, d)
