"""The batched environment: protocol, determinism, resets, divergence, the scale."""

import dataclasses

import numpy as np
import pytest

from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import CONTAINER
from tests.pour.by_hand import place_particles, tilt_action

SHORT = TaskConfig(n_particles=8, episode_seconds=0.2)


def test_protocol_shapes_and_autoreset():
    env = BatchEnv(3, seed=0, config=SHORT)
    obs = env.reset(1)
    assert obs.shape == (3, env.obs_dim) and obs.dtype == np.float32
    for k in range(SHORT.episode_steps):
        obs, terms, done, info = env.step(np.zeros((3, env.act_dim)))
        assert terms.shape == (3, 3) and terms.dtype == np.float32
        assert {"poured_fraction", "spilled_fraction", "diverged"} <= set(info)
        assert done.all() == (k == SHORT.episode_steps - 1)
    # after the auto-reset the time fraction starts again at 0
    np.testing.assert_allclose(obs[:, -1 - env.act_dim], 0.0)
    np.testing.assert_allclose(terms[:, 1], SHORT.episode_seconds)


def test_same_seed_same_trajectory():
    a, b = BatchEnv(2, seed=5, config=SHORT), BatchEnv(2, seed=5, config=SHORT)
    rng = np.random.default_rng(0)
    for _ in range(5):
        act = rng.uniform(-1, 1, (2, a.act_dim))
        oa, ta, _, _ = a.step(act)
        ob, tb, _, _ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ta, tb)
    c = BatchEnv(2, seed=6, config=SHORT)
    assert not np.array_equal(c.reset(6), a.reset(5))


def test_batch_and_loop_backends_agree():
    a = BatchEnv(2, seed=3, config=SHORT, backend="batch")
    b = BatchEnv(2, seed=3, config=SHORT, backend="loop")
    for _ in range(4):
        act = np.full((2, a.act_dim), 0.3)
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])


def test_backends_agree_while_the_stream_pours():
    """Released spheres switch their contacts on per simulation; both backends do it alike."""
    cfg = TaskConfig(n_particles=8, episode_seconds=0.6, init_tilt=1.5)
    a = BatchEnv(2, seed=3, config=cfg, backend="batch")
    b = BatchEnv(2, seed=3, config=cfg, backend="loop")
    act = np.zeros((2, a.act_dim))
    act[:, 3] = 0.5  # keep tilting
    for _ in range(cfg.episode_steps - 1):
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
        np.testing.assert_array_equal(a.particle_pos(), b.particle_pos())
    assert a.pourer.state.active.sum() >= 2, "the test must pour"


def test_bad_actions_are_rejected():
    env = BatchEnv(2, seed=0, config=SHORT)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, env.act_dim)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full((2, env.act_dim), np.nan))


def test_divergence_resets_only_that_simulation():
    env = BatchEnv(2, seed=0, config=SHORT)
    env.step(np.zeros((2, env.act_dim)))
    env.sim.qvel[1, :] = 1e30  # blow up simulation 1
    obs, terms, done, info = env.step(np.zeros((2, env.act_dim)))
    assert info["diverged"].tolist() == [False, True]
    assert done.tolist() == [False, True]
    assert np.isfinite(obs).all() and np.all(terms[1] == 0)
    assert env.steps.tolist() == [2, 0]


def test_scale_weighs_the_particles_in_the_container():
    cfg = TaskConfig(n_particles=6)  # particles placed by hand
    env = BatchEnv(1, seed=0, config=cfg)
    m0 = env.last
    assert abs(m0.mass[0]) < 1e-6, "an empty container reads zero after the tare"
    c = env.geometry.container_centre
    pts = c + np.array(
        [[dx, dy, cfg.particle_radius + 0.002] for dx in (-0.03, 0, 0.03) for dy in (-0.02, 0.02)]
    )
    place_particles(env, pts)
    for _ in range(40):
        env.step(np.zeros((1, env.act_dim)))
    assert env.last.counts[0, CONTAINER] == 6
    assert env.last.mass[0] == pytest.approx(6 * env.episode_params(0)["particle_mass"], rel=0.02)


