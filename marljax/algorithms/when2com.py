"""When2Com (Liu et al. 2020; thesis section 4.4.1), on the DDPG-family learner.

Every agent matches its query against every agent's key (a fully connected graph, itself
included), and the graph is sparsified by a threshold at execution: an agent hears the
others whose weight survives, and "does not communicate" at a step where none does. At
step t, for every agent i (one set of parameters for every agent):

    e_j = enc(o_j)                                       the value: what agent j shares
    q_i = Q(o_i),  k_j = K(o_j)                          from a trunk of their own
    alpha_ij = softmax_j(k_j . (W q_i))                  "general" (bilinear) attention, j = 1..N
    alpha'_ij = alpha_ij 1[alpha_ij > delta]             at execution (not renormalised)
    z_i = sum_j alpha'_ij e_j;  a_i = pi([e_i, z_i])

The same-step exchange of encodings makes the actor memoryless (table 4.2: not delayed);
the critics are MADDPG's.

Decisions, with their sources (comm-methods.md section 3):
- **Soft weights while training, thresholded at execution** (the reference code: its loss
  sees the soft weights, its `activated` inference keeps alpha > 0.2 without renormalising).
  Here "training" is the loss and the collection of experience (`step`, `policy`), and
  "execution" is how the trained agents are evaluated (`ActorCritic.execute`, `messages`).
  `threshold_in_training=True` thresholds in the loss and the collection too (the mask
  carries no gradient, the kept weights do), which the thesis's wording also allows.
- **delta = 0.2** (`threshold`), hard-coded in the reference code for its 5-agent setting.
  A uniform softmax over N agents gives each 1 / N, so with N >= 5 nothing survives a
  uniform graph.
- **Sizes**: queries and keys of 32 (the reference code's multi-request configuration;
  its 1,024-wide keys are image features); no 1 / sqrt(d) scaling (the reference code
  leaves it out). The value encoder is the first `actor_hidden` layer, pi the rest; the
  key-query trunk one layer of the first width, apart from the value (the reference code
  detaches the two). The reference code's +0.001 on alpha_ii, a tie-break for its
  argmax mode, is left out: a tie at exactly delta has no weight to lose.
- **pi reads the agent's own encoding beside the fused one** (`own_encoding`), as
  comm-methods.md section 3.4 allows: an agent's action in a control task depends on its
  own state, which the mixture z_i holds only with the weight alpha_ii, at any value
  between 0 and 1. The reference code's decoder reads z_i alone (its fused feature map
  replaces a degraded view of the agent's own); `own_encoding=False` is that. Measured on
  Cooperative Navigation with 2 agents (tests/test_learning.py's schedule), pi(z_i) alone
  ended at -47.1 and -33.4 over two seeds, below MADDPG's bar for one of them.
- Inactive agents neither send nor receive: no weight goes to them.

`communication_rate` is the number of other agents an agent hears, on average: the
reference code's bandwidth, the off-diagonal weights that survive.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, Critic, memoryless
from marljax.networks import MLP


@dataclasses.dataclass(frozen=True)
class When2ComSettings:
    match_size: int = 32
    """When2Com: the size of the queries and keys."""
    threshold: float = 0.2
    """When2Com: the weights alpha_ij kept at execution are those above it (0 <= delta < 1)."""
    threshold_in_training: bool = False
    """When2Com: threshold the weights in the loss and the collection too."""
    own_encoding: bool = True
    """When2Com: the action reads the agent's own encoding beside the fused one (False: the
    fused one alone, as the reference code's decoder)."""

    def validate(self, config: Any) -> None:
        if not is_integer(self.match_size) or self.match_size < 1:
            raise ValueError(f"match_size must be an integer >= 1, got {self.match_size!r}")
        if not 0.0 <= self.threshold < 1.0:
            raise ValueError(f"threshold must be in [0, 1), got {self.threshold!r}")


def thresholded(weights: jax.Array, threshold: float) -> jax.Array:
    """alpha'_ij = alpha_ij 1[alpha_ij > delta], not renormalised; the mask has no gradient."""
    return weights * jax.lax.stop_gradient((weights > threshold).astype(weights.dtype))


def communication_rate(weights: jax.Array) -> jax.Array:
    """The mean number of other agents whose weight is non-zero: `[..., N, N] -> []`."""
    n = weights.shape[-1]
    return jnp.mean(jnp.sum((weights > 0) & ~jnp.eye(n, dtype=bool), axis=-1))


class When2ComActor(nn.Module):
    """`obs [..., N, D]` (and `active [..., N]`) -> (logits `[..., N, A]`, the weights alpha
    `[..., N, N]`, soft or thresholded as `threshold` says: None keeps them soft)."""

    hidden: tuple[int, ...]
    settings: When2ComSettings
    action_size: int

    @nn.compact
    def __call__(self, obs, active=None, threshold=None):
        values = nn.relu(nn.Dense(self.hidden[0], name="value")(obs))
        trunk = nn.relu(nn.Dense(self.hidden[0], name="match_trunk")(obs))
        queries = nn.Dense(self.settings.match_size, name="query")(trunk)
        keys = nn.Dense(self.settings.match_size, name="key")(trunk)
        general = nn.Dense(self.settings.match_size, use_bias=False, name="general")(queries)  # W q_i
        scores = jnp.einsum("...jk,...ik->...ij", keys, general)
        if active is not None:
            scores = jnp.where(active[..., None, :], scores, -1e30)
        weights = jax.nn.softmax(scores, axis=-1)
        if threshold is not None:
            weights = thresholded(weights, threshold)
        fused = jnp.einsum("...ij,...jv->...iv", weights, values)
        if self.settings.own_encoding:
            fused = jnp.concatenate([values, fused], axis=-1)
        return MLP(self.hidden[1:], self.action_size, name="pi")(fused), weights


def build(obs_dim: int, action_size: int, config: Any, settings: When2ComSettings) -> ActorCritic:
    actor = When2ComActor(tuple(config.actor_hidden), settings, action_size)
    critic = Critic(config.critic_hidden, config.share_params)
    training = settings.threshold if settings.threshold_in_training else None

    def training_apply(params, obs, masks):
        return actor.apply(params, obs, masks.get("active"), training)[0]

    def execute(params, obs, carry, masks, key=None, message_noise=0.0):
        return actor.apply(params, obs, masks.get("active"), settings.threshold)[0], (), carry

    def messages(params, obs, carry, masks, key=None, message_noise=0.0):
        out, weights = actor.apply(params, obs, masks.get("active"), settings.threshold)
        return out, carry, {"weights": weights}

    return memoryless(
        actor_init=lambda key, obs: actor.init(key, obs),
        actor_apply=training_apply,
        critic_init=lambda key, obs: critic.init(key, obs, action_size),
        q=critic.q,
        actor_per_agent=False,  # one set of parameters for every agent
        critic_per_agent=not config.share_params,
        execute=execute,
        messages=messages,
    )


def agent_count_free(config: Any, settings: When2ComSettings) -> bool:
    return True  # shared parameters, no agent ids
