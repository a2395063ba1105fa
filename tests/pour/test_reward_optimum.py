"""``benchmarks/reward_optimum.py``: the scripted pours it scores, and effort's lever on where
the glass waits."""

from __future__ import annotations

import numpy as np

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
