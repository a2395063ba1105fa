"""Gaussian grid and random mutation: exact values and the bound rules."""

from __future__ import annotations

import numpy as np
import pytest

from evorew.reward import RewardWeights
from evorew.search.mutation import apply_bound, make_grid, mutate, z_from_quantiles


def test_grid_values_are_baseline_plus_z_sigma():
    base = RewardWeights(10.0, 4.0, 0.5)
    z = (-2.0, -1.0, 0.0, 1.0, 2.0)
    g = make_grid(base, sigma_t=1.5, sigma_e=0.2, z=z)
    assert g.w_t == tuple(4.0 + zk * 1.5 for zk in z)
    assert g.w_e == tuple(0.5 + zk * 0.2 for zk in z)
    assert len(g.cells) == 25 and g.adjustments == ()
    assert {(i, j) for i, j, _ in g.cells} == {(i, j) for i in range(5) for j in range(5)}
    for i, j, w in g.cells:
        assert (w.w_a, w.w_t, w.w_e) == (10.0, g.w_t[i], g.w_e[j])  # w_a fixed


def test_a_log_scale_grid_multiplies_the_baseline_by_exp_z_sigma():
    base = RewardWeights(10.0, 10.0, 0.5)
    z = (-2.0, -1.0, 0.0, 1.0, 2.0)
    g = make_grid(base, sigma_t=np.log(10) / 2, sigma_e=0.2, z=z, t_scale="log")
    assert g.w_t == pytest.approx((1.0, 10**0.5, 10.0, 10**1.5, 100.0))
    assert g.w_e == tuple(0.5 + zk * 0.2 for zk in z)  # w_e stays additive
    assert g.adjustments == ()  # a log-normal w_t never crosses zero
    with pytest.raises(ValueError, match="t_scale"):
        make_grid(base, 1.0, 0.2, z, t_scale="linear")


def test_a_log_scale_mutation_draws_the_same_noise_and_multiplies():
    w = RewardWeights(10.0, 4.0, 0.5)
    add, _ = mutate(w, 0.5, 0.1, np.random.default_rng(7))
    mul, _ = mutate(w, 0.5, 0.1, np.random.default_rng(7), t_scale="log")
    eps = np.random.default_rng(7).normal(0.0, 1.0, 2) * [0.5, 0.1]
    assert add.w_t == pytest.approx(4.0 + eps[0]) and mul.w_t == pytest.approx(4.0 * np.exp(eps[0]))
    assert add.w_e == mul.w_e == pytest.approx(0.5 + eps[1])
    draws = [
        mutate(w, 1.0, 0.1, np.random.default_rng(k), t_scale="log")[0].w_t for k in range(400)
    ]
    assert min(draws) > 0
    assert np.median(np.log(draws)) == pytest.approx(np.log(4.0), abs=0.15)


def test_grid_reflects_and_reports_out_of_range_values():
    g = make_grid(
        RewardWeights(10.0, 1.0, 0.1),
        sigma_t=1.0,
        sigma_e=0.1,
        z=(-2.0, 0.0, 2.0),
        rule="reflect",
        min_w_t=0.25,
    )
    # w_t: 1 - 2 = -1 -> 2 * 0.25 - (-1) = 1.5 ; w_e: 0.1 - 0.2 = -0.1 -> 0.1
    assert g.w_t == (1.5, 1.0, 3.0)
    assert g.w_e[1:] == (0.1, pytest.approx(0.3)) and g.w_e[0] == pytest.approx(0.1)
    adj = {(a.weight, a.rule): (a.raw, a.adjusted) for a in g.adjustments}
    assert adj[("w_t", "reflect")] == (-1.0, 1.5)
    assert adj[("w_e", "reflect")][0] == pytest.approx(-0.1)
    assert all(a.where == "grid z=-2.0" for a in g.adjustments)


def test_clip_rule():
    g = make_grid(RewardWeights(10.0, 1.0, 0.1), 1.0, 0.1, (-2.0, 0.0), rule="clip", min_w_t=0.25)
    assert g.w_t == (0.25, 1.0) and g.w_e == (0.0, 0.1)
    assert len(g.adjustments) == 2


