"""The stream liquid: free-surface maths, weir outflow, release and ghost placement."""

import dataclasses

import numpy as np
import pytest

from evorew.pour import liquid
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.pour.episode import GLASS
from evorew.pour.kinematics import rot_x

MODEL = liquid.LiquidModel.from_config(TaskConfig())


def up_at(tilt):
    """Glass-frame up vectors [N, 3] of a glass tipped by ``tilt`` [N] about its x axis."""
    return np.einsum("nji,j->ni", rot_x(np.atleast_1d(tilt)), [0.0, 0.0, 1.0])


def test_volume_below_a_plane_matches_monte_carlo():
    rng = np.random.default_rng(0)
    up = rng.normal(size=(6, 3))
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    level = rng.uniform(-0.03, 0.03, 6)
    pts = (rng.uniform(size=(400_000, 3)) - 0.5) * MODEL.extents
    mc = np.array([(pts @ u <= c).mean() for u, c in zip(up, level)]) * MODEL.extents.prod()
    np.testing.assert_allclose(MODEL.volume_below(up, level), mc, atol=2e-6)


def test_level_inverts_the_volume_and_is_exact_upright():
    rng = np.random.default_rng(1)
    up = rng.normal(size=(500, 3))
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    vol = rng.uniform(0, MODEL.extents.prod(), 500)
    np.testing.assert_allclose(MODEL.volume_below(up, MODEL.level(up, vol)), vol, rtol=1e-6)
    upright = MODEL.level(up_at(0.0), np.array([MODEL.volume0]))
    area = MODEL.extents[0] * MODEL.extents[1]
    assert upright[0] == pytest.approx(-MODEL.half_height + MODEL.volume0 / area, abs=1e-9)


def test_outflow_starts_past_a_tilt_and_grows_with_it():
    tilts = np.linspace(0.0, 2.0, 41)
    rate, head = MODEL.outflow(up_at(tilts), np.full(41, 9.81), np.full(41, MODEL.volume0))
    assert rate[0] == 0.0 and head[0].max() == 0.0, "an upright glass does not pour"
    flowing = rate > 0
    start = tilts[np.argmax(flowing)]
    assert 0.9 < start < 1.3, "a half-full glass starts to pour past ~60 degrees"
    assert np.all(np.diff(rate[flowing]) > 0), "the rate grows with the tilt"


def test_the_outflow_is_the_weir_formula_integrated_over_the_rim():
    # tipped about its x axis, the glass's low edge is level (head h0 all along it) and the two
    # side edges dip below the surface over h0 / k (k: the rim's slope there), so
    # Q = (2/3) Cd sqrt(2 g) [2a h0^1.5 + 2 h0^2.5 / (2.5 k)]
    up = up_at(1.4)
    vol = np.array([MODEL.volume0])
    level = MODEL.level(up, vol)
    rim, _ = MODEL.rim()
    h0 = float((level - up @ rim.T).max())
    k = abs(up[0, 1])
    assert 0 < h0 / k < 2 * MODEL.half
    want = (
        (2 / 3)
        * MODEL.discharge
        * np.sqrt(2 * 9.81)
        * (2 * MODEL.half * h0**1.5 + 2 * h0**2.5 / (2.5 * k))
    )
    rate, _ = MODEL.outflow(up, np.array([9.81]), vol)
    assert rate[0] == pytest.approx(want, rel=0.03)


def test_a_held_tilt_pours_until_the_surface_reaches_the_lip():
    pourer = liquid.Pourer(MODEL, 1, 0.02)
    pourer.reset(np.array([0]), np.zeros((1, 3)))
    mat = rot_x(np.array([1.4]))
    for _ in range(1500):  # 30 s
        pourer.step(np.zeros((1, 3)), mat, np.zeros((1, MODEL.n_particles, 3)))
    assert 0 < pourer.state.volume[0] < MODEL.volume0
    assert pourer.state.rate[0] < 1e-7, "the flow dies out at a held tilt"
    up = up_at(1.4)
    level = MODEL.level(up, pourer.state.volume)
    rim, _ = MODEL.rim()
    assert (level - up @ rim.T).max() == pytest.approx(0.0, abs=2e-3)


def test_ghosts_sit_inside_the_glass_lowest_first():
    model = liquid.LiquidModel.from_config(TaskConfig(n_particles=24))
    pourer = liquid.Pourer(model, 2, 0.02)
    pourer.reset(np.arange(2), np.zeros((2, 3)))
    mat = np.stack([np.eye(3), rot_x(1.0)])
    pos = pourer.ghost_positions(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]), mat)
    local = np.einsum("nji,npj->npi", mat, pos - np.array([[0.0, 0, 0], [1, 2, 3]])[:, None])
    r = model.radius
    assert (np.abs(local[..., :2]) <= model.half - r + 1e-9).all()
    assert (np.abs(local[..., 2]) <= model.half_height - r + 1e-9).all()
    # upright, the spheres fill the glass from the bottom
    assert local[0, :, 2].max() < 0.0
    assert len({tuple(p) for p in np.round(pos[0], 6)}) == model.n_particles


def test_every_released_sphere_is_accounted_for():
    cfg = TaskConfig(init_tilt=1.5, episode_seconds=3.0)
    env = BatchEnv(2, seed=0, config=cfg, autoreset=False)
    act = np.zeros((2, env.act_dim))
    act[:, 3] = 0.5  # hold a tilt of ~1.85 rad
    for _ in range(cfg.episode_steps):
        env.step(act)
        s = env.pourer.state
        poured = (s.volume0 - s.volume) / s.particle_volume
        # released spheres follow the outflow (a backlog of at most a step's worth waits)
        assert np.all(s.active.sum(-1) <= np.floor(poured + 0.5) + 1e-9)
        assert np.all(s.active.sum(-1) >= np.floor(poured + 0.5) - liquid.MAX_SPAWN)
        # the outcome classes see the ghosts in the glass
        assert np.all(env.last.counts[:, GLASS] >= (~s.active).sum(-1))
    assert s.active.sum() > 10, "the tipped glass must pour in this test"


def test_tipping_back_stops_the_stream():
    cfg = dataclasses.replace(TaskConfig(), episode_seconds=4.0)
    env = BatchEnv(1, seed=0, config=cfg, autoreset=False)
    act = np.zeros((1, env.act_dim))
    released = []
    for k in range(cfg.episode_steps):
        act[0, 3] = 0.3 if k < 75 else -1.0  # tip to ~1.55 rad for 1.5 s, then back upright
        env.step(act)
        released.append(int(env.pourer.state.active.sum()))
    back = 75 + int(round(0.3 / env.control_dt))  # 0.3 s after the tip-back starts
    assert released[75] > 0, "the tip must pour in this test"
    assert released[-1] == released[back], "the flow stops within 0.3 s of tipping back"


def test_liquid_that_does_not_fit_the_glass_is_refused():
    with pytest.raises(ValueError, match="must fit in the glass"):
        liquid.LiquidModel.from_config(TaskConfig(liquid_mass=0.5))
