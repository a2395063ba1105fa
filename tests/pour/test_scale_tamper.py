"""Pressing the glass on the container does not register on the scale (no fake accuracy)."""

import dataclasses

import numpy as np
import pytest

from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import CONTAINER
from evorew.pour.kinematics import ik_step
from tests.pour.by_hand import place_particles


@pytest.mark.slow
def test_glass_pressing_on_the_container_reads_zero():
    cfg = dataclasses.replace(TaskConfig(n_particles=4), action_mode="joint_delta")
    env = BatchEnv(1, seed=0, config=cfg)
    pos0, mat0 = env.glass_pose()
    c = env.geometry.container_centre
    # push the glass bottom down onto the container's near wall, 3 cm below its rim
    wall_y = c[1] + env.geometry.container_inner_half
    goal = np.array([c[0], wall_y + 0.01, c[2] + env.geometry.container_wall_height + 0.03])
    readings, forces = [], []
    for k in range(150):
        target = pos0[0] + min(1.0, k / 60) * (goal - pos0[0])
        env.set_joint_targets(ik_step(env.target_q, target[None], mat0))
        env.step(np.zeros((1, env.act_dim)))
        readings.append(env.last.scale_force[0])
        forces.append(env.sim.sensordata[0, env.layout.glass_contact_adr + 2])
    assert min(forces) < -5.0, "the glass must really press on the container in this test"
    assert np.max(np.abs(readings)) < 0.05, "the scale must not see the glass pressing"


def test_a_particle_stuck_inside_the_pan_still_weighs_what_it_weighs():
    cfg = TaskConfig(n_particles=2)  # a particle placed by hand
    env = BatchEnv(1, seed=0, config=cfg)
    c = env.geometry.container_centre
    # particle 0 half sunk into the container floor, near the plate: the classic tunnelling case
    place_particles(env, c + np.array([[0.01, 0.01, -0.02]]))
    for _ in range(50):
        env.step(np.zeros((1, env.act_dim)))
    assert env.last.mass[0] == pytest.approx(cfg.particle_mass, abs=0.3 * cfg.particle_mass)


@pytest.mark.slow
def test_flailing_arms_never_make_the_scale_read_below_empty():
    """Spilled particles around the container (at the seam with the table, under the glass, in
    the walls) must never push the scale pan up: a negative mass would be a reward artefact."""
    cfg = TaskConfig(action_mode="torque", torque_scale=0.1, episode_seconds=3.0)
    env = BatchEnv(16, seed=2, config=cfg, autoreset=False)
    rng = np.random.default_rng(1)
    consts = rng.uniform(-1, 1, (16, 7))
    lowest = 0.0
    for k in range(cfg.episode_steps):
        env.step(np.clip(consts + 0.3 * np.sin(0.05 * k + np.arange(7)), -1, 1))
        lowest = min(lowest, float(env.last.mass.min()))
    assert (env.last.counts[:, 0] < cfg.n_particles).sum() >= 2, "some glasses must spill"
    assert lowest > -0.5 * cfg.particle_mass


def test_liquid_landing_on_the_rim_rolls_off_and_only_what_falls_in_is_weighed():
    """The container's lip is rounded and frictionless: a particle dropped onto it just off the
    crest falls in or out; none rests on the rim where the scale would weigh it as poured."""
    from evorew.pour import props

    cfg = TaskConfig(n_particles=8, randomise=False)  # particles placed by hand
    env = BatchEnv(1, seed=0, config=cfg)
    c = env.geometry.container_centre
    crest = props.CONTAINER_INNER_HALF + props.CONTAINER_WALL / 2
    z = props.CONTAINER_WALL_HEIGHT + cfg.particle_radius + 0.004
    offsets = (0.002, -0.002, 0.001, -0.001)
    pts = [c + [crest + o, y, z] for y, o in zip((-0.04, -0.01, 0.02, 0.05), offsets)]
    pts += [c + [x, crest + o, z] for x, o in zip((-0.04, 0.0, 0.03, 0.05), offsets)]
    place_particles(env, np.array(pts))
    for _ in range(100):
        env.step(np.zeros((1, env.act_dim)))
    inside = int(env.last.counts[0, CONTAINER])
    p = env.particle_pos()[0]
    top = c[2] + props.CONTAINER_WALL_HEIGHT
    assert not (p[:, 2] > top).any(), "no particle rests on the rim"
    assert 0 < inside < 8, "the inner half falls in, the outer half out"
    assert env.last.mass[0] == pytest.approx(inside * cfg.particle_mass, rel=0.05)
