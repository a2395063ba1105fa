"""End-to-end population training on the point-mass toy env."""

import numpy as np
import pandas as pd
import pytest

from evorew.ppo import Checkpoint, PPOConfig, train_population
from evorew.ppo.acting import env_seeds
from tests.ppo.ppo_toy_env import PointMassEnv

TINY = PPOConfig(
    envs_per_member=4,
    rollout_steps=20,
    minibatches=2,
    epochs=2,
    total_env_steps=160,
    actor_hidden=(16,),
    critic_hidden=(16,),
)
LEARN = PPOConfig(
    envs_per_member=16,
    rollout_steps=40,
    total_env_steps=16 * 40 * 30,
    lr=3e-3,
    lr_schedule="constant",
)
TIMING = ["steps_per_s", "wall_s", "rollout_s", "physics_s", "learn_s"]


def make_env(n, seed):
    return PointMassEnv(n, seed)


def evaluate(ckpt: Checkpoint, n: int = 64) -> tuple[float, float]:
    """Deterministic policy on fresh episodes: (mean final distance, mean effort)."""
    env = PointMassEnv(n, 123)
    obs, policy, effort = env.reset(123), ckpt.policy(), []
    for _ in range(env.episode_steps):
        a = policy(obs)
        effort.append(np.mean(a**2))
        obs, _, _, info = env.step(a)
    return float(info["final_distance"].mean()), float(np.mean(effort))


@pytest.mark.slow
def test_same_seeds_same_result_and_callback_rows():
    w = np.array([[1.0, 4.0, 0.0], [1.0, 4.0, 0.5]])
    seen = []
    a = train_population(make_env, w, [0, 1], TINY, callback=seen.append, progress=False)
    b = train_population(make_env, w, [0, 1], TINY, progress=False)
    c = train_population(make_env, w, [0, 2], TINY, progress=False)
    assert len(seen) == TINY.num_updates == 2 and [r["member"] for r in seen[0]] == [0, 1]
    ma, mb = a.metrics.drop(columns=TIMING), b.metrics.drop(columns=TIMING)
    assert ma.equals(mb)
    assert a.checkpoints == b.checkpoints
    assert a.checkpoints[1] != c.checkpoints[1]
    expected = {
        "member",
        "update",
        "env_steps",
        "return",
        "accuracy",
        "time_discount",
        "effort",
        "poured_fraction",
        "spilled_fraction",
        "steps_per_s",
        "wall_s",
        "policy_loss",
        "value_loss",
        "entropy",
        "approx_kl",
    }
    assert expected <= set(a.metrics.columns)
    assert list(a.metrics["env_steps"][a.metrics.member == 0]) == [80, 160]
    done = a.metrics.dropna(subset=["return"])
    np.testing.assert_allclose(done["return"], done["accuracy"] + done["effort"], rtol=1e-5)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match=r"\[P, 3\]"):
        train_population(make_env, np.ones((3, 3)), [0, 1], TINY, progress=False)
    with pytest.raises(ValueError, match="P \\* E"):
        train_population(
            lambda n, s: PointMassEnv(n + 1, 0), np.ones((1, 3)), [0], TINY, progress=False
        )


@pytest.fixture(scope="module")
def trained():
    w = np.array([[1.0, 100.0, 0.0], [1.0, 100.0, 1.0]])
    return train_population(make_env, w, [0, 1], LEARN, progress=False)


@pytest.mark.slow
def test_training_improves_and_weights_shape_behaviour(trained):
    m = trained.metrics
    for member in (0, 1):
        acc = m[m.member == member]["accuracy"].to_numpy()
        assert acc[-5:].mean() > acc[:2].mean() + 0.4  # the point mass learns to reach
    dist0, effort0 = evaluate(trained.checkpoints[0])
    dist1, effort1 = evaluate(trained.checkpoints[1])
    assert dist0 < 0.15  # random start-to-goal distance is ~0.52
    assert effort1 < 0.5 * effort0  # the effort-penalised member moves more gently


@pytest.mark.slow
def test_inheritance_starts_from_the_parent(trained, tmp_path):
    parent = Checkpoint.load(trained.checkpoints[0].save(tmp_path / "parent.npz"))
    w = np.array([[1.0, 100.0, 0.0], [1.0, 100.0, 0.0]])
    child = train_population(
        make_env,
        w,
        [5, 6],
        TINY.replace(actor_hidden=LEARN.actor_hidden, critic_hidden=LEARN.critic_hidden, lr=1e-6),
        init=[parent, None],
        progress=False,
    )
    first = child.metrics[child.metrics["update"] == 0].set_index("member")["accuracy"]
    assert first[0] > first[1] + 0.4
    assert child.checkpoints[0].meta["inherited"] and not child.checkpoints[1].meta["inherited"]
    with pytest.raises(ValueError, match="architecture"):
        train_population(make_env, w[:1], [0], TINY, init=[parent], progress=False)