def test_joint_delta_moves_targets():
    cfg = dataclasses.replace(SHORT, action_mode="joint_delta")
    env = BatchEnv(1, seed=0, config=cfg)
    q0 = env.target_q.copy()
    env.step(np.eye(7)[None, 6])
    assert env.target_q[0, 6] - q0[0, 6] == pytest.approx(cfg.joint_delta_max)


@pytest.mark.slow
def test_violent_random_torques_keep_particles_out_of_the_geometry():
    cfg = TaskConfig(action_mode="torque", torque_scale=1.0, episode_seconds=4.0)
    env = BatchEnv(4, seed=2, config=cfg, autoreset=False)
    rng = np.random.default_rng(0)
    for _ in range(cfg.episode_steps):
        env.step(rng.uniform(-1, 1, (4, 7)))
    p = env.particle_pos()  # particles flung at ~5 m/s may dent a surface, never stay in it
    assert (p[..., 2] > 0.5 * cfg.particle_radius).all(), "a particle sank into the ground"
    c, half = env.geometry.container_centre, env.geometry.container_inner_half
    inside = (np.abs(p[..., 0] - c[0]) < half) & (np.abs(p[..., 1] - c[1]) < half)
    assert not (inside & (p[..., 2] < c[2] + 0.5 * cfg.particle_radius)).any()
    assert np.isfinite(env.sim.qpos).all()


def test_records_note_joint_velocity_limit_violations():
    from evorew.pour.evaluate import evaluate

    cfg = TaskConfig(n_particles=4, episode_seconds=1.0, action_mode="torque", torque_scale=1.0)
    calm = evaluate(lambda obs: np.zeros((len(obs), 7)), 1, seed=0, config=cfg)[0]
    wild = evaluate(lambda obs: np.ones((len(obs), 7)), 1, seed=0, config=cfg)[0]
    assert not any("velocity limit" in w for w in calm.warnings)
    assert any("velocity limit" in w for w in wild.warnings)


def test_an_episode_shorter_than_the_still_pouring_window_is_evaluated():
    from evorew.pour.actions import action_dim
    from evorew.pour.evaluate import STILL_POURING_WINDOW, evaluate

    cfg = TaskConfig(n_particles=4, episode_seconds=0.2)
    assert cfg.episode_steps < STILL_POURING_WINDOW * cfg.control_hz
    hold = lambda obs: np.zeros((len(obs), action_dim(cfg)))  # noqa: E731
    (rec,) = evaluate(hold, 1, seed=0, config=cfg)
    assert len(rec.time) == cfg.episode_steps and not rec.still_pouring  # upright and still


def test_a_reset_restarts_the_whole_controller_state():
    """After an episode the next one starts from scratch: the commanded pose, its filtered goal
    and the last action all restart (the same seed and actions give the same episode)."""
    cfg = TaskConfig(n_particles=4, episode_seconds=0.4)
    env = BatchEnv(1, seed=0, config=cfg)
    act = np.zeros((1, env.act_dim))  # small moves, inside the rate limits: the filter shows
    act[0, :3] = 0.02
    act[0, 3] = tilt_action(0.02, cfg)
    first = [env.step(act)[0] for _ in range(cfg.episode_steps)]
    env.reset(0)
    again = [env.step(act)[0] for _ in range(cfg.episode_steps)]
    np.testing.assert_array_equal(np.array(first[:-1]), np.array(again[:-1]))


