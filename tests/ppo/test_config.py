"""PPOConfig validation and serialisation."""

import pytest

from evorew.ppo.config import PPOConfig


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"envs_per_member": 0}, "envs_per_member"),
        ({"rollout_steps": 2.5}, "rollout_steps"),
        ({"gamma": 1.5}, "gamma"),
        ({"gae_lambda": -0.1}, "gae_lambda"),
        ({"lr": 0.0}, "lr"),
        ({"ent_coef": -1.0}, "ent_coef"),
        ({"activation": "sigmoid"}, "activation"),
        ({"lr_schedule": "cosine"}, "lr_schedule"),
        ({"actor_hidden": (64, 0)}, "actor_hidden"),
        ({"scale_rewards": 1}, "scale_rewards"),
        ({"envs_per_member": 3, "rollout_steps": 3, "minibatches": 4}, "divisible"),
        ({"total_env_steps": 10}, "total_env_steps"),
    ],
)
def test_invalid_config_is_rejected_naming_the_field(changes, match):
    with pytest.raises(ValueError, match=match):
        PPOConfig(**changes)


def test_derived_sizes_and_dict_round_trip():
    cfg = PPOConfig(
        envs_per_member=8,
        rollout_steps=32,
        minibatches=4,
        total_env_steps=1000,
        actor_hidden=[32, 32],
    )
    assert cfg.actor_hidden == (32, 32)
    assert (cfg.batch_size, cfg.minibatch_size, cfg.num_updates) == (256, 64, 3)
    assert PPOConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown"):
        PPOConfig.from_dict({"learning_rate": 1.0})


def test_scaled_budget_keeps_at_least_one_update():
    cfg = PPOConfig(total_env_steps=10_000)
    assert cfg.scaled(1.0) is cfg
    quarter = cfg.scaled(0.25)
    assert quarter.total_env_steps == 2_500 and quarter.rollout_steps == cfg.rollout_steps
    tiny = cfg.scaled(1e-6)
    assert tiny.total_env_steps == cfg.batch_size and tiny.num_updates == 1
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match="fraction"):
            cfg.scaled(bad)
