"""The atlas's parts, exactly: weight draws and normalisation, the lattice, the return scale,
the env adapter, folding, boundaries, the map, and the errors bad settings get."""

from __future__ import annotations

import jax
import numpy as np
import pandas as pd
import pytest

from evorew.atlas import scale as sc
from evorew.atlas.boundaries import find_boundaries, search_order
from evorew.atlas.config import AtlasSettings, load_atlas_config
from evorew.atlas.env import ConditionedEnv
from evorew.atlas.figure import atlas_map_figure
from evorew.atlas.fold import fold
from evorew.atlas.run import _rows
from evorew.atlas.weights import Box, grid_box, grid_points, lattice, sample
from evorew.config import ConfigError, from_dict, to_dict
from evorew.ppo.checkpoint import Checkpoint
from evorew.ppo.config import PPOConfig
from evorew.ppo.learner import init_member
from evorew.ppo.normalize import RunningStats
from evorew.reward import RewardWeights, reward
from evorew.search.config import SearchConfig
from evorew.search.mutation import mutate
from evorew.search.plan import plan_generation
from evorew.search.table import empty_table, make_rows

BOX = Box(10.0, 1.0, 7.0, 0.0, 1.0)
#: The first grid: w_t additive around 4 s (the box BOX), for the linear-axis tests.
ADDITIVE = SearchConfig(baseline=RewardWeights(w_t=4.0), sigma_t=1.5, t_scale="additive")


def test_the_box_is_the_grids_and_normalises_to_minus_one_one():
    cfg = ADDITIVE
    assert grid_box(cfg) == BOX  # baseline 4 +- 2 * 1.5 s, 0.5 +- 2 * 0.25
    u = BOX.normalise(np.array([1.0, 4.0, 7.0, 10.0]), np.array([0.0, 0.5, 1.0, 0.25]))
    np.testing.assert_allclose(u, [[-1, -1], [0, 0], [1, 1], [2, -0.5]], atol=1e-6)
    flat = Box(10.0, 4.0, 4.0, 0.0, 1.0)  # sigma_t = 0: a zero-width axis
    assert flat.normalise(5.0, 0.5).tolist() == [0.0, 0.0]


def test_gaussian_draws_are_the_papers_mutation_and_box_draws_fill_the_box():
    cfg = SearchConfig(
        baseline=RewardWeights(w_t=4.0), sigma_t=3.0, t_scale="additive"
    )  # wide enough that the bound rule acts
    got = sample(cfg, grid_box(cfg), "gaussian", np.random.default_rng(7), 500)
    rng = np.random.default_rng(7)
    want = [mutate(cfg.baseline, 3.0, 0.25, rng, "reflect", 0.1)[0].as_array() for _ in range(500)]
    np.testing.assert_allclose(got, np.array(want), rtol=1e-6)
    assert (got[:, 1] >= 0.1).all() and (got[:, 2] >= 0).all() and (got[:, 0] == 10).all()
    box = sample(ADDITIVE, BOX, "box", np.random.default_rng(1), 2000)
    assert box[:, 1].min() >= 1 and box[:, 1].max() <= 7 and box[:, 2].max() <= 1
    assert abs(box[:, 1].mean() - 4) < 0.15 and abs(box[:, 2].std() - 1 / 12**0.5) < 0.02
    with pytest.raises(ValueError, match="sampling"):
        sample(ADDITIVE, BOX, "sobol", np.random.default_rng(0), 1)


def test_a_log_scale_grid_gives_the_atlas_a_log_w_t_axis():
    cfg = SearchConfig()  # the default: w_t = 10 s * exp(z ln(10) / 2), 1-100 s
    box = grid_box(cfg)
    assert box.t_log and (box.t_lo, box.t_hi) == pytest.approx((1.0, 100.0))
    u = box.normalise(np.array([1.0, 10.0, 100.0]), 0.5)[:, 0]
    np.testing.assert_allclose(u, [-1, 0, 1], atol=1e-6)  # the baseline in the middle
    pts = lattice(box, 5)
    ts = sorted({p.weights.w_t for p in pts})
    np.testing.assert_allclose(ts, [1, 10**0.5, 10, 10**1.5, 100], rtol=1e-9)  # the grid's
    draws = sample(cfg, box, "box", np.random.default_rng(3), 4000)[:, 1]
    assert 1 <= draws.min() and draws.max() <= 100
    assert abs(np.mean(draws < 10) - 0.5) < 0.03  # a decade each side gets half the draws
    assert Box(**{k: v for k, v in box.to_dict().items() if k != "t_log"}).t_log is False


