"""The glass, the liquid's spheres, and the container on its digital scale (composer entities).

All collision geometry is boxes and spheres (MJX-friendly).
"""

from __future__ import annotations

import numpy as np
from dm_control import composer, mjcf

# Glass (metres, in the glass frame: z along the glass axis, origin at the glass centre).
GLASS_INNER_HALF = 0.03
GLASS_INNER_HALF_HEIGHT = 0.055
GLASS_WALL = 0.004
GLASS_FLOOR = 0.006  # half-thickness
GLASS_MASS = 0.15
# Container (in the container frame: origin at the inner floor centre).
CONTAINER_INNER_HALF = 0.065
CONTAINER_WALL_HEIGHT = 0.07
CONTAINER_WALL = 0.006
CONTAINER_FLOOR = 0.015  # half-thickness above the scale housing
#: How far the container's floor box reaches below the table top (see ScaleContainer).
SKIRT = 0.02
CONTAINER_MASS = 0.3
SCALE_HALF = (0.1, 0.1, 0.012)
#: Collision bits. Liquid touches everything but the arm; the glass touches liquid, the container
#: and the world; the container and the scale touch liquid and the glass; the arm touches only the
#: world (table, floor). The scale subtracts the glass's own contact force on the container (a
#: contact sensor), so pressing the glass on the container cannot fake accuracy.
LIQUID_CONTYPE, LIQUID_CONAFFINITY = 1, 0
GLASS_CONTYPE, GLASS_CONAFFINITY = 4, 1
CONTAINER_CONTYPE, CONTAINER_CONAFFINITY = 8, 5
WORLD_CONTYPE, WORLD_CONAFFINITY = 8, 7

_GLASS_RGBA = (0.7, 0.85, 1.0, 0.35)
_LIQUID_RGBA = (0.15, 0.45, 0.95, 1.0)


def _open_box(
    body, half: float, half_height: float, wall: float, floor: float, rgba, origin=(0, 0, 0), **kw
) -> None:
    """Floor (half-thickness ``floor``) and four walls (half-thickness ``wall``) of an open-top
    box whose inner floor is at z=-half_height relative to ``origin`` (the box's centre). Thick
    floors keep fast particles from tunnelling (a particle must sink deeper than its radius plus
    the half-thickness to cross)."""
    h = half_height
    o = np.asarray(origin, dtype=float)
    body.add(
        "geom",
        name="floor",
        type="box",
        size=[half + 2 * wall, half + 2 * wall, floor],
        pos=(o + [0, 0, -h - floor]).tolist(),
        rgba=rgba,
        **kw,
    )
    for name, pos, size in (
        ("wall_px", [half + wall, 0, 0], [wall, half + 2 * wall, h]),
        ("wall_nx", [-half - wall, 0, 0], [wall, half + 2 * wall, h]),
        ("wall_py", [0, half + wall, 0], [half, wall, h]),
        ("wall_ny", [0, -half - wall, 0], [half, wall, h]),
    ):
        body.add("geom", name=name, type="box", size=size, pos=(o + pos).tolist(), rgba=rgba, **kw)


class Glass(composer.Entity):
    """An open glass with box walls, rigidly held at the flange by a short bracket, gravity
    compensated (the liquid's share is added as it pours: ``evorew.pour.batch.pour_liquid``)."""

    def _build(self, name: str = "glass") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        body = self._mjcf_root.worldbody.add("body", name="glass", gravcomp=1.0)
        _open_box(
            body,
            GLASS_INNER_HALF,
            GLASS_INNER_HALF_HEIGHT,
            GLASS_WALL / 2,
            GLASS_FLOOR,
            _GLASS_RGBA,
            contype=GLASS_CONTYPE,
            conaffinity=GLASS_CONAFFINITY,
            condim=1,
            mass=GLASS_MASS / 5,
        )
        # Bracket from the flange to the glass wall; visual only.
        body.add(
            "geom",
            name="bracket",
            type="box",
            size=[0.012, 0.012, 0.03],
            pos=[-GLASS_INNER_HALF - 0.03, 0, 0],
            rgba=(0.3, 0.3, 0.3, 1),
            contype=0,
            conaffinity=0,
            mass=0.01,
            euler=[0, np.pi / 2, 0],
        )
        self._centre = body.add("site", name="centre", size=[0.005], rgba=(0, 1, 0, 1))
        self._mouth = body.add(
            "site",
            name="mouth",
            pos=[0, 0, GLASS_INNER_HALF_HEIGHT],
            size=[0.005],
            rgba=(1, 1, 0, 1),
        )
        self._body = body

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def body(self):
        return self._body


