"""Config loading: files, overrides, errors naming the key, exact round trip."""

from __future__ import annotations

import dataclasses

import pytest

from evorew.config import ConfigError, from_dict, load_config, parse_value, to_dict
from evorew.reward import RewardWeights
from evorew.search.config import SearchConfig, saved_defaults


def test_toml_file_and_overrides_reach_nested_sections(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(
        "sigma_t = 2.0\nseeds = [4, 5]\n[budget]\nmax_trainings = 7\n"
        "[ppo]\nlr = 0.001\nactor_hidden = [32, 32]\n[task]\ncontainer_offset = [0.1, 0.2]\n"
    )
    cfg = load_config(
        SearchConfig,
        f,
        ["budget.max_trainings=9", "executor=ray", "baseline.w_t=3", "fake.fail=['a', 'b']"],
    )
    assert cfg.sigma_t == 2.0 and cfg.seeds == (4, 5)
    assert cfg.budget.max_trainings == 9  # the override wins over the file
    assert cfg.executor == "ray"  # unquoted string falls back to str
    assert cfg.baseline.w_t == 3.0 and isinstance(cfg.baseline.w_t, float)
    assert cfg.ppo.lr == 0.001 and cfg.ppo.actor_hidden == (32, 32)
    assert cfg.task.container_offset == (0.1, 0.2)
    assert cfg.fake.fail == ("a", "b")


def test_yaml_file(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("population: 3\nbudget:\n  max_generations: 2\n")
    cfg = load_config(SearchConfig, f)
    assert cfg.population == 3 and cfg.budget.max_generations == 2


def test_round_trip_is_exact_and_does_not_mutate():
    cfg = load_config(SearchConfig, None, ["grid_z=[-1.5, 0, 1.5]", "ppo.lr=0.002"])
    d = to_dict(cfg)
    assert from_dict(SearchConfig, d) == cfg
    d["sigma_t"] = 99.0
    assert cfg.sigma_t != 99.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.sigma_t = 1.0  # type: ignore[misc]


def test_unknown_key_names_key_and_suggests():
    with pytest.raises(ConfigError, match=r"budget\.max_trainngs.*Did you mean.*max_trainings"):
        load_config(SearchConfig, None, ["budget.max_trainngs=3"])
    with pytest.raises(ConfigError, match="Valid keys:.*sigma_e"):
        load_config(SearchConfig, None, ["sigmaa=3"])


@pytest.mark.parametrize(
    "override, match",
    [
        ("population=many", "population must be an integer"),
        ("seeds=3", "seeds must be a list"),
        ("ppo.normalize_obs=1", "ppo.normalize_obs must be true or false"),
        ("budget=3", "section 'budget.' must be a table"),
        ("selection=best", "selection must be one of"),
        ("t_scale=linear", "t_scale must be one of"),
        ("ppo.lr=-1", "invalid PPOConfig in section 'ppo.'"),
    ],
)
def test_bad_values_are_clear_errors(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(SearchConfig, None, [override])


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(SearchConfig, tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = = 1")
    with pytest.raises(ConfigError, match="could not be parsed"):
        load_config(SearchConfig, bad)
    with pytest.raises(ConfigError, match="key.sub=value"):
        load_config(SearchConfig, None, ["no_equals_sign"])


def test_parse_value():
    assert parse_value("3") == 3 and parse_value("1e-3") == 1e-3 and parse_value("true") is True
    assert parse_value("[1, 2]") == [1, 2] and parse_value("local") == "local"


def test_a_partial_section_keeps_the_fields_preset_default():
    from evorew.config import load_config
    from evorew.ppo.config import POUR_BASELINE
    from evorew.search.config import SearchConfig

    cfg = load_config(SearchConfig, None, ["ppo.total_env_steps=4096"])
    assert cfg.ppo.envs_per_member == POUR_BASELINE.envs_per_member
    assert cfg.ppo.lr == POUR_BASELINE.lr and cfg.ppo.total_env_steps == 4096


def test_the_default_grid_spans_a_decade_either_side_of_a_10_s_baseline():
    g = SearchConfig().grid()
    assert g.w_t == (1.0, 3.16227766017, 10.0, 31.6227766017, 100.0)
    assert g.w_e == (0.0, 0.25, 0.5, 0.75, 1.0) and g.adjustments == ()


def test_a_run_saved_before_t_scale_existed_reads_back_additive():
    old = to_dict(SearchConfig(baseline=RewardWeights(w_t=4.0), sigma_t=1.5))
    del old["t_scale"]  # run.json of a run made before the key existed
    cfg = SearchConfig.from_saved(old)
    assert cfg.t_scale == "additive" and cfg.grid().w_t == (1.0, 2.5, 4.0, 5.5, 7.0)
    saved = to_dict(SearchConfig())
    assert SearchConfig.from_saved(saved) == SearchConfig()  # a new run keeps its log scale


def test_a_run_saved_before_the_spatial_term_existed_resumes_without_it():
    """A run.json written before ``ppo.spatial_coef`` existed trained without the term: it
    reads back 0 whatever today's default is, and a saved value is kept."""
    on = SearchConfig(ppo=SearchConfig().ppo.replace(spatial_coef=1.0, spatial_sigma=0.1))
    old = to_dict(on)
    del old["ppo"]["spatial_coef"], old["ppo"]["spatial_sigma"]
    assert saved_defaults(old)["ppo"]["spatial_coef"] == 0.0  # not left to today's default
    back = SearchConfig.from_saved(old)
    assert back.ppo.spatial_coef == 0.0 and back.ppo.spatial_sigma == 0.05
    assert back.ppo.replace(spatial_coef=1.0, spatial_sigma=0.1) == on.ppo
    assert SearchConfig.from_saved(to_dict(on)) == on