class NaNEnv(PointMassEnv):
    """Env 0 returns NaN terms and reports divergence every 7th step."""

    def step(self, action):
        obs, terms, done, info = super().step(action)
        if self.t[0] % 7 == 0:
            terms[0] = np.nan
            info["diverged"][0] = True
        return obs, terms, done, info


def test_nonfinite_env_output_is_counted_and_does_not_poison_learning():
    w = np.array([[1.0, 4.0, 0.0], [1.0, 4.0, 0.5]])
    res = train_population(lambda n, s: NaNEnv(n, s), w, [0, 1], TINY, progress=False)
    m = res.metrics
    assert list(m["nonfinite"]) == list(m["diverged"]) and m["nonfinite"].sum() > 0
    assert set(m.loc[m["nonfinite"] > 0, "member"]) == {0}
    assert np.isfinite(m[["loss", "value_loss", "reward_mean"]].to_numpy()).all()
    obs = np.zeros((3, PointMassEnv.obs_dim), np.float32)
    assert np.isfinite(res.checkpoints[0].policy()(obs)).all()


class TurncoatEnv(PointMassEnv):
    """Pays for reaching the target for its first ``flip`` steps, then (less) for leaving it up
    to a distance of 0.5: a policy that learns the task and is then taught to lose it, for lower
    returns than it had (PPO's late drift, made sure)."""

    flip = 15 * LEARN.rollout_steps

    def reset(self, seed):
        self.calls = 0
        return super().reset(seed)

    def step(self, action):
        obs, terms, done, info = super().step(action)
        self.calls += 1
        if self.calls > self.flip:
            terms[:, 0] *= np.where(info["final_distance"] < 0.5, -0.3, 0.0)
        return obs, terms, done, info


@pytest.mark.slow
def test_keep_best_hands_back_the_policy_from_before_a_drift():
    w = np.array([[1.0, 100.0, 0.0]])
    best = train_population(lambda n, s: TurncoatEnv(n, s), w, [0], LEARN, progress=False)
    last = train_population(
        lambda n, s: TurncoatEnv(n, s), w, [0], LEARN.replace(keep="last"), progress=False
    )
    ret = best.metrics["return"].to_numpy()
    meta = best.checkpoints[0].meta
    assert 0 < meta["kept_update"] <= 15 and meta["kept_return"] > ret[-5:].mean() + 0.1
    assert last.checkpoints[0].meta["kept_update"] == -1
    dist_best, _ = evaluate(best.checkpoints[0])
    dist_last, _ = evaluate(last.checkpoints[0])
    assert dist_best < 0.2 < dist_last  # the kept policy still reaches the target
    assert best.metrics.drop(columns=TIMING).equals(last.metrics.drop(columns=TIMING))


def test_keep_is_validated():
    with pytest.raises(ValueError, match="keep"):
        PPOConfig(keep="first")
    with pytest.raises(ValueError, match="keep_window"):
        PPOConfig(keep_window=0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "noise",
    [{}, {"noise_correlation": 0.875, "final_log_std": -1.0, "keep": "last"}],
    ids=["white", "correlated-annealed"],
)
def test_a_member_trains_the_same_alone_and_in_any_population(tmp_path, noise):
    """Its seed, weights and init fix a member: alone, or third of four beside other weights,
    seeds and an inherited neighbour, it ends with the same checkpoint, bit for bit, and the
    same metrics (timing aside), with white or correlated, annealed exploration noise."""
    cfg = TINY.replace(total_env_steps=3 * TINY.batch_size, **noise)
    w = [1.0, 4.0, 0.5]
    alone = train_population(make_env, np.array([w]), [3], cfg, progress=False)
    parent = Checkpoint.load(alone.checkpoints[0].save(tmp_path / "parent.npz"))
    others = np.array([[1.0, 1.0, 0.0], [1.0, 9.0, 1.0], w, [1.0, 4.0, 0.2]])
    chunk = train_population(
        make_env, others, [7, 8, 3, 9], cfg, init=[parent, None, None, None], progress=False
    )
    assert chunk.checkpoints[2] == alone.checkpoints[0]
    mine = chunk.metrics[chunk.metrics["member"] == 2].drop(columns=["member", *TIMING])
    ref = alone.metrics.drop(columns=["member", *TIMING])
    pd.testing.assert_frame_equal(mine.reset_index(drop=True), ref)
    assert chunk.checkpoints[3] != chunk.checkpoints[2]  # the neighbours trained their own


