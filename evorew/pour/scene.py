"""The pouring scene: the Panda holding the glass of liquid over a container on a scale.

:func:`build_scene` composes the entities into one MJCF model; :func:`compile_scene` compiles it
and returns the :class:`Layout` (indices into MuJoCo's arrays) that the batched environment (and
through it the dm_env and Gymnasium envs), the controllers and the evaluator read. World frame: x
forward from the robot, y left, z up, robot base at the origin on the floor.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from dm_control import composer, mjcf

from evorew.pour import props, robot
from evorew.pour.config import TaskConfig

GLASS_IN_FLANGE_POS = (0.0, 0.0, props.GLASS_INNER_HALF + 0.05)
#: The glass axis is perpendicular to the flange axis (a rotation of +90 degrees about the flange
#: y axis), like a side grasp: at the home pose the flange points horizontally to the robot's
#: right, so rolling joint 7 tips the glass about a horizontal axis, all the way over.
GLASS_IN_FLANGE_QUAT = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)
#: Clearance between the glass bottom and the container's rim at the home pose.
RIM_CLEARANCE = 0.05
TABLE_HALF = (0.3, 0.35)


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where things live in the compiled model's arrays (all indices are plain ints)."""

    arm_qpos: np.ndarray  # [7] qpos addresses of the arm joints
    arm_dof: np.ndarray  # [7] dof addresses of the arm joints
    particle_qpos: np.ndarray  # [P, 3] qpos addresses (x, y, z) of every particle
    particle_dof: np.ndarray  # [P, 3]
    particle_geoms: np.ndarray  # [P] geom ids of the spheres
    particle_bodies: np.ndarray  # [P] their body ids
    link_bodies: np.ndarray  # [L] body ids: link0..link7, flange, glass
    glass_body: int
    glass_site: int  # the glass centre: the end-effector of the records
    mouth_site: int
    load_sensor_adr: int  # sensordata address of the 3-axis force sensor
    glass_contact_adr: int  # sensordata address of the glass-on-container contact force
    container_centre: np.ndarray  # [3] world position of the container's inner floor centre
    glass_home: np.ndarray  # [3] world position of the glass centre at the home pose
    tare: float  # scale reading (N) with the container empty


def _glass_home(config: TaskConfig) -> np.ndarray:
    """World position of the glass centre at ``robot.Q_HOME`` (forward kinematics)."""
    arena = composer.Arena()
    panda = robot.Panda()
    arena.attach(panda)
    glass = props.Glass()
    panda.flange_site.attach(glass.mjcf_model).set_attributes(
        pos=GLASS_IN_FLANGE_POS, quat=GLASS_IN_FLANGE_QUAT
    )
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    physics.bind(panda.joints).qpos = robot.Q_HOME
    physics.forward()
    return physics.bind(glass.mjcf_model.find("site", "centre")).xpos.copy()


@dataclasses.dataclass
class Scene:
    """The composed entities (:func:`make_layout` reads their indices)."""

    arena: composer.Arena
    panda: robot.Panda
    glass: props.Glass
    liquid: props.Liquid
    scale: props.ScaleContainer
    container_centre: np.ndarray
    glass_home: np.ndarray


def build_scene(config: TaskConfig) -> Scene:
    """Compose the MJCF scene for ``config``."""
    home = _glass_home(config)
    arena = composer.Arena()
    root = arena.mjcf_model
    _options(root, config)
    _floor_and_lights(root)
    panda = robot.Panda(action_mode=config.action_mode)
    arena.attach(panda)
    # The controller is told the nominal liquid as payload (batch.BatchEnv sets the glass's
    # gravity compensation); the liquid's weight hangs on the glass as a force (batch.hang_liquid).
    glass = props.Glass()
    panda.flange_site.attach(glass.mjcf_model).set_attributes(
        pos=GLASS_IN_FLANGE_POS, quat=GLASS_IN_FLANGE_QUAT
    )
    liquid = props.Liquid(
        n=config.n_particles,
        radius=config.particle_radius,
        mass=config.particle_mass,
    )
    arena.attach(liquid)
    scale, centre = _table_and_scale(arena, config, home, glass)
    _cameras(root, (home + centre) / 2)
    return Scene(arena, panda, glass, liquid, scale, centre, home)