def test_the_dense_lattice_spans_the_grids_box_and_marks_the_baseline():
    cfg = ADDITIVE
    pts = lattice(grid_box(cfg), 11)
    assert len(pts) == 121 and pts[0].candidate == "atlas_t00_e00"
    have = {(round(p.weights.w_t, 9), round(p.weights.w_e, 9)) for p in pts}
    grid = {(round(w.w_t, 9), round(w.w_e, 9)) for _, _, w in grid_points(cfg)}
    # 11 points over +-2 sigma step 0.4 sigma: the grid's z = -2, 0, 2 are on it, z = +-1 not
    assert len(grid & have) == 9 and (1.0, 0.0) in have and (7.0, 1.0) in have
    assert {
        (round(w.w_t, 9), round(w.w_e, 9)) for w in (p.weights for p in lattice(grid_box(cfg), 9))
    } >= grid  # 9 per axis hold all 25
    rows = _rows(pts, cfg.baseline, 0)
    (base,) = [r for r in rows if r["baseline"]]
    assert (base["w_t"], base["w_e"], base["grid_i"], base["grid_j"]) == (4.0, 0.5, 5, 5)
    with pytest.raises(ValueError, match="at least 2"):
        lattice(BOX, 1)


def test_the_return_scale_is_each_bins_spread_and_undoes_the_reward_exactly():
    rng = np.random.default_rng(0)
    lo, hi = np.array([[-0.9, -0.9]]), np.array([[0.9, 0.9]])  # two bins of a 2 x 2 box
    u = np.concatenate([np.repeat(lo, 300, 0), np.repeat(hi, 300, 0)])
    r = np.concatenate([0.3 + 0.05 * rng.normal(size=300), 5 + 2.0 * rng.normal(size=300)])
    stats = sc.update(sc.init(2), u, r, 2, 10_000)
    s = sc.scale(stats, np.array([[-0.9, -0.9], [0.9, 0.9], [-0.9, 0.9]]), 2, 8, 0.01)
    assert s[0] == pytest.approx(0.05, rel=0.15) and s[1] == pytest.approx(2.0, rel=0.15)
    assert s[2] == pytest.approx(np.sqrt(stats.pooled[2]))  # an empty bin: the pooled spread
    assert sc.scale(sc.init(2), np.zeros((1, 2)), 2, 8, 0.1)[0] == 1.0  # nothing seen yet
    assert sc.scale(stats, lo, 2, 8, 0.5)[0] == 0.5  # the floor
    w = np.array([[10.0, 1.0, 0.5], [10.0, 7.0, 0.0]])
    terms = rng.random((3, 2, 3))
    s2 = np.array([0.25, 4.0])
    scaled = sc.scaled_weights(w, s2)
    got = reward(terms[..., 0], terms[..., 1], terms[..., 2], scaled)
    want = reward(terms[..., 0], terms[..., 1], terms[..., 2], w) / s2
    np.testing.assert_allclose(got, want, rtol=1e-5)


def test_forgetting_follows_a_bin_whose_returns_change():
    stats = sc.update(sc.init(1), np.zeros((500, 2)), np.full(500, 1.0), 1, 50)
    stats = sc.update(stats, np.zeros((500, 2)), np.tile([0.0, 4.0], 250), 1, 50)
    assert sc.scale(stats, np.zeros((1, 2)), 1, 1, 0.01)[0] == pytest.approx(2.0, rel=0.2)


class _Env:
    """A VecEnv of 3 simulations whose episodes end every 2, 3 and 4 steps."""

    num_envs, obs_dim, act_dim, control_dt = 3, 2, 1, 0.04

    def reset(self, seed):
        self.t = 0
        return np.zeros((3, 2))

    def step(self, action):
        self.t += 1
        done = self.t % np.array([2, 3, 4]) == 0
        return np.full((3, 2), float(self.t)), np.ones((3, 3)), done, {}


