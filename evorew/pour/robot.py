"""A Franka Emika Panda built from its published kinematics, as a composer entity.

Sources:
  * Kinematics (Craig / modified DH: a_{i-1}, d_i, alpha_{i-1}), joint position, velocity and torque
    limits: Franka Emika, "Robot and interface specifications", FCI documentation
    (frankaemika.github.io/docs/control_parameters.html).
  * Link masses: C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic
    Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
    Penalty-Based Optimization", IEEE RA-L 4(4), 2019 (Table of identified masses, rounded).

Links are capsules (MJX-friendly). Link inertias follow from the capsule geometry and the
identified masses. Gravity is compensated by MuJoCo's ``gravcomp`` on every link (the Panda's
controller does the same), so actuators only supply the torques a controller asks for.
"""

from __future__ import annotations

import numpy as np
from dm_control import composer, mjcf

#: Craig DH rows (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7, then the flange.
DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
FLANGE_D = 0.107
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
Q_MID, Q_HALF = (Q_MAX + Q_MIN) / 2, (Q_MAX - Q_MIN) / 2
QD_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
#: Joint acceleration limits, rad/s^2 (franka_description, robots/panda/joint_limits.yaml; the
#: FCI "Limits for Panda" table gives the same values).
QDD_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
LINK_MASS = np.array([4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74])
#: Joint damping (N m s / rad) and reflected rotor inertia (kg m^2): the real arm's joint
#: friction and gearing, which also keep light distal links stable at a 5 ms step.
DAMPING = np.array([2.0, 2.0, 2.0, 2.0, 0.5, 0.5, 0.5])
ARMATURE = np.array([0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
#: A pose that points the flange horizontally to the robot's right (world -y) with the glass
#: upright at (0.5, -0.05, 0.45), joint 7 with 5 rad of travel to tip it (solved once by inverse
#: kinematics with a joint-limit margin of 0.7 rad; see tests/pour).
Q_HOME = np.array([0.164, 0.01, 0.146, -2.157, -1.394, 1.315, 2.189])

#: Capsule (radius, local end point) of each link body, from its frame origin towards the next.
_LINK_GEOMS = (
    (0.06, (0.0, 0.0, -0.10)),
    (0.06, (0.0, -0.20, 0.0)),
    (0.055, (0.0825, 0.0, -0.10)),
    (0.055, (-0.0825, 0.25, 0.0)),
    (0.05, (0.0, 0.0, -0.22)),
    (0.045, (0.088, 0.0, 0.0)),
    (0.04, (0.0, 0.0, 0.07)),
)

#: Collision groups: the arm touches only the static world (table, container), not particles.
ARM_CONTYPE, ARM_CONAFFINITY = 2, 0


def dh_pose(a: float, d: float, alpha: float) -> tuple[list[float], list[float]]:
    """Body position and quaternion (w, x, y, z) of a modified-DH frame relative to its parent.

    ``T = RotX(alpha) TransX(a) TransZ(d)``; the joint then rotates about the new z axis.
    """
    pos = [a, -d * np.sin(alpha), d * np.cos(alpha)]
    quat = [np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0]
    return [float(v) for v in pos], [float(v) for v in quat]


#: Joint-space servo gains used in ``joint_delta`` mode (N m / rad and N m s / rad); MuJoCo runs
#: the servo at the physics rate, implicitly in its velocity term.
KP = np.array([400.0, 400.0, 400.0, 400.0, 60.0, 60.0, 30.0])
KV = np.array([40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 2.0])


class Panda(composer.Entity):
    """7-DoF Panda.

    ``action_mode="torque"``: motors, ctrl in [-1, 1] times the joint's torque limit.
    ``action_mode="joint_delta"``: joint servos, ctrl is the target angle (rad), the torque
    ``KP (ctrl - q) - KV qdot`` clamped to the torque limits.
    Either way ``actuator_force / TAU_MAX`` is the normalised torque the effort term reads.
    """

    def _build(self, name: str = "panda", action_mode: str = "torque") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        root = self._mjcf_root
        root.default.joint.limited = "true"
        root.default.geom.contype = ARM_CONTYPE
        root.default.geom.conaffinity = ARM_CONAFFINITY
        root.default.geom.rgba = (0.92, 0.92, 0.92, 1)
        base = root.worldbody.add("body", name="link0")
        base.add("geom", type="capsule", size=[0.07], fromto=[0, 0, 0.02, 0, 0, 0.2], mass=2.8)
        self._bodies = [base]
        self._joints = []
        parent = base
        for i, (a, d, alpha) in enumerate(DH):
            pos, quat = dh_pose(a, d, alpha)
            body = parent.add("body", name=f"link{i + 1}", pos=pos, quat=quat, gravcomp=1)
            joint = body.add(
                "joint",
                name=f"joint{i + 1}",
                type="hinge",
                axis=[0, 0, 1],
                range=[Q_MIN[i], Q_MAX[i]],
                damping=DAMPING[i],
                armature=ARMATURE[i],
            )
            radius, end = _LINK_GEOMS[i]
            body.add(
                "geom",
                name=f"link{i + 1}_geom",
                type="capsule",
                size=[radius],
                fromto=[0, 0, 0, *end],
                mass=LINK_MASS[i],
                rgba=(0.2, 0.2, 0.2, 1) if i in (0, 4) else None,
            )
            self._bodies.append(body)
            self._joints.append(joint)
            parent = body
        flange = parent.add("body", name="flange", pos=[0, 0, FLANGE_D], gravcomp=1)
        self._flange_site = flange.add("site", name="flange", size=[0.01], rgba=(1, 0, 0, 1))
        self._bodies.append(flange)
        if action_mode == "torque":
            self._actuators = [
                root.actuator.add(
                    "motor",
                    name=f"motor{i + 1}",
                    joint=j,
                    gear=[TAU_MAX[i]],
                    ctrlrange=[-1, 1],
                    ctrllimited="true",
                    forcerange=[-TAU_MAX[i], TAU_MAX[i]],
                    forcelimited="true",
                )
                for i, j in enumerate(self._joints)
            ]
        else:
            self._actuators = [
                root.actuator.add(
                    "general",
                    name=f"servo{i + 1}",
                    joint=j,
                    gainprm=[KP[i]],
                    biastype="affine",
                    biasprm=[0, -KP[i], -KV[i]],
                    ctrlrange=[Q_MIN[i], Q_MAX[i]],
                    ctrllimited="true",
                    forcerange=[-TAU_MAX[i], TAU_MAX[i]],
                    forcelimited="true",
                )
                for i, j in enumerate(self._joints)
            ]

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def joints(self) -> list:
        return self._joints

    @property
    def actuators(self) -> list:
        return self._actuators

    @property
    def bodies(self) -> list:
        """link0 (base), link1..link7, flange."""
        return self._bodies

    @property
    def flange_site(self):
        return self._flange_site