class Liquid(composer.Entity):
    """``n`` frictionless spheres, each on three world-aligned slide joints.

    Every particle body sits at the world origin, so its three joint positions *are* its world
    position; three slide joints cost about 1/1.6 of a free joint (measured). The spheres start
    without contacts, as ghosts of the liquid in the glass; the liquid switches each one on when
    it leaves the glass (``evorew.pour.liquid``).
    """

    def _build(
        self,
        n: int = 32,
        radius: float = 0.0085,
        mass: float = 0.2 / 32,
        name: str = "liquid",
    ) -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        self._mjcf_root.default.joint.damping = 0.002
        self._mjcf_root.default.joint.type = "slide"
        self._mjcf_root.default.joint.limited = "false"
        self.n = n
        self.bodies = []
        for i in range(n):
            b = self._mjcf_root.worldbody.add("body", name=f"p{i}")
            for axis, a in zip("xyz", np.eye(3)):
                b.add("joint", name=f"p{i}_{axis}", axis=a)
            b.add(
                "geom",
                name=f"p{i}",
                type="sphere",
                size=[radius],
                mass=mass,
                rgba=_LIQUID_RGBA,
                contype=0,  # a ghost until it leaves the glass (then LIQUID_CONTYPE)
                conaffinity=0,
                condim=1,
                solref=[0.01, 1.0],
                priority=0,
            )
            self.bodies.append(b)
        self.geoms = [b.find_all("geom")[0] for b in self.bodies]

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root


class ScaleContainer(composer.Entity):
    """A container standing on a digital scale; the scale's force sensor reads the z-force.

    The weighing pan (the scale's top plate) and the container are one rigid body, welded to the
    scale's base; MuJoCo's ``force`` sensor at the pan's bottom gives the force the base exerts
    on the pan and everything resting on it. Keeping plate and container in one body makes the
    reading robust: a particle wedged between them pushes on one body, so it weighs what it
    weighs. The reading with an empty container is the tare; (force - tare) / g is the mass of
    liquid in the container.
    """

    def _build(self, name: str = "scale") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        root = self._mjcf_root
        base = root.worldbody.add("body", name="base")
        pan = base.add("body", name="container")
        # The scale's housing is drawn but does not collide: the container's floor box itself
        # reaches down through it and SKIRT below the table top, so no particle can get under the
        # pan or be wedged at a seam where a contact would push the pan up.
        pan.add(
            "geom",
            name="plate",
            type="box",
            size=list(SCALE_HALF),
            pos=[0, 0, SCALE_HALF[2]],
            rgba=(0.25, 0.25, 0.28, 1),
            contype=0,
            conaffinity=0,
            mass=0.01,
        )
        h = CONTAINER_WALL_HEIGHT / 2
        inner_floor = self.floor_height()
        # Frictionless, like a wet smooth container: liquid slides off its walls.
        collide = dict(contype=CONTAINER_CONTYPE, conaffinity=CONTAINER_CONAFFINITY, condim=1)
        rgba = (0.85, 0.55, 0.3, 1)
        _open_box(
            pan,
            CONTAINER_INNER_HALF,
            h,
            CONTAINER_WALL / 2,
            (inner_floor + SKIRT) / 2,
            rgba,
            origin=(0.0, 0.0, inner_floor + h),
            mass=CONTAINER_MASS / 5,
            **collide,
        )
        # A rounded lip on every wall: a particle landing on the rim rolls off, in or out, as
        # liquid does; on the flat 6 mm top of a box wall it would rest and weigh on the scale.
        c, top, r = (
            CONTAINER_INNER_HALF + CONTAINER_WALL / 2,
            inner_floor + 2 * h,
            CONTAINER_WALL / 2,
        )
        for name, (x0, y0, x1, y1) in {
            "lip_px": (c, -c, c, c),
            "lip_nx": (-c, -c, -c, c),
            "lip_py": (-c, c, c, c),
            "lip_ny": (-c, -c, c, -c),
        }.items():
            pan.add(
                "geom",
                name=name,
                type="capsule",
                size=[r],
                fromto=[x0, y0, top, x1, y1, top],
                rgba=rgba,
                mass=0.001,
                **collide,
            )
        self._site = pan.add("site", name="load", pos=[0, 0, 0], size=[0.005])
        self._sensor = root.sensor.add("force", name="load", site=self._site)
        self._container = pan

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def container(self):
        return self._container

    @property
    def sensor(self):
        return self._sensor

    @staticmethod
    def floor_height() -> float:
        """Height of the container's inner floor above the scale's base."""
        return 2 * SCALE_HALF[2] + 2 * CONTAINER_FLOOR