def test_the_adapter_draws_weights_per_episode_and_records_each_steps_own():
    draws = iter(np.arange(1.0, 100.0))
    env = ConditionedEnv(_Env(), BOX, lambda n: [[10.0, next(draws), 0.5] for _ in range(n)])
    obs = env.reset(0)
    assert obs.shape == (3, 4) and env.obs_dim == 4
    np.testing.assert_allclose(obs[:, 2], BOX.normalise(np.array([1.0, 2, 3]), 0.5)[:, 0])
    for _ in range(4):
        env.step(np.zeros((3, 1)))
    w = env.take_step_weights()[..., 1]  # [T=4, N=3]: w_t of each step's episode
    np.testing.assert_array_equal(w, [[1, 2, 3], [1, 2, 3], [4, 2, 3], [4, 5, 3]])
    assert env.weights[:, 1].tolist() == [6, 5, 7]  # sims 0 and 2 ended at step 4
    assert env.take_step_weights().shape == (0, 3, 3)


def _atlas_checkpoint(d=5, a=2):
    cfg = PPOConfig(actor_hidden=(8,), critic_hidden=(8,))
    member = init_member(jax.random.PRNGKey(3), d + 2, a, cfg)
    rng = np.random.default_rng(0)
    # a trained-looking normaliser and first-layer weights on the weight inputs
    stats = RunningStats(
        np.float32(50),
        rng.normal(size=d + 2).astype(np.float32),
        rng.uniform(0.2, 3, d + 2).astype(np.float32),
    )
    member = member._replace(obs_stats=stats)
    ck = Checkpoint.from_member(
        member, cfg, RewardWeights().as_array(), d + 2, a, meta={"atlas": {"box": BOX.to_dict()}}
    )
    p = jax.tree.map(np.asarray, ck.params)
    p["actor"]["mlp"][0]["w"] = p["actor"]["mlp"][0]["w"] + 0.5  # not orthogonal init
    p["actor"]["mlp"][-1]["w"] = p["actor"]["mlp"][-1]["w"] * 50
    import dataclasses

    return dataclasses.replace(ck, params=p)


def test_folding_gives_the_atlas_at_those_weights_over_the_tasks_observations(tmp_path):
    ck = _atlas_checkpoint()
    w = RewardWeights(10.0, 2.2, 0.8)
    folded = fold(ck, BOX, w)
    assert folded.obs_dim == 5 and folded.weights.tolist() == pytest.approx([10, 2.2, 0.8])
    obs = np.random.default_rng(1).normal(size=(6, 5)).astype(np.float32)
    full = np.concatenate([obs, np.tile(BOX.normalise(2.2, 0.8), (6, 1))], 1)
    want = ck.policy()(full)
    assert np.abs(want).max() > 0.05  # the test can see a difference
    np.testing.assert_allclose(folded.policy()(obs), want, atol=1e-5)
    other = ck.policy()(np.concatenate([obs, np.tile(BOX.normalise(6.0, 0.1), (6, 1))], 1))
    assert np.abs(other - want).max() > 1e-3  # the weights do change the action
    folded.save(tmp_path / "c.npz")
    assert Checkpoint.load(tmp_path / "c.npz") == folded
    with pytest.raises(ValueError, match="conditioned checkpoint"):
        fold(folded, BOX, w)


def _labelled(labels: list[list[str]]) -> pd.DataFrame:
    pts = lattice(BOX, len(labels))
    rows = _rows(pts, RewardWeights(), 0)
    t = make_rows(rows)
    t["status"], t["source"] = "done", "atlas"
    t["label"] = [labels[r["grid_i"]][r["grid_j"]] for r in rows]
    t["label_class"] = ["none" if x == "no policy" else "original" for x in t["label"]]
    return t