def test_the_arm_carries_the_liquid_still_in_the_glass():
    """The controller compensates the glass and its nominal payload; the liquid still in the
    glass hangs on it as a force (the ghost spheres weigh nothing): a still arm holding a full
    glass of the nominal liquid needs almost no servo torque, one whose glass has emptied
    holds the overcompensated, lighter glass (as a real arm told its full load would)."""
    cfg = TaskConfig(n_particles=8, episode_seconds=4.0, action_mode="joint_delta", randomise=False)
    env = BatchEnv(2, seed=0, config=cfg)
    hold = np.zeros((2, env.act_dim))
    for _ in range(25):
        env.step(hold)
    full = np.abs(env.sim.actuator_force).max()
    b, mass = env.layout.glass_body, env.model.body_mass[env.layout.glass_body]
    np.testing.assert_allclose(env.sim.body_gravcomp[:, b], 1 + cfg.liquid_mass / mass)
    weight = env.sim.xfrc_applied[:, b, 2]
    np.testing.assert_allclose(weight, -cfg.liquid_mass * 9.81, rtol=0.02)
    assert full < 0.02  # N m: nothing to hold
    env.pourer.state.volume[1] = 0.0  # simulation 1's glass is empty (the liquid left)
    for _ in range(25):
        env.step(hold)
    assert env.sim.xfrc_applied[1, b, 2] == 0.0
    tau = np.abs(env.sim.actuator_force)
    assert tau[0].max() < 0.02 and tau[1].max() > 0.2  # 0.2 kg held off by the wrist and arm
    env.reset(0)
    np.testing.assert_allclose(env.sim.xfrc_applied[:, b, 2], weight)  # a reset refills the glass
    loop = BatchEnv(2, seed=0, config=cfg, backend="loop")
    loop.pourer.state.volume[1] = 0.0
    batch = BatchEnv(2, seed=0, config=cfg)
    batch.pourer.state.volume[1] = 0.0
    for _ in range(5):
        np.testing.assert_array_equal(loop.step(hold)[0], batch.step(hold)[0])


def _noisy_pour(env: BatchEnv, steps: int, seed: int = 0):
    """Tilt to pour for most of ``steps`` with action noise; yields after every step."""
    rng = np.random.default_rng(seed)
    tilt = tilt_action(1.7, env.config)
    for k in range(steps):
        act = rng.normal(0.0, 0.2, (env.num_envs, env.act_dim))
        act[:, 3] += tilt if k < 0.6 * steps else 0.0
        yield env.step(np.clip(act, -1, 1))


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_sleeping_particles_change_nothing_but_the_cost(backend):
    """Particles at rest (parked in waiting, settled and frozen) sleep, and the pour is the
    same: every term, the scale and every particle as without sleeping, episode after episode
    (the container's drawn place included, which a sleeping model sets only at a reset)."""
    cfg = TaskConfig(episode_seconds=2.0)
    a = BatchEnv(3, seed=4, config=cfg, backend=backend, sleep=True)
    b = BatchEnv(3, seed=4, config=cfg, backend=backend, sleep=False)
    asleep, poured = [], []
    trees = a.model.body_treeid[a.layout.particle_bodies]
    for (oa, ta, _, _), (ob, tb, _, _) in zip(
        _noisy_pour(a, 2 * cfg.episode_steps), _noisy_pour(b, 2 * cfg.episode_steps)
    ):
        np.testing.assert_allclose(oa, ob, atol=1e-5)
        np.testing.assert_allclose(ta, tb, atol=1e-5)
        np.testing.assert_allclose(a.particle_pos(), b.particle_pos(), atol=1e-5)
        np.testing.assert_allclose(a.scale_display, b.scale_display, atol=1e-6)
        asleep.append((a.sim.data(0).tree_asleep[trees] >= 0).sum())
        poured.append(a.pourer.state.active[0].sum())
    assert max(poured) > 20, "the test must pour"
    assert max(asleep) > 40, "the waiting particles must sleep"
    # the container stands where this episode drew it, in the simulation too
    import mujoco

    box = a.model.body("scale/base").id
    home = mujoco.MjData(a.model)
    mujoco.mj_forward(a.model, home)
    for i in range(3):
        drawn = a.container_centre[i] - a.geometry.container_centre
        assert np.abs(drawn[:2]).max() > 1e-3  # the episode moved it
        np.testing.assert_allclose(a.sim.data(i).xpos[box] - home.xpos[box], drawn, atol=1e-9)


def test_ghosts_are_parked_in_the_simulation_and_read_in_the_glass():
    """The liquid still in the glass is the pourer's volume: the simulation keeps its spheres
    parked away from the scene, and :meth:`BatchEnv.particle_pos` puts them in the glass."""
    from evorew.pour.episode import GLASS
    from evorew.pour.scene import park_positions

    env = BatchEnv(2, seed=0, config=SHORT)
    lay = env.layout
    parked = env.sim.qpos[:, lay.particle_qpos]
    np.testing.assert_allclose(parked, np.broadcast_to(park_positions(8), parked.shape))
    assert (env.last.classes == GLASS).all()
    gpos, _ = env.glass_pose()
    assert (np.linalg.norm(env.particle_pos() - gpos[:, None], axis=-1) < 0.06).all()
