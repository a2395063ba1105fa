"""The measurement function on hand-built physics arrays."""

import numpy as np
import pytest

from evorew.pour import measure as M
from evorew.pour.episode import CONTAINER, GLASS, RIM, SPILLED


def geometry(**kw):
    base = dict(
        container_centre=np.array([0.5, -0.1, 0.2]),
        container_inner_half=0.06,
        container_wall_height=0.07,
        container_wall=0.006,
        rim_band=0.04,
        glass_inner_half=0.03,
        glass_inner_half_height=0.05,
        particle_radius=0.01,
        particle_mass=0.01,
        n_particles=4,
        target_mass=0.02,
        effort_scale=0.02 / 0.1**2,  # 50 Hz, reference 10 % of the limits
        tare=3.0,
        overfill_penalty=1.0,
    )
    base.update(kw)
    return M.Geometry(**base)


def test_classify_each_outcome():
    g = geometry()
    glass_pos = np.array([[0.5, 0.1, 0.5]])
    glass_mat = np.eye(3)[None]
    pts = np.array(
        [
            [
                [0.5, 0.1, 0.48],  # inside the glass
                [0.52, -0.08, 0.21],  # on the container floor
                [0.5, -0.1 + 0.06 + 0.006 + 0.03, 0.21],  # just outside the wall, within the band
                [0.9, 0.4, 0.0],  # far away on the floor
            ]
        ]
    )
    np.testing.assert_array_equal(
        M.classify(pts, glass_pos, glass_mat, g)[0], [GLASS, CONTAINER, RIM, SPILLED]
    )


def test_classify_follows_the_glass_orientation():
    g = geometry()
    tilt = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # glass axis along world -y
    pts = np.array([[[0.5, 0.1 - 0.045, 0.5]]])  # 4.5 cm along the tilted axis
    assert M.classify(pts, np.array([[0.5, 0.1, 0.5]]), tilt[None], g)[0, 0] == GLASS
    assert M.classify(pts, np.array([[0.5, 0.1, 0.5]]), np.eye(3)[None], g)[0, 0] != GLASS


def test_accuracy_telescopes_to_the_credited_fraction():
    g = geometry()
    masses = np.array([0.0, 0.005, 0.012, 0.02, 0.026, 0.026])  # kg on the scale
    credit = np.zeros(1)
    total = 0.0
    pts = np.zeros((1, 4, 3))
    for k, mass in enumerate(masses):
        m = M.measure(
            pts,
            np.zeros((1, 3)),
            np.eye(3)[None],
            np.array([3.0 + mass * M.GRAVITY]),
            np.zeros((1, 7)),
            np.array([0.02 * k]),
            credit,
            g,
        )
        credit = m.credit
        total += float(m.accuracy[0])
    # 0.026 kg is 1.3 x the target: credit 1 - 0.3 = 0.7
    assert total == pytest.approx(0.7)
    assert m.mass[0] == pytest.approx(0.026)


def test_effort_is_the_squared_torque_over_the_reference_integrated_over_the_step():
    g = geometry()
    tau = np.array([[1.0, -1.0, 0.5, 0, 0, 0, 0]])
    m = M.measure(
        np.zeros((1, 4, 3)),
        np.zeros((1, 3)),
        np.eye(3)[None],
        np.array([3.0]),
        tau,
        np.array([0.0]),
        np.zeros(1),
        g,
    )
    # torques over their limits (1, -1, 0.5) are 10, -10, 5 reference torques; for 0.02 s
    assert m.effort[0] == pytest.approx(0.02 * (100 + 100 + 25) / 7)
    np.testing.assert_array_equal(m.terms().shape, (1, 3))


def test_roll_pitch_yaw_stays_continuous_past_upside_down():
    from evorew.pour.evaluate import continuous_rpy, rpy_from_mat
    from evorew.pour.kinematics import rot_x

    angles = np.linspace(0, 1.5 * np.pi, 200)  # tip about x by 270 degrees
    rpy = continuous_rpy(rpy_from_mat(rot_x(angles)))
    np.testing.assert_allclose(rpy[:, 0], angles, atol=1e-6)
    np.testing.assert_allclose(rpy[:, 1:], 0.0, atol=1e-6)