def _options(root, config: TaskConfig) -> None:
    root.option.timestep = config.physics_dt
    root.option.integrator = "implicitfast"
    root.option.cone = "pyramidal"
    # CG on sparse Jacobians is the fastest solver for ~100 particle contacts (measured).
    root.option.solver = "CG"
    root.option.jacobian = "sparse"
    root.size.memory = "20M"
    root.visual.__getattr__("global").offwidth = 960
    root.visual.__getattr__("global").offheight = 720


def _floor_and_lights(root) -> None:
    root.asset.add(
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        width=256,
        height=256,
        rgb1=[0.82, 0.82, 0.8],
        rgb2=[0.72, 0.72, 0.7],
    )
    root.asset.add("material", name="grid", texture="grid", texrepeat=[8, 8])
    root.worldbody.add(
        "geom",
        name="floor",
        type="plane",
        size=[2, 2, 0.1],
        material="grid",
        contype=props.WORLD_CONTYPE,
        conaffinity=props.WORLD_CONAFFINITY,
        friction=[0.8, 0.005, 0.0001],
    )
    root.worldbody.add("light", name="top", pos=[0.4, 0, 2.0], dir=[0, 0, -1], diffuse=[0.7] * 3)
    root.worldbody.add(
        "light", name="front", pos=[1.6, -1.0, 1.2], dir=[-1, 0.6, -0.6], diffuse=[0.4] * 3
    )


def _table_and_scale(arena, config: TaskConfig, home: np.ndarray, glass):
    """The table and the container on its scale; returns the scale entity and the container's
    inner floor centre [3]."""
    root = arena.mjcf_model
    # The container stands on a table so that its rim is RIM_CLEARANCE below the glass bottom.
    cx, cy = home[0] + config.container_offset[0], home[1] + config.container_offset[1]
    glass_bottom = home[2] - props.GLASS_INNER_HALF_HEIGHT - 2 * props.GLASS_FLOOR
    rim = glass_bottom - RIM_CLEARANCE
    table_top = rim - props.CONTAINER_WALL_HEIGHT - props.ScaleContainer.floor_height()
    root.worldbody.add(
        "geom",
        name="table",
        type="box",
        size=[TABLE_HALF[0], TABLE_HALF[1], table_top / 2],
        pos=[cx, cy, table_top / 2],
        rgba=[0.55, 0.45, 0.35, 1],
        contype=props.WORLD_CONTYPE,
        conaffinity=props.WORLD_CONAFFINITY,
        friction=[0.8, 0.005, 0.0001],
    )
    scale = props.ScaleContainer()
    arena.attach(scale).pos = [cx, cy, table_top]
    # The glass's net contact force on the container, subtracted from the scale reading.
    root.sensor.add(
        "contact",
        name="glass_on_container",
        body1=glass.body,
        body2=scale.container,
        data="force",
        reduce="netforce",
    )
    return scale, np.array([cx, cy, table_top + props.ScaleContainer.floor_height()])


def _cameras(root, mid: np.ndarray) -> None:
    root.worldbody.add(
        "camera",
        name="pour",
        mode="fixed",
        pos=[mid[0] + 0.75, mid[1] - 0.2, mid[2] + 0.25],
        xyaxes=_xyaxes(np.array([-0.75, 0.2, -0.25])),
    )
    root.worldbody.add(
        "camera",
        name="side",
        mode="fixed",
        pos=[mid[0], mid[1] - 0.9, mid[2] + 0.2],
        xyaxes=_xyaxes(np.array([0.0, 0.9, -0.2])),
    )


