import pytest

from evorew.config import ConfigError, from_dict, to_dict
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


def test_the_retired_particle_liquid_is_refused_with_the_reason():
    """Old configs and records carry ``liquid``: 'stream' is today's task, 'particles' is gone."""
    old = {**to_dict(TaskConfig(n_particles=8)), "liquid": "stream"}
    assert from_dict(TaskConfig, old) == TaskConfig(n_particles=8)
    with pytest.raises(ConfigError, match="'task.liquid' = 'particles'.*retired.*stream liquid"):
        from_dict(TaskConfig, {**old, "liquid": "particles"}, "task.")
    with pytest.raises(ConfigError, match="'liquid' = 'honey' is no longer valid"):
        from_dict(TaskConfig, {"liquid": "honey"})
    with pytest.raises(TypeError):
        TaskConfig(liquid="particles")
