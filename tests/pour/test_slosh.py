"""Physics that is honest at speed: slosh, per-episode liquid and container, the Panda's limits,
the policy's senses and the effort the motors pay."""

import dataclasses

import numpy as np
import pytest

from evorew.pour import actions, liquid, observation, robot
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig

CFG = TaskConfig()
MODEL = liquid.LiquidModel.from_config(CFG)
G = 9.81


def _free_oscillation(viscosity: float, dt: float = 0.04, seconds: float = 3.0):
    """Slope of a glass jerked sideways then held still: (time, slope x) after the jerk."""
    pourer = liquid.Pourer(MODEL, 1, dt)
    eye = np.eye(3)[None]
    pourer.reset(np.array([0]), np.zeros((1, 3)), eye, viscosity=np.array([viscosity]))
    x = 0.0
    out = []
    for k in range(int(seconds / dt)):
        if k < 3:  # 3 control steps of motion, then still: a free oscillation follows
            x += 0.01
        pourer.step(np.array([[x, 0.0, 0.0]]), eye, np.zeros((1, MODEL.n_particles, 3)))
        if k >= 4:
            out.append((k * dt, pourer.state.slope[0, 0]))
    t, s = np.array(out).T
    return t, s


@pytest.mark.parametrize("viscosity", [1e-6, 1e-4])
def test_free_slosh_frequency_and_decay_match_the_formulas(viscosity):
    t, s = _free_oscillation(viscosity, dt=0.005, seconds=4.0)
    omega = MODEL.slosh_omega(np.array([MODEL.volume0]), np.array([G]))[0]
    zeta = MODEL.slosh_zeta(np.array([viscosity]))[0]
    assert omega / (2 * np.pi) == pytest.approx(3.6, abs=0.1), "the 6 cm glass half full: 3.6 Hz"
    # frequency from the zero crossings
    cross = t[1:][np.diff(np.sign(s)) != 0]
    period = 2 * np.mean(np.diff(cross))
    wd = omega * np.sqrt(1 - zeta**2)
    assert 2 * np.pi / period == pytest.approx(wd, rel=0.1)
    # decay from successive positive peaks
    peaks = [i for i in range(1, len(s) - 1) if s[i] > s[i - 1] and s[i] >= s[i + 1] and s[i] > 0]
    ratio = s[peaks[4]] / s[peaks[0]]
    measured = -np.log(ratio) / (t[peaks[4]] - t[peaks[0]])
    assert measured == pytest.approx(zeta * omega, rel=0.1)


def test_the_slosh_is_stable_and_exact_at_the_control_rate():
    t1, s1 = _free_oscillation(1e-4, dt=0.04)
    t2, s2 = _free_oscillation(1e-4, dt=0.005)
    assert np.isfinite(s1).all() and np.abs(s1).max() < 1.0
    # the same motion sampled coarsely: the 25 Hz oscillator stays on the fine one's envelope
    assert np.abs(s1).max() == pytest.approx(np.abs(s2).max(), rel=0.5)


def test_water_damps_less_than_syrup():
    z = MODEL.slosh_zeta(np.array([1e-6, 1e-4]))
    assert z[0] == pytest.approx(0.0062, abs=0.001) and z[1] == pytest.approx(0.062, abs=0.01)


def _tilt_then_stop(rate: float, config: TaskConfig, final: float = 1.1, seconds: float = 3.0):
    """Tip the glass from upright to ``final`` rad at ``rate`` and hold it; particles released."""
    env = BatchEnv(1, seed=3, config=config, autoreset=False)
    lo, hi = actions.pose_limits(config)
    tilt = 0.0
    for _ in range(int(seconds / config.control_dt)):
        tilt = min(final, tilt + rate * config.control_dt)
        pose = np.zeros((1, 6))
        pose[0, 3] = tilt
        a = actions.action_from_pose(pose, config)
        env.step(a)
    return 1.0 - env.fill_left()[0]


def test_an_abrupt_tilt_surges_liquid_over_the_lip():
    cfg = dataclasses.replace(CFG, randomise=False, pose_filter_s=0.0)
    # held at 1.1 rad the quasi-static surface stays below the lip of a full glass
    calm = _tilt_then_stop(0.3, dataclasses.replace(cfg, slosh=False))
    assert calm == 0.0
    slow = _tilt_then_stop(0.3, cfg)
    fast = _tilt_then_stop(2.5, cfg)
    assert slow < 0.01, "a slow tilt to below the flow threshold spills next to nothing"
    assert fast > slow + 0.01, "the abrupt tilt and stop slosh liquid over the lip"


