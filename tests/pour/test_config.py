import pytest

from evorew.pour.config import TaskConfig


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_particles": 0}, "n_particles"),
        ({"target_fraction": 1.0}, "target_fraction"),
        ({"physics_dt": 0.003}, "substeps"),
        ({"physics_dt": 0.0}, "physics_dt"),
        ({"action_mode": "velocity"}, "action_mode"),
        ({"torque_scale": 0.0}, "torque_scale"),
        ({"particle_radius": 0.1}, "particle_radius"),
        ({"liquid": "honey"}, "liquid must be one of"),
        ({"discharge_coefficient": 0.0}, "discharge_coefficient"),
        ({"pose_tilt_range": (2.0, 1.0)}, "pose_tilt_range"),
        ({"pose_position_range": (0.1, 0.1)}, "pose_position_range"),
        ({"pose_untilt_rate": 0.0}, "pose_untilt_rate"),
        ({"pose_filter_s": -1.0}, "pose_filter_s"),
        ({"effort_reference": 0.0}, "effort_reference"),
    ],
)
def test_bad_values_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TaskConfig(**kwargs)


def test_derived_sizes():
    c = TaskConfig(control_hz=50.0, physics_dt=0.01, episode_seconds=10.0)
    assert c.n_substeps == 2
    assert c.episode_steps == 500
    c = TaskConfig(control_hz=25.0, physics_dt=0.01, episode_seconds=10.0)
    assert (c.n_substeps, c.episode_steps, c.control_dt) == (4, 250, pytest.approx(0.04))
    assert c.target_mass == pytest.approx(c.liquid_mass * c.target_fraction)