def test_env_seeds_depend_on_the_member_seed_and_env_index_only():
    a, b = env_seeds([3], 4), env_seeds([7, 3, 8], 4)
    np.testing.assert_array_equal(b[4:8], a)
    assert len(set(env_seeds([0, 1, 2], 8))) == 24
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        PointMassEnv(3, np.array([1, 2]))


def test_the_adaptive_rate_follows_the_kl_and_survives_a_checkpoint(tmp_path):
    """``lr_schedule = "adaptive"`` (rsl_rl's): the rate falls by 1.5 per minibatch while the
    KL exceeds twice the aim, rises while it is below half, stays within its bounds, is logged
    per member, and a checkpoint keeps it."""
    import jax.numpy as jnp

    from evorew.ppo.config import ADAPTIVE_LR_RANGE
    from evorew.ppo.learner import adapt_lr, make_optimizer

    cfg = TINY.replace(lr_schedule="adaptive", lr=1e-3, desired_kl=0.01)
    state = make_optimizer(cfg).init({"w": jnp.zeros(3)})

    def lr(s):
        return float(s[1].hyperparams["learning_rate"])

    assert lr(adapt_lr(cfg, state, jnp.float32(0.05))) == pytest.approx(1e-3 / 1.5)
    assert lr(adapt_lr(cfg, state, jnp.float32(0.001))) == pytest.approx(1.5e-3)
    assert lr(adapt_lr(cfg, state, jnp.float32(0.01))) == pytest.approx(1e-3)
    s = state
    for _ in range(100):
        s = adapt_lr(cfg, s, jnp.float32(1.0))
    assert lr(s) == pytest.approx(ADAPTIVE_LR_RANGE[0])
    for _ in range(100):
        s = adapt_lr(cfg, s, jnp.float32(0.0))
    assert lr(s) == pytest.approx(ADAPTIVE_LR_RANGE[1])
    # in training: the rate moves per member and lands in the metrics and the checkpoint
    w = np.array([[10.0, 10.0, 0.0], [10.0, 10.0, 1.0]], np.float32)
    res = train_population(make_env, w, [0, 1], cfg.replace(total_env_steps=480), progress=False)
    rates = res.metrics.pivot(index="update", columns="member", values="lr")
    r = rates.to_numpy()  # the rate after each update: 1e-3 x 1.5^k, or a bound
    k = np.log(r / 1e-3) / np.log(1.5)
    bound = np.isclose(r, ADAPTIVE_LR_RANGE[0]) | np.isclose(r, ADAPTIVE_LR_RANGE[1])
    assert (np.isclose(k, np.round(k), atol=1e-4) | bound).all()
    assert (r >= ADAPTIVE_LR_RANGE[0] * 0.999).all() and (r <= ADAPTIVE_LR_RANGE[1] * 1.001).all()
    assert not np.isclose(r, 1e-3).all()
    path = res.checkpoints[0].save(tmp_path / "adaptive.npz")
    back = Checkpoint.load(path)
    assert lr(back.opt_state) == lr(res.checkpoints[0].opt_state)
    with pytest.raises(ValueError, match="desired_kl"):
        cfg.replace(desired_kl=0.0)


def test_the_anneal_rate_holds_until_the_noise_anneal_and_then_falls_to_zero():
    """``lr_schedule = "anneal"``: the rate is ``lr`` for the first ``anneal_start`` of the
    run's optimiser steps, then falls linearly to 0 at the last one; training logs it."""
    from evorew.ppo.learner import lr_schedule

    cfg = TINY.replace(
        lr_schedule="anneal", lr=1e-3, anneal_start=0.5, keep="last", total_env_steps=800
    )
    steps = cfg.num_updates * cfg.epochs * cfg.minibatches  # 10 updates x 4 = 40
    f = lr_schedule(cfg)
    assert [float(f(s)) for s in (0, 19, 20)] == pytest.approx([1e-3] * 3)
    assert float(f(30)) == pytest.approx(5e-4) and float(f(steps)) == 0.0
    w = np.array([[10.0, 10.0, 0.0]], np.float32)
    res = train_population(make_env, w, [0], cfg, progress=False)
    logged = res.metrics.sort_values("update")["lr"].to_numpy()
    s = np.arange(cfg.num_updates) * cfg.epochs * cfg.minibatches
    np.testing.assert_allclose(logged, 1e-3 * np.minimum(1.0, (steps - s) / 20), rtol=1e-5)
    assert logged[-1] < logged[5] == pytest.approx(1e-3)
