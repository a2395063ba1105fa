"""The paper's figures are produced, non-empty, and show what they should."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from evorew.record import figures
from tests.record.fake_run import CANDIDATES, make_record


def test_gaussian_sampling_panels_and_marks(tmp_path):
    chosen = {"w_t": [1.0, 2.5, 4.0, 5.5, 7.0], "w_e": [0.1, 0.3, 0.5, 0.7, 0.9]}
    fig = figures.gaussian_sampling_figure({"w_t": 4.0, "w_e": 0.5}, {"w_t": 2.0, "w_e": 0.3},
                                           chosen)  # fmt: skip
    axes = fig.axes
    assert [ax.get_xlabel() for ax in axes] == ["w_t", "w_e"]
    for ax, (name, vals) in zip(axes, chosen.items(), strict=True):
        marks = [ln for ln in ax.get_lines() if ln.get_label() == "grid values"][0]
        np.testing.assert_allclose(marks.get_xdata(), vals)
        mu, s = (4.0, 2.0) if name == "w_t" else (0.5, 0.3)
        np.testing.assert_allclose(marks.get_ydata(), figures.normal_pdf(np.array(vals), mu, s))
    paths = figures.save_figure(fig, tmp_path / "gauss")
    assert [p.suffix for p in paths] == [".png", ".pdf"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ValueError, match="sigma"):
        figures.gaussian_sampling_figure({"w_t": 4.0}, {"w_t": 0.0}, {"w_t": [1.0]})
    with pytest.raises(ValueError, match="baseline"):
        figures.gaussian_sampling_figure({}, {}, {"w_e": [1.0]})


def test_a_log_scale_weight_gets_a_log_axis_and_the_density_of_its_log():
    vals = [1.0, 10**-0.5 * 10, 10.0, 10**1.5, 100.0]
    s = np.log(10) / 2
    fig = figures.gaussian_sampling_figure({"w_t": 10.0}, {"w_t": s}, {"w_t": vals}, log=("w_t",))
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_xlabel() == "w_t (log scale)"
    marks = [ln for ln in ax.get_lines() if ln.get_label() == "grid values"][0]
    np.testing.assert_allclose(marks.get_xdata(), vals)
    expect = figures.normal_pdf(np.log(vals), np.log(10.0), s)
    np.testing.assert_allclose(marks.get_ydata(), expect)
    assert expect[0] == pytest.approx(expect[-1])  # symmetric in log w_t


def test_normal_pdf_exact():
    assert figures.normal_pdf(np.array([2.0]), 2.0, 0.5)[0] == pytest.approx(
        1 / (0.5 * np.sqrt(2 * np.pi))
    )
    assert figures.normal_pdf(np.array([3.0]), 2.0, 1.0)[0] == pytest.approx(
        np.exp(-0.5) / np.sqrt(2 * np.pi)
    )


def test_weight_skill_map_points_colours_labels(tmp_path):
    df = pd.DataFrame([dict(candidate=c, w_t=wt, w_e=we, label=lab, label_class=k)
                       for c, wt, we, lab, k in CANDIDATES])  # fmt: skip
    fig = figures.weight_skill_map_figure(df)
    ax = fig.axes[0]
    assert "w_e" in ax.get_xlabel() and "w_t" in ax.get_ylabel()
    counts = {c.get_label(): len(c.get_offsets()) for c in ax.collections}
    assert counts == {"original task": 3, "other task": 1, "no policy": 1}
    assert sum(counts.values()) == len(df)
    blue = [c for c in ax.collections if c.get_label() == "original task"][0]
    np.testing.assert_allclose(blue.get_facecolor()[0][:3], (0.12156863, 0.46666667, 0.70588235))
    assert sorted(t.get_text() for t in ax.texts) == sorted(df["label"])
    (png, pdf) = figures.save_figure(fig, tmp_path / "map")
    assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    with pytest.raises(ValueError, match="w_e"):
        figures.weight_skill_map_figure(df.drop(columns="w_e"))


def test_weight_skill_map_draws_a_log_spaced_time_weight_on_a_log_axis():
    """The default grid's w_t (1 to 100 s, log-scale mutation) on a linear axis crowds its
    three lowest rows into a tenth of the height; on a log axis each row has a tick."""
    wts = [1.0, 10**0.5, 10.0, 10**1.5, 100.0]
    df = pd.DataFrame([dict(w_t=wt, w_e=we, label="base pour", label_class="original")
                       for wt in wts for we in (0.0, 0.5, 1.0)])  # fmt: skip
    ax = figures.weight_skill_map_figure(df).axes[0]
    assert ax.get_yscale() == "log" and "log scale" in ax.get_ylabel()
    np.testing.assert_allclose(ax.get_yticks(), wts, rtol=1e-6)
    assert [t.get_text() for t in ax.get_yticklabels()] == ["1", "3.16", "10", "31.6", "100"]
    np.testing.assert_allclose(sorted(ax.collections[0].get_offsets()[:, 1]), sorted(df["w_t"]))
    seeds = pd.concat([df.assign(seed=0), df.assign(seed=1)])  # two seeds: rings round in log
    ys = figures.weight_skill_map_figure(seeds).axes[0].collections[0].get_offsets()[:, 1]
    ratio = np.asarray(ys) / np.tile(seeds["w_t"].to_numpy(), 1)
    assert (ratio > 1).sum() == len(df) and (ratio < 1).sum() == len(df)  # above, then below
    linear = figures.weight_skill_map_figure(df.assign(w_t=df["w_t"] / 20 + 2)).axes[0]
    assert linear.get_yscale() == "linear"  # 2 to 7 s: a linear axis


@pytest.mark.parametrize("with_storyboard", [False, True])
def test_skill_figure(tmp_path, with_storyboard):
    rec = make_record(T=80, P=8)
    board = np.zeros((60, 180, 3), np.uint8) if with_storyboard else None
    if with_storyboard:
        board[:, 60:120] = 255
        mpimg.imsave(tmp_path / "board.png", board)
    path = tmp_path / "board.png" if with_storyboard else None
    fig = figures.skill_figure(rec, "fast pour", storyboard=path)
    axes = fig.axes
    assert len(axes) == 3 + with_storyboard
    plots = axes[1:] if with_storyboard else axes
    if with_storyboard:
        assert axes[0].images and axes[0].images[0].get_array().shape[:2] == (60, 180)
    assert [ln.get_label() for ln in plots[0].get_lines()] == ["x", "y", "z"]
    assert [ln.get_label() for ln in plots[1].get_lines()] == ["roll", "pitch", "yaw"]
    np.testing.assert_allclose(plots[2].get_lines()[0].get_ydata(), rec.scale_force)
    np.testing.assert_allclose(plots[0].get_lines()[1].get_ydata(), rec.ee_pos[:, 1])
    assert plots[2].get_xlabel() == "time [s]" and fig.get_suptitle() == "fast pour"
    (png,) = figures.save_figure(fig, tmp_path / "skill", formats=("png",))
    assert mpimg.imread(png).shape[0] > 100


def test_skill_figure_rejects_bad_storyboard():
    with pytest.raises(ValueError, match="HxWx3"):
        figures.skill_figure(make_record(T=10, P=2), storyboard=np.zeros((4, 4)))


def test_policy_figure_overlays_every_episode_and_shades_the_rubric():
    recs = [make_record(T=80, P=8, seed=s) for s in range(3)]
    fig = figures.policy_figure(recs, "P07", target_band=(0.8, 1.3), closing_s=0.5)
    pos, rpy, force = fig.axes
    assert len(pos.get_lines()) == len(rpy.get_lines()) == 9  # x, y, z of each episode
    assert [ln.get_label() for ln in pos.get_lines()[:3]] == ["x", "y", "z"]
    np.testing.assert_allclose(force.get_lines()[2].get_ydata(), recs[2].scale_force)
    target = recs[0].target_mass * float(recs[0].meta.get("gravity", 9.81))
    (band,) = [p for p in force.patches if p.get_label() == "accurate"]
    y0, y1 = band.get_y(), band.get_y() + band.get_height()
    np.testing.assert_allclose([y0, y1], [0.8 * target, 1.3 * target])
    for ax in (pos, rpy, force):  # the closing half second shaded
        (span,) = [p for p in ax.patches if p.get_label() != "accurate"]
        np.testing.assert_allclose(span.get_x(), recs[0].time[-1] - 0.5)
    assert fig.get_suptitle() == "P07"
    with pytest.raises(ValueError, match="at least one"):
        figures.policy_figure([])
