"""The skill atlas: one policy pi(a | s, w) and one value V(s, w) conditioned on the reward
weights, trained once over the whole weight box and then mapped densely.

* :mod:`~evorew.atlas.config`: the atlas's settings (the ``[atlas]`` section of a search
  config) and how they load.
* :mod:`~evorew.atlas.weights`: the weight box, its normalisation, the per-episode weight
  draws (the paper's Gaussian mutation, or box-uniform) and the lattice.
* :mod:`~evorew.atlas.scale`: the per-weight-bin return scale that keeps small-w_t episodes
  from being drowned out.
* :mod:`~evorew.atlas.env`: the env adapter that draws an episode's weights and appends them,
  normalised, to the observation.
* :mod:`~evorew.atlas.train`: the resumable training loop around :mod:`evorew.ppo`'s core.
* :mod:`~evorew.atlas.fold`: the conditioned policy at fixed weights as an ordinary checkpoint.
* :mod:`~evorew.atlas.run`: the run directory (train, evaluate the lattice, finish, resume).
* :mod:`~evorew.atlas.boundaries`: label boundaries on the lattice (``explore --from-atlas``).
* :mod:`~evorew.atlas.figure`: the filled weight -> skill map.
"""
