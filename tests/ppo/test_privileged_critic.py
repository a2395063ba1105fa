"""The asymmetric critic (``PPOConfig.privileged_critic``): the critic sees the env's critic-only
state, the policy never does, and the checkpoint carries it through save, load and inheritance."""

import jax
import numpy as np
import pytest

from evorew.ppo import Checkpoint, PPOConfig, train_population
from evorew.ppo.checkpoint import CheckpointError
from evorew.ppo.learner import init_member
from evorew.ppo.normalize import stats_update
from tests.ppo.ppo_toy_env import PointMassEnv

CFG = PPOConfig(
    envs_per_member=16,
    rollout_steps=20,
    minibatches=2,
    epochs=4,
    total_env_steps=16 * 20 * 12,
    actor_hidden=(16,),
    critic_hidden=(32, 32),
    lr=3e-3,
    lr_schedule="constant",
)


class HiddenBonusEnv(PointMassEnv):
    """The point mass, plus a coin drawn per episode that pays +-1 on its last step whatever the
    policy does. The observation does not show the coin; the critic-only state does."""

    critic_dim = 1

    def _new(self, idx):
        super()._new(idx)
        if not hasattr(self, "coin"):
            self.coin = np.zeros(self.num_envs)
        for i in idx:
            self.coin[i] = self._rngs[i].choice([-1.0, 1.0])

    def step(self, action):
        coin = self.coin.copy()
        obs, terms, done, info = super().step(action)
        terms[:, 0] += np.where(done, coin, 0.0).astype(np.float32)
        return obs, terms, done, info

    def critic_state(self):
        return self.coin[:, None].copy()


def make_env(n, seed):
    return HiddenBonusEnv(n, seed)


@pytest.fixture(scope="module")
def runs():
    w = np.array([[1.0, 100.0, 0.0]])
    return {
        flag: train_population(
            make_env, w, [0], CFG.replace(privileged_critic=flag), progress=False
        )
        for flag in (False, True)
    }


@pytest.mark.slow
def test_the_critic_predicts_what_only_it_sees(runs):
    """The coin decides half the return's variance: the symmetric critic cannot explain it,
    the privileged one does."""
    ev = {f: r.metrics["explained_variance"].iloc[-4:].mean() for f, r in runs.items()}
    assert ev[True] > ev[False] + 0.3, ev


@pytest.mark.slow
def test_the_policy_acts_on_the_observation_alone(runs, tmp_path):
    ck = runs[True].checkpoints[0]
    assert ck.critic_dim == 1 and ck.obs_dim == HiddenBonusEnv.obs_dim
    assert ck.params["actor"]["mlp"][0]["w"].shape[0] == ck.obs_dim
    assert ck.params["critic"]["mlp"][0]["w"].shape[0] == ck.obs_dim + 1
    # the critic state's normaliser saw the coins: mean ~0, variance ~1
    assert ck.critic_stats.count > 0 and abs(float(ck.critic_stats.mean[0])) < 0.2
    assert 0.8 < float(ck.critic_stats.var[0]) < 1.2
    back = Checkpoint.load(ck.save(tmp_path / "asym.npz"))
    assert back == ck and back.critic_dim == 1
    obs = np.random.default_rng(0).normal(size=(5, ck.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(back.policy()(obs), ck.policy()(obs))
    # inheritance carries the critic's normaliser on; a symmetric config cannot take it
    w = np.array([[1.0, 100.0, 0.0]])
    small = CFG.replace(privileged_critic=True, total_env_steps=CFG.batch_size)
    child = train_population(make_env, w, [1], small, init=[back], progress=False)
    assert child.checkpoints[0].critic_stats.count > back.critic_stats.count
    with pytest.raises(ValueError, match="architecture"):
        train_population(make_env, w, [1], CFG.replace(total_env_steps=320), init=[back])


class NaNCriticEnv(HiddenBonusEnv):
    """A critic state that goes NaN in simulation 0 every 7th step (a diverged sensor)."""

    def critic_state(self):
        self.reads = getattr(self, "reads", 0) + 1
        x = super().critic_state()
        if self.reads % 7 == 0:
            x[0] = np.nan
        return x


def test_a_non_finite_critic_state_is_counted_and_kept_out_of_the_learner():
    """Like a NaN observation, a NaN critic state is zeroed and counted in ``nonfinite``; it
    must neither pass silently nor poison the critic."""
    w = np.array([[1.0, 100.0, 0.0]])
    cfg = CFG.replace(privileged_critic=True, total_env_steps=CFG.batch_size * 2)
    r = train_population(lambda n, s: NaNCriticEnv(n, s), w, [0], cfg, progress=False)
    # each update reads the state once per rollout step, then once more for the bootstrap
    # (that read is the next rollout's first step, counted there)
    t = CFG.rollout_steps
    counted = [k for k in range(1, 2 * (t + 1) + 1) if k % 7 == 0 and k % (t + 1)]
    assert r.metrics["nonfinite"].sum() == len(counted) > 0
    ck = r.checkpoints[0]
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(ck.params))
    assert np.isfinite(ck.critic_stats.mean).all() and np.isfinite(ck.critic_stats.var).all()


def test_an_env_without_a_critic_state_is_refused():
    w = np.array([[1.0, 4.0, 0.0]])
    cfg = CFG.replace(privileged_critic=True, total_env_steps=320)
    with pytest.raises(ValueError, match="privileged_critic"):
        train_population(lambda n, s: PointMassEnv(n, s), w, [0], cfg, progress=False)


def test_a_symmetric_checkpoint_has_no_critic_state(tmp_path):
    cfg = CFG.replace(privileged_critic=True)
    state = init_member(jax.random.PRNGKey(0), 5, 2, cfg, critic_dim=3)
    state = state._replace(
        critic_stats=stats_update(
            state.critic_stats, jax.random.normal(jax.random.PRNGKey(1), (9, 3))
        )
    )
    ck = Checkpoint.from_member(state, cfg, np.ones(3), 5, 2)
    assert ck.critic_dim == 3
    back = Checkpoint.load(ck.save(tmp_path / "c.npz"))
    assert back == ck
    np.testing.assert_array_equal(back.critic_stats.var, ck.critic_stats.var)
    sym = Checkpoint.from_member(
        init_member(jax.random.PRNGKey(0), 5, 2, CFG), CFG, np.ones(3), 5, 2
    )
    assert sym.critic_dim == 0 and Checkpoint.load(sym.save(tmp_path / "s.npz")).critic_dim == 0


def test_a_header_whose_critic_does_not_fit_its_config_is_rejected(tmp_path):
    from evorew.io import load_npz, save_npz

    sym = Checkpoint.from_member(
        init_member(jax.random.PRNGKey(0), 5, 2, CFG), CFG, np.ones(3), 5, 2
    )
    header, arrays = load_npz(sym.save(tmp_path / "s.npz"), CheckpointError, "checkpoint", "")
    header["critic_dim"] = 4  # a symmetric config cannot have a critic state
    save_npz(tmp_path / "bad.npz", header, arrays)
    with pytest.raises(CheckpointError, match="critic_dim"):
        Checkpoint.load(tmp_path / "bad.npz")


def test_the_atlas_refuses_a_privileged_critic():
    from evorew.atlas.config import load_atlas_config
    from evorew.config import ConfigError

    with pytest.raises(ConfigError, match="privileged_critic"):
        load_atlas_config(None, ["ppo.privileged_critic=true"])