def test_the_outflow_does_not_drive_the_slosh():
    """A slow, steady pour of water (the lightest damping): the surface stays near level. The
    slosh is driven by the glass's motion; when it read the hinge sliding down the glass as
    the level dropped, each surge drove a larger one and the slope grew past 1."""
    cfg = TaskConfig(randomise=False, viscosity=1e-6, discharge_coefficient=0.6)
    env = BatchEnv(1, seed=0, config=cfg, autoreset=False)
    tilt, slope, poured = 0.0, [], []
    for _ in range(cfg.episode_steps):
        tilt = min(tilt + 0.5 * cfg.control_dt, 1.0) if tilt < 1.0 else tilt + 0.05 * cfg.control_dt
        pose = np.zeros((1, 6))
        pose[0, 3] = tilt
        env.step(actions.action_from_pose(pose, cfg))
        slope.append(np.abs(env.pourer.state.slope[0]).max())
        poured.append(1 - env.fill_left()[0])
    slope, poured = np.array(slope), np.array(poured)
    assert poured[-1] > 0.2, "it poured"
    assert slope[poured > 0.01].max() < 0.15
    # tilting 0.05 rad/s meters the liquid: no step of the pour empties 10 % of the glass
    assert np.diff(poured).max() < 0.1


def test_episodes_draw_their_liquid_and_container_from_their_own_seed():
    env = BatchEnv(6, seed=11, config=CFG, autoreset=False)
    p = [env.episode_params(i) for i in range(6)]
    mass = np.array([q["liquid_mass"] for q in p])
    assert np.all(np.abs(mass / CFG.liquid_mass - 1) <= CFG.liquid_mass_spread)
    assert mass.std() > 0.003, "episodes differ"
    cd = np.array([q["discharge_coefficient"] for q in p])
    assert np.all((cd >= 0.10) & (cd <= 0.22))
    nu = np.array([q["viscosity"] for q in p])
    assert np.all((nu >= 5e-5) & (nu <= 2e-4))
    shift = np.array([q["container_centre"] for q in p]) - env.geometry.container_centre
    assert np.abs(shift[:, :2]).max() <= 0.02 and np.abs(shift[:, :2]).max() > 0.005
    assert np.allclose(shift[:, 2], 0)
    # the scale weighs this episode's particles
    assert env.sim.body_mass[0, env.layout.particle_bodies[0]] == pytest.approx(
        mass[0] / CFG.n_particles
    )
    # the container body moved with it
    b = env._container_body
    assert np.allclose(env.sim.body_pos[:, b, :2] - env.model.body_pos[b, :2], shift[:, :2])
    # switched off: every episode nominal
    off = BatchEnv(3, seed=11, config=dataclasses.replace(CFG, randomise=False), autoreset=False)
    assert {off.episode_params(i)["liquid_mass"] for i in range(3)} == {CFG.liquid_mass}


def test_a_simulation_depends_only_on_its_own_seed():
    seeds = np.array([5, 9, 13])
    a = BatchEnv(3, seed=seeds, config=CFG, autoreset=False)
    b = BatchEnv(1, seed=np.array([9]), config=CFG, autoreset=False)
    assert a.episode_params(1) == b.episode_params(0)
    np.testing.assert_array_equal(a.sim.qpos[1], b.sim.qpos[0])
    # the next episode draws anew, from the same seed and its episode count
    first = a.episode_params(1)
    a.reset_sims(np.array([1]))
    b.reset_sims(np.array([0]))
    assert a.episode_params(1) == b.episode_params(0) != first
    with pytest.raises(ValueError, match="one per simulation"):
        BatchEnv(2, seed=np.array([1, 2, 3]), config=CFG)


def test_the_observation_carries_no_privileged_state():
    names = [n for n, _ in observation.obs_layout(CFG)]
    assert "fill_left" not in names
    assert {"joint_torque", "scale", "time"} <= set(names)
    # two episodes that differ only in the drawn liquid and container observe the same at t=0
    cfg = dataclasses.replace(CFG, init_joint_noise=0.0)
    env = BatchEnv(2, seed=np.array([1, 2]), config=cfg, autoreset=False)
    p0, p1 = env.episode_params(0), env.episode_params(1)
    assert p0["liquid_mass"] != p1["liquid_mass"]
    assert p0["container_centre"] != p1["container_centre"]
    obs0 = env.reset(np.array([1, 2]))
    np.testing.assert_array_equal(obs0[0], obs0[1])
    # after a step the joint torques tell a heavier glass from a lighter one, as a Panda's
    # payload estimate does
    obs, _, _, _ = env.step(np.tile(_hold(cfg), (2, 1)))
    at = 0
    for name, size in observation.obs_layout(cfg):
        if name == "joint_torque":
            torque = obs[:, at : at + size]
        at += size
    assert np.abs(torque[0] - torque[1]).max() > 1e-3