def _xyaxes(forward: np.ndarray) -> list[float]:
    """Camera x and y axes for a camera looking along ``forward`` with world z up."""
    f = forward / np.linalg.norm(forward)
    x = np.cross(f, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return [*x.tolist(), *y.tolist()]


def compile_scene(config: TaskConfig) -> tuple[mujoco.MjModel, Layout, Scene]:
    """Compile the scene to a raw ``mujoco.MjModel`` plus its :class:`Layout`."""
    scene = build_scene(config)
    physics = mjcf.Physics.from_mjcf_model(scene.arena.mjcf_model)
    return physics.model._model, make_layout(scene, physics, config), scene


def park_positions(n: int) -> np.ndarray:
    """[n, 3] where the simulation keeps particles that are not poured (the liquid still in
    the glass is a volume, :mod:`evorew.pour.liquid`): 3 m to the side of the table, 5 cm
    apart, clear of everything (and without contacts). Their place in the glass is computed
    for the records (``BatchEnv.particle_pos``), not simulated."""
    return np.array([0.0, 3.0, 0.0]) + np.arange(n)[:, None] * [0.05, 0.0, 0.0]


def make_layout(scene: Scene, physics: mjcf.Physics, config: TaskConfig) -> Layout:
    """The :class:`Layout` of ``scene`` compiled into ``physics`` (any dm_control physics)."""
    model = physics.model._model  # the raw mujoco.MjModel
    bind = physics.bind
    arm_qpos = np.asarray(bind(scene.panda.joints).qposadr, dtype=int)
    pj = [b.find_all("joint") for b in scene.liquid.bodies]
    particle_qpos = np.array([[int(bind(j).qposadr) for j in js] for js in pj])
    load_adr = int(bind(scene.scale.sensor).adr)
    contact_adr = int(model.sensor_adr[model.sensor("glass_on_container").id])
    # Tare: the scale's z reading with an empty container, particles parked far away.
    data = mujoco.MjData(model)
    data.qpos[arm_qpos] = robot.Q_HOME
    data.qpos[particle_qpos] = park_positions(config.n_particles)
    mujoco.mj_forward(model, data)
    links = [*scene.panda.bodies, scene.glass.body]
    return Layout(
        arm_qpos=arm_qpos,
        arm_dof=np.asarray(bind(scene.panda.joints).dofadr, dtype=int),
        particle_qpos=particle_qpos,
        particle_dof=np.array([[int(bind(j).dofadr) for j in js] for js in pj]),
        particle_geoms=np.array([int(bind(g).element_id) for g in scene.liquid.geoms]),
        particle_bodies=np.array([int(bind(b).element_id) for b in scene.liquid.bodies]),
        link_bodies=np.array([int(bind(b).element_id) for b in links]),
        glass_body=int(bind(scene.glass.body).element_id),
        glass_site=int(bind(scene.glass.mjcf_model.find("site", "centre")).element_id),
        mouth_site=int(bind(scene.glass.mjcf_model.find("site", "mouth")).element_id),
        load_sensor_adr=load_adr,
        glass_contact_adr=contact_adr,
        container_centre=scene.container_centre,
        glass_home=scene.glass_home,
        tare=float(load_reading(data.sensordata, load_adr, contact_adr)),
    )


def load_reading(sensordata: np.ndarray, adr: int, contact_adr: int) -> np.ndarray:
    """Raw scale z reading(s) in newtons from ``sensordata`` ([..., nsensordata]).

    MuJoCo's force sensor gives the force the scale exerts on the container (site frame, world
    aligned; up is +z). The glass's net contact force on the container (world frame, pointing
    into the container: negative z when pressing down) is added back out, so the reading is
    what the liquid and the container weigh.
    """
    return sensordata[..., adr + 2] + sensordata[..., contact_adr + 2]