def test_boundaries_are_the_midpoints_of_differing_neighbours():
    t = _labelled([["a", "a", "b"], ["a", "a", "b"], ["c", "c", "c"]])
    got = [(b.w_t, b.w_e, b.label_a, b.label_b) for b in find_boundaries(t)]
    assert got == [
        (1.0, 0.75, "a", "b"),
        (5.5, 0.0, "a", "c"),
        (4.0, 0.75, "a", "b"),
        (5.5, 0.5, "a", "c"),
        (5.5, 1.0, "b", "c"),
    ]
    assert find_boundaries(_labelled([["a", "a"], ["a", "a"]])) == []
    t.loc[t["candidate"] == "atlas_t00_e02", "label"] = ""  # unlabelled points have no edges
    assert len(find_boundaries(t)) == 4


def test_the_search_starts_once_at_each_kind_of_boundary_rarest_labels_first():
    # a row of base | fast edges first in lattice order, then one rim-cleaning point
    labels = [["base", "fast", "base"], ["base", "fast", "base"], ["base", "rim", "base"]]
    t = _labelled(labels)
    found = find_boundaries(t)
    assert [(b.label_a, b.label_b) for b in found[:2]] == [("base", "fast"), ("fast", "base")]
    order = search_order(found, t["label"])
    pairs = [tuple(sorted((b.label_a, b.label_b))) for b in order]
    assert pairs[:3] == [("fast", "rim"), ("base", "rim"), ("base", "fast")]
    assert sorted(order, key=found.index) == found  # the same boundaries, reordered
    assert search_order([], t["label"]) == []


def test_a_log_scale_lattice_is_mapped_on_a_log_w_t_axis():
    labels = [["base pour", "base pour", "no policy"]] * 2 + [["slow pour"] * 3]
    pts = lattice(grid_box(SearchConfig()), 3)  # w_t 1, 10, 100 s
    rows = _rows(pts, RewardWeights(), 0)
    t = make_rows(rows)
    t["status"], t["source"] = "done", "atlas"
    t["label"] = [labels[r["grid_i"]][r["grid_j"]] for r in rows]
    t["label_class"] = ["none" if x == "no policy" else "original" for x in t["label"]]
    ax = atlas_map_figure(t).axes[0]
    assert ax.get_yscale() == "log"
    lo, hi = ax.get_ylim()  # cells centred on their weights: a half decade beyond each end
    assert lo == pytest.approx(10**-0.5, rel=1e-6) and hi == pytest.approx(10**2.5, rel=1e-6)
    assert atlas_map_figure(_labelled(labels)).axes[0].get_yscale() == "linear"


def test_fast_base_and_slow_pours_get_colours_a_reader_tells_apart():
    from evorew.atlas.figure import label_colours

    names = ["fast pour", "base pour", "slow pour", "slow pour, dosed", "base pour, keeps pouring"]
    names += ["rim cleaning", "mixing", "no policy"]
    classes = ["original"] * 5 + ["other"] * 2 + ["none"]
    c = label_colours(pd.DataFrame({"label": names, "label_class": classes}))
    rgb = {n: np.array(c[n][:3]) for n in names}
    gaps = [np.linalg.norm(rgb[a] - rgb[b]) for i, a in enumerate(names) for b in names[i + 1 :]]
    assert min(gaps) > 0.15, gaps  # no two labels' colours alike
    fast, base, slow = (rgb[n] for n in ("fast pour", "base pour", "slow pour"))
    assert fast[0] > base[0] + 0.3 and slow[1] > base[1] + 0.2  # purple, blue, cyan: other hues
    assert rgb["slow pour, dosed"].sum() > slow.sum()  # a variant: its family's hue, lighter
    assert rgb["no policy"][0] > 0.7 and rgb["mixing"][1] > rgb["mixing"][0]  # red; green


def test_the_filled_map_draws_a_labelled_lattice():
    t = _labelled([["base pour", "no policy"], ["slow pour", "no policy"]])
    fig = atlas_map_figure(t, grid_points=[(4.0, 0.5)])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "effort weight $w_e$"
    assert [x.get_text() for x in ax.get_legend().get_texts()] == [
        "base pour",
        "slow pour",
        "no policy",
        "grid point",
    ]
    t["label"] = ""
    with pytest.raises(ValueError, match="label the atlas run"):
        atlas_map_figure(t)