@pytest.mark.parametrize(
    "value, rule, expect, adjusted",
    [
        (0.5, "reflect", 0.5, False),
        (0.1, "reflect", 0.1, False),  # at the bound: valid
        (0.05, "reflect", 0.15, True),
        (-0.3, "reflect", 0.5, True),
        (0.05, "clip", 0.1, True),
        (-3.0, "clip", 0.1, True),
    ],
)
def test_apply_bound_cases(value, rule, expect, adjusted):
    v, adj = apply_bound(value, 0.1, rule, "w_t")
    assert v == pytest.approx(expect) and (adj is not None) == adjusted
    with pytest.raises(ValueError, match="bound rule"):
        apply_bound(value, 0.1, "wrap", "w_t")


def test_random_mutation_is_gaussian_noise_from_the_generator():
    w = RewardWeights(10.0, 4.0, 0.5)
    m, adj = mutate(w, 1.5, 0.25, np.random.default_rng(7))
    eps = np.random.default_rng(7).normal(0.0, 1.0, size=2) * [1.5, 0.25]
    assert (m.w_a, m.w_t, m.w_e) == (10.0, 4.0 + eps[0], 0.5 + eps[1]) and adj == ()
    again, _ = mutate(w, 1.5, 0.25, np.random.default_rng(7))
    assert again == m
    # many draws: always valid, statistics of N(w, sigma^2) away from the bound
    rng = np.random.default_rng(0)
    draws = np.array([mutate(w, 0.5, 0.05, rng)[0].w_t for _ in range(4000)])
    assert abs(draws.mean() - 4.0) < 0.05 and abs(draws.std() - 0.5) < 0.05


def test_random_mutation_keeps_weights_valid():
    rng = np.random.default_rng(1)
    w = RewardWeights(10.0, 0.2, 0.01)
    outs = [mutate(w, 2.0, 1.0, rng, rule="reflect", min_w_t=0.1) for _ in range(200)]
    assert all(m.w_t >= 0.1 and m.w_e >= 0.0 for m, _ in outs)
    assert sum(len(a) for _, a in outs) > 50  # adjustments are reported


def test_z_from_quantiles():
    z = z_from_quantiles((0.025, 0.5, 0.975))
    assert (
        z[1] == 0.0 and z[0] == pytest.approx(-1.959964, abs=1e-6) and z[2] == pytest.approx(-z[0])
    )
    with pytest.raises(ValueError):
        z_from_quantiles((0.0,))


def test_weights_from_a_table_row_in_the_named_order():
    from evorew.reward import WEIGHT_NAMES

    row = {"w_e": 0.25, "w_t": 3.0, "w_a": 10.0, "seed": 4}
    w = RewardWeights.from_row(row)
    assert w == RewardWeights(10.0, 3.0, 0.25) and w.as_tuple() == (10.0, 3.0, 0.25)
    assert tuple(w.to_dict()) == WEIGHT_NAMES
    assert list(w.as_array()) == [w.to_dict()[k] for k in WEIGHT_NAMES]
    with pytest.raises(KeyError, match="missing \\['w_a'\\]"):
        RewardWeights.from_row({"w_t": 1.0, "w_e": 0.0})
    with pytest.raises(ValueError, match="w_t must be > 0"):
        RewardWeights.from_row({"w_a": 1.0, "w_t": 0.0, "w_e": 0.0})


def test_the_planner_marks_the_baseline_configuration():
    import pandas as pd

    from evorew.search.config import SearchConfig
    from evorew.search.plan import baseline_mask, plan_generation, plan_grid
    from evorew.search.table import empty_table

    config = SearchConfig(seeds=(0, 1))
    rows, _, _ = plan_grid(config)
    marked = [r["candidate"] for r in rows if r["baseline"]]
    assert marked == ["grid_t2_e2_s0", "grid_t2_e2_s1"]  # the centre, every seed
    assert all(RewardWeights.from_row(r) == config.baseline for r in rows if r["baseline"])
    want = [r["baseline"] for r in rows]
    assert baseline_mask(config, "grid", pd.DataFrame(rows)).tolist() == want
    no_centre = SearchConfig(grid_z=(-1.0, 1.0))
    assert not any(r["baseline"] for r in plan_grid(no_centre)[0])
    gen0, _ = plan_generation(config, 0, empty_table(), {})
    assert [r["baseline"] for r in gen0] == [True] + [False] * (config.population - 1)
    table = pd.DataFrame(gen0)
    assert baseline_mask(config, "explore", table).tolist() == table["baseline"].tolist()
