"""``benchmarks/reward_optimum.py``: the scripted pours it scores, and effort's lever on where
the glass waits."""

from __future__ import annotations

import numpy as np
import pytest

from evorew.pour.config import TaskConfig
from tests.scripts import load_script


def _bench():
    return load_script("benchmarks/reward_optimum.py")


def test_waiting_at_the_back_costs_less_effort_and_pours_the_same():
    bench = _bench()
    config = TaskConfig()
    kw = dict(episodes=2, seed=0, stops=(0.15,), omegas=(1.4,))
    home = bench.run(config, **kw)
    back = bench.run(config, **kw, park_x=-0.15)
    # the pour is over before the glass moves: the same fill, episode by episode
    np.testing.assert_allclose(back["fill"], home["fill"], atol=0.03)
    assert np.all(home["fill"] > 0.8)
    # and an arm pulled back holds the glass for much less torque (1.8 against 3.4 held still)
    assert np.all(back["effort"] < 0.85 * home["effort"]), (back["effort"], home["effort"])


def test_holding_still_costs_least_at_the_back_of_the_box(capsys):
    _bench().print_hold_efforts(TaskConfig())
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("   ")]
    table = {float(r.split("|")[0]): [float(v) for v in r.split("|")[1:]] for r in rows[1:]}
    assert sorted(table) == [-0.15, 0.0, 0.15]
    back, home, forward = table[-0.15], table[0.0], table[0.15]
    # at every height, back < home < forward: the arm's own weight on its shoulder
    assert all(b < h < f for b, h, f in zip(back, home, forward))


def _scored(config, accuracy_at, effort_per_step, omega, park):
    """A hand-made result of one pour per (pace, place to wait): its accuracy term credited
    whole at step ``accuracy_at``, the effort per step, as :func:`run` returns them."""
    n, t = len(omega), config.episode_steps
    terms = np.zeros((t, n, 3), np.float32)
    terms[np.asarray(accuracy_at), np.arange(n), 0] = 0.95
    terms[:, :, 2] = np.asarray(effort_per_step)[None]
    dt = config.control_dt
    return {
        "omega": np.asarray(omega, float),
        "stop": np.full(n, 0.8),
        "park": np.asarray(park, float),
        "terms": terms,
        "fill": np.full(n, 0.95),
        "stream": (np.asarray(accuracy_at) + 1) * dt - 0.5,
        "reach": (np.asarray(accuracy_at) + 1) * dt,
        "effort": terms[:, :, 2].sum(0),
    }


def test_the_optimum_is_taken_over_paces_and_places_to_wait():
    bench = _bench()
    config = TaskConfig()
    # a fast pour (target at 1 s) and a slow one (at 4 s), each waiting at home or at the back
    r = _scored(
        config,
        accuracy_at=[24, 24, 99, 99],
        effort_per_step=[0.013, 0.008, 0.013, 0.008],
        omega=[1.4, 1.4, 0.2, 0.2],
        park=[0.0, -0.15, 0.0, -0.15],
    )
    credit = np.full(4, 0.95)
    best = bench.best_stops(r, credit)
    assert sorted(best) == [(0.2, -0.15), (0.2, 0.0), (1.4, -0.15), (1.4, 0.0)]
    opt = bench.optima(r, config, best, w_ts=(1.0, 100.0), w_es=(0.0, 1.0))
    # an impatient reward takes the fast pour, a patient one may take either: the same credit
    assert opt[1.0, 1.0]["omega"] == 1.4 and opt[1.0, 1.0]["reach"] == pytest.approx(1.0)
    # an effort cost waits at the back (cheaper), at every w_t
    assert opt[1.0, 1.0]["park"] == -0.15 and opt[1.0, 100.0]["park"] == -0.15
    assert opt[1.0, 1.0]["effort"] == pytest.approx(0.008 * config.episode_steps, rel=1e-5)
    # a return below holding still and pouring nothing is "none"
    r["terms"][:, :, 0], r["terms"][:, :, 2] = 0.0, 0.02
    none = bench.optima(r, config, best, w_ts=(1.0,), w_es=(1.0,))
    assert none[1.0, 1.0] is None


def test_item_5_is_asked_of_the_optimum_with_the_labellers_speed_rule(capsys):
    from evorew.reward import RewardWeights

    bench = _bench()

    def pour(reach, effort):
        return {"reach": reach, "effort": effort}

    w_ts, w_es = (1.0, 10.0, 100.0), (0.0, 0.5, 1.0)
    reach = {1.0: 0.5, 10.0: 1.0, 100.0: 3.0}  # fast, the reference, slow
    effort = {0.0: 3.4, 0.5: 2.0, 1.0: 1.8}
    opt = {(we, wt): pour(reach[wt], effort[we]) for we in w_es for wt in w_ts}
    bench.print_item5(opt, RewardWeights(w_t=10.0, w_e=0.5))
    out = capsys.readouterr().out
    assert "reference 1.00 s" in out
    assert "fast pours 3, slow pours 3" in out
    assert "Spearman(w_t, time to target) +1.00" in out
    assert "Spearman(w_e, effort) -1.00" in out
    # the same optimum everywhere: no fast or slow pour, and no correlation to report
    flat = {k: pour(1.0, 3.0) for k in opt}
    bench.print_item5(flat, RewardWeights(w_t=10.0, w_e=0.5))
    assert "fast pours 0, slow pours 0" in capsys.readouterr().out
