"""Actor and critic MLPs as plain jax pytrees, and the state-independent Gaussian policy.

Plain pytrees (nested dicts/lists of arrays) rather than flax: flax is not a dependency, the
networks are two small MLPs, and a plain pytree is trivially mapped over population members,
stacked, sliced and saved to ``.npz`` by path name.

Parameters: ``{"actor": {"mlp": [layer...], "log_std": [A]}, "critic": {"mlp": [layer...]}}`` with
``layer = {"w": [in, out], "b": [out]}``. Initialisation follows CleanRL: orthogonal weights with
gain sqrt(2) on hidden layers, 0.01 on the actor output and 1.0 on the critic output; zero biases.

Actions: the Gaussian sample is unbounded; the environment receives it clipped to [-1, 1]
(CleanRL's ``ClipAction``), and the log-probability is that of the unclipped sample. The
deterministic action is the clipped mean.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from evorew.ppo.config import PPOConfig

Params = dict

_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu, "elu": jax.nn.elu, "silu": jax.nn.silu}
_LOG_2PI = math.log(2.0 * math.pi)


def init_mlp(key: jax.Array, sizes: Sequence[int], out_gain: float) -> list[dict]:
    """Layers for widths ``sizes = (in, h1, ..., out)``."""
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:], strict=True)):
        gain = out_gain if i == len(sizes) - 2 else math.sqrt(2.0)
        w = jax.nn.initializers.orthogonal(gain)(k, (n_in, n_out), jnp.float32)
        layers.append({"w": w, "b": jnp.zeros((n_out,), jnp.float32)})
    return layers


def mlp(layers: list[dict], x: jax.Array, activation: str) -> jax.Array:
    """Apply an MLP to ``x [..., in]`` -> ``[..., out]`` (no activation after the last layer)."""
    act = _ACT[activation]
    for layer in layers[:-1]:
        x = act(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def init_params(
    key: jax.Array, obs_dim: int, act_dim: int, config: PPOConfig, critic_dim: int = 0
) -> Params:
    """Fresh actor and critic parameters; the critic's input is the observation and the
    ``critic_dim`` values of the critic-only state (:func:`critic_input`)."""
    ka, kc = jax.random.split(key)
    return {
        "actor": {
            "mlp": init_mlp(ka, (obs_dim, *config.actor_hidden, act_dim), 0.01),
            "log_std": jnp.full((act_dim,), config.init_log_std, jnp.float32),
        },
        "critic": {"mlp": init_mlp(kc, (obs_dim + critic_dim, *config.critic_hidden, 1), 1.0)},
    }


def actor(params: Params, obs: jax.Array, activation: str) -> tuple[jax.Array, jax.Array]:
    """Gaussian mean ``[..., A]`` and log-std ``[A]`` for normalised observations ``[..., D]``."""
    return mlp(params["actor"]["mlp"], obs, activation), params["actor"]["log_std"]


def critic_input(obs: jax.Array, critic_obs: jax.Array) -> jax.Array:
    """The critic's input ``[..., D + C]``: the normalised observation ``[..., D]`` and the
    normalised critic-only state ``[..., C]`` (asymmetric actor-critic, Pinto et al., "Asymmetric
    Actor Critic for Image-Based Robot Learning", RSS 2018; C = 0: the symmetric critic)."""
    return jnp.concatenate([obs, critic_obs], axis=-1)


def critic(params: Params, obs: jax.Array, activation: str) -> jax.Array:
    """State value ``[...]`` for the critic's normalised input ``[..., D + C]``
    (:func:`critic_input`)."""
    return mlp(params["critic"]["mlp"], obs, activation)[..., 0]


def log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log density of a diagonal Gaussian, summed over the last axis: ``[..., A]`` -> ``[...]``."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of the diagonal Gaussian (nats), a scalar for ``log_std [A]``."""
    return jnp.sum(log_std + 0.5 * (_LOG_2PI + 1.0))


def sample(key: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """An unclipped sample ``[..., A]``."""
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def correlated_noise(key: jax.Array, z: jax.Array, correlation: float) -> jax.Array:
    """The next step of unit-variance AR(1) noise: ``c * z + sqrt(1 - c^2) * xi``, ``xi``
    standard normal like ``z`` (``c = 0``: white noise, exactly ``xi``)."""
    xi = jax.random.normal(key, z.shape, z.dtype)
    if correlation == 0:
        return xi
    return correlation * z + jnp.sqrt(1.0 - correlation**2) * xi
