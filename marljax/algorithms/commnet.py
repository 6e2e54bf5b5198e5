"""CommNet (Sukhbaatar et al. 2016; thesis section 2.6) as the actor, MADDPG critics.

One network with shared parameters acts for every agent. Each agent encodes its
observation into a hidden state h_i; at each of `comm_steps` communication steps it
receives the mean of the other agents' hidden states, c_i = sum_{j != i} h_j / (N - 1),
and updates

    h_i <- tanh(H h_i + C c_i)

so that the hidden states themselves are the messages. The action comes from a
linear layer on the last h_i. Decisions where the thesis is silent: the encoder is the
`actor_hidden` MLP (ReLU; 512, 256), the communication steps keep its last width, 2
steps as in the CommNet paper, no skip connection; with one agent c_i is zero.
Communication happens within a time step, so the learner treats it as a memoryless
actor whose output for agent i depends on every agent's observation.

A one-hot agent id is appended to each observation (`agent_ids`, as chapter 3 ran it), so
that the shared network can tell agents apart; without it the actor's parameters are
independent of N and run with any number of agents (on observations of a fixed size). Where
the environment reports which agents are active, the mean runs over the other active
agents only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, Critic, memoryless, with_agent_id


@dataclasses.dataclass(frozen=True)
class CommNetSettings:
    comm_steps: int = 2
    """CommNet: communication steps per action."""
    agent_ids: bool = True
    """CommNet: append a one-hot agent id to each observation (False: the actor runs with any
    number of agents)."""

    def validate(self, config: Any) -> None:
        if not is_integer(self.comm_steps) or self.comm_steps < 1:
            raise ValueError(f"comm_steps must be an integer >= 1, got {self.comm_steps!r}")


class CommNetActor(nn.Module):
    hidden: Sequence[int]
    comm_steps: int
    out: int

    @nn.compact
    def __call__(self, obs: jax.Array, active: jax.Array | None = None) -> jax.Array:
        """`[..., N, D]` (and `active [..., N]`) -> `[..., N, out]`."""
        h = obs
        for width in self.hidden:
            h = nn.relu(nn.Dense(width)(h))
        n = h.shape[-2]
        for step in range(self.comm_steps):
            if active is None:
                others = (jnp.sum(h, axis=-2, keepdims=True) - h) / max(n - 1, 1)
            else:
                weight = active[..., None].astype(h.dtype)
                count = jnp.sum(weight, axis=-2, keepdims=True) - weight
                others = (jnp.sum(weight * h, axis=-2, keepdims=True) - weight * h) / jnp.maximum(count, 1.0)
            h = jnp.tanh(
                nn.Dense(h.shape[-1], name=f"self_{step}")(h) + nn.Dense(h.shape[-1], use_bias=False, name=f"comm_{step}")(others)
            )
        return nn.Dense(self.out, name="action")(h)


def build(obs_dim: int, action_size: int, config: Any, settings: CommNetSettings) -> ActorCritic:
    actor = CommNetActor(config.actor_hidden, settings.comm_steps, action_size)
    critic = Critic(config.critic_hidden, config.share_params)

    def inputs(obs):
        return with_agent_id(obs) if settings.agent_ids else obs

    return memoryless(
        actor_init=lambda key, obs: actor.init(key, inputs(obs)),
        actor_apply=lambda params, obs, masks: actor.apply(params, inputs(obs), masks.get("active")),
        critic_init=lambda key, obs: critic.init(key, obs, action_size),
        q=critic.q,
        actor_per_agent=False,  # CommNet's parameters are shared
        critic_per_agent=not config.share_params,
    )


def agent_count_free(config: Any, settings: CommNetSettings) -> bool:
    return not settings.agent_ids
