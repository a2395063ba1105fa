"""The pouring task: a Franka Panda pours a liquid onto a force-sensing scale.

* :mod:`evorew.pour.batch` -- ``BatchEnv``, N simulations with plain arrays (training);
* :mod:`evorew.pour.task` -- ``load()``, a dm_env environment (one simulation of ``BatchEnv``);
* :mod:`evorew.pour.gym_env` -- ``PourEnv``, Gymnasium id ``evorew/Pour-v0``;
* :mod:`evorew.pour.measure` -- the one measurement function (accuracy, effort, outcomes);
* :mod:`evorew.pour.zoo` -- scripted reference behaviours; :mod:`evorew.pour.evaluate` --
  EpisodeRecords from policies; :mod:`evorew.pour.render` -- frames and storyboards.
"""

import os

# Headless offscreen rendering by default (a user's own MUJOCO_GL wins).
os.environ.setdefault("MUJOCO_GL", "egl")


def load(*args, **kwargs):
    """A dm_env environment of the pouring task (see :func:`evorew.pour.task.load`)."""
    from evorew.pour.task import load as _load

    return _load(*args, **kwargs)