def _hold(cfg):
    return np.zeros(6)  # an action of 0 is the home pose


def test_the_critic_state_tells_the_episodes_apart_and_follows_the_pour():
    """What an asymmetric critic may see (``BatchEnv.critic_state``): the episodes the policy
    cannot tell apart at t = 0 differ in it, and it follows the liquid through a pour and an
    automatic reset."""
    from evorew.pour.batch import CRITIC_STATE

    cfg = dataclasses.replace(CFG, init_joint_noise=0.0, episode_seconds=2.0)
    env = BatchEnv(2, seed=np.array([1, 2]), config=cfg)
    col = {n: i for i, n in enumerate(CRITIC_STATE)}
    c0 = env.critic_state()
    assert c0.shape == (2, env.critic_dim) == (2, len(CRITIC_STATE)) and c0.dtype == np.float32
    np.testing.assert_allclose(c0[:, col["fill_left"]], 1.0)
    np.testing.assert_array_equal(c0[:, col["credit"]], 0.0)
    p = [env.episode_params(i) for i in range(2)]
    np.testing.assert_allclose(
        c0[:, col["discharge"]], [q["discharge_coefficient"] for q in p], rtol=1e-6
    )
    np.testing.assert_allclose(
        c0[:, col["liquid_over_target"]], [q["liquid_mass"] / cfg.target_mass for q in p], 1e-5
    )
    assert np.abs(c0[0] - c0[1]).max() > 0.05
    tilt, rows = 0.0, []
    for _ in range(cfg.episode_steps):
        tilt = min(tilt + 1.5 * cfg.control_dt, 2.0)
        pose = np.zeros((2, 6))
        pose[:, 3] = tilt
        env.step(actions.action_from_pose(pose, cfg))
        rows.append(env.critic_state()[0])
    rows = np.array(rows)
    np.testing.assert_allclose(rows[:-1, col["fill_left"]].min(), rows[-2, col["fill_left"]])
    assert rows[-2, col["fill_left"]] < 0.5 and rows[-2, col["released"]] > 0.5, "it poured"
    assert rows[:-1, col["outflow"]].max() > 0
    # the last step ended the episode: the critic state is the new episode's
    assert rows[-1, col["fill_left"]] == 1.0 and rows[-1, col["credit"]] == 0.0


def test_joint_targets_respect_the_panda_velocity_and_acceleration_limits():
    n, dt = 4, CFG.control_dt
    q = np.tile(robot.Q_HOME, (n, 1))
    qd = np.zeros((n, 7))
    wanted = q + np.array([1.0, -1.0, 0.5, -0.5, 1.0, 1.0, -2.0])
    prev = qd.copy()
    for _ in range(200):
        q, qd = actions.limit_joints(q, qd, wanted, dt)
        assert np.all(np.abs(qd) <= robot.QD_MAX + 1e-9)
        assert np.all(np.abs(qd - prev) <= robot.QDD_MAX * dt + 1e-9)
        prev = qd.copy()
    np.testing.assert_allclose(q, np.clip(wanted, robot.Q_MIN, robot.Q_MAX), atol=1e-6)
    assert np.abs(qd).max() < 1e-6, "it arrives and stops"


def test_the_task_adds_no_rate_cap_below_two_rad_per_s():
    assert CFG.pose_turn_rate >= 2.0 and CFG.pose_untilt_rate >= 2.0


def test_effort_counts_the_arm_holding_its_own_weight():
    cfg = dataclasses.replace(CFG, randomise=False, init_joint_noise=0.0)
    env = BatchEnv(1, seed=0, config=cfg, autoreset=False)
    _, terms, _, _ = env.step(_hold(cfg)[None])
    assert terms[0, 2] > 0.005, "holding the arm still costs effort"
    servo = BatchEnv(1, seed=0, config=dataclasses.replace(cfg, effort_gravity=False))
    _, t2, _, _ = servo.step(_hold(cfg)[None])
    assert t2[0, 2] < 0.1 * terms[0, 2], "the servos alone hold a compensated arm for almost free"