def test_explore_starts_at_the_given_weights_after_the_baseline():
    cfg = SearchConfig(population=5, start_weights=((2.0, 0.25), (5.0, 0.75)))
    rows, _ = plan_generation(cfg, 0, empty_table(), {})
    w = [(r["w_t"], r["w_e"]) for r in rows]
    assert w[:3] == [(10.0, 0.5), (2.0, 0.25), (5.0, 0.75)] and rows[0]["baseline"]
    assert w[3] != (2.0, 0.25) and w[4] != (5.0, 0.75)  # then mutations of them
    assert from_dict(SearchConfig, to_dict(cfg)) == cfg  # saved in run.json and read back
    with pytest.raises(ValueError, match="start_weights"):
        SearchConfig(start_weights=((0.0, 0.5),))


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("atlas.sampling=sobol", "sampling must be one of"),
        ("atlas.lattice=1", "lattice must be >= 2"),
        ("atlas.return_scale=global", "return_scale must be one of"),
        ("atlas.scale_floor=0", "scale_floor must be > 0"),
        ("atlas.checkpoint_every=0", "checkpoint_every"),
        ("atlas.latice=5", "latice"),
        ("backend=fake", "real PPO backend"),
        ("atlas=3", "section 'atlas' must be a table"),
        ("ppo.privileged_critic=true", "privileged_critic = true is not supported"),
    ],
)
def test_bad_settings_get_clear_errors(override, match):
    with pytest.raises(ConfigError, match=match):
        load_atlas_config(None, [override])


def test_the_settings_load_from_a_grid_profile_with_an_atlas_section(tmp_path):
    f = tmp_path / "a.toml"
    f.write_text("grid_z = [-1.0, 1.0]\n[ppo]\ntotal_env_steps = 8192\n[atlas]\nlattice = 5\n")
    cfg = load_atlas_config(f, ["atlas.sampling=box"])
    assert cfg.atlas == AtlasSettings(lattice=5, sampling="box")
    assert cfg.search.grid_z == (-1.0, 1.0) and cfg.search.ppo.total_env_steps == 8192
    assert grid_box(cfg.search) == Box(10.0, 3.16227766017, 31.6227766017, 0.25, 0.75, True)
    # the grid's learner has an asymmetric critic; the atlas's is conditioned on the weights
    assert SearchConfig().ppo.privileged_critic and not cfg.search.ppo.privileged_critic


def _atlas_run(path, labels: list[list[str]]):
    """An atlas run directory whose lattice is labelled ``labels`` (no training: only the
    table, as ``evorew explore --from-atlas`` reads it)."""
    from evorew.atlas.run import _add_rows
    from evorew.search.store import RunStore

    store = RunStore.create(path, to_dict(SearchConfig()), "atlas", extra={"atlas": {}})
    t = _labelled(labels)
    _add_rows(store, t.drop(columns=["source"]).to_dict("records"))
    return store


def test_explore_from_atlas_starts_at_its_boundaries(tmp_path, capsys):
    from evorew.cli import main
    from evorew.search.store import RunStore

    _atlas_run(tmp_path / "atlas", [["a", "b"], ["a", "a"]])
    out = tmp_path / "explore"
    args = ["explore", "--from-atlas", str(tmp_path / "atlas"), "--out", str(out), "--no-finish"]
    for o in (
        "backend=fake",
        "eval_episodes=2",
        "fake.steps=24",
        "population=4",
        "budget.max_generations=1",
    ):
        args += ["--set", o]
    assert main(args) == 0
    t = RunStore.open(out).candidates()
    w = [(r.w_t, r.w_e) for r in t.itertuples()]
    assert w[:3] == [(10.0, 0.5), (1.0, 0.5), (4.0, 1.0)]  # baseline, then the two boundaries
    assert RunStore.open(out).meta["config"]["start_weights"] == [[1.0, 0.5], [4.0, 1.0]]
    _atlas_run(tmp_path / "flat", [["a", "a"], ["a", "a"]])
    args[2], args[4] = str(tmp_path / "flat"), str(tmp_path / "explore2")
    assert main(args) == 2
    assert "one label on its whole lattice" in capsys.readouterr().err
    args[2] = str(out)  # not an atlas run
    assert main(args) == 2
    assert "needs an atlas run" in capsys.readouterr().err
