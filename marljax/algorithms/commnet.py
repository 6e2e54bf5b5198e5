"""CommNet (Sukhbaatar et al. 2016; thesis section 2.6) as the actor, MADDPG critics.

One network with shared parameters acts for every agent (a one-hot agent id is
appended to each observation). Each agent encodes its observation into a hidden state
h_i; at each of `comm_steps` communication steps it receives the mean of the other
agents' hidden states, c_i = sum_{j != i} h_j / (N - 1), and updates

    h_i <- tanh(H h_i + C c_i)

so that the hidden states themselves are the messages. The action comes from a
linear layer on the last h_i. Decisions where the thesis is silent: the encoder is the
`actor_hidden` MLP (ReLU; 512, 256), the communication steps keep its last width, 2
steps as in the CommNet paper, no skip connection; with one agent c_i is zero.
Communication happens within a time step, so the learner treats it as a memoryless
actor whose output for agent i depends on every agent's observation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from marljax.algorithms.common import ActorCritic, Critic, memoryless, with_agent_id


class CommNetActor(nn.Module):
    hidden: Sequence[int]
    comm_steps: int
    out: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        """`[..., N, D] -> [..., N, out]`."""
        h = obs
        for width in self.hidden:
            h = nn.relu(nn.Dense(width)(h))
        n = h.shape[-2]
        for step in range(self.comm_steps):
            others = (jnp.sum(h, axis=-2, keepdims=True) - h) / max(n - 1, 1)
            h = jnp.tanh(
                nn.Dense(h.shape[-1], name=f"self_{step}")(h) + nn.Dense(h.shape[-1], use_bias=False, name=f"comm_{step}")(others)
            )
        return nn.Dense(self.out, name="action")(h)


def build(n_agents: int, obs_dim: int, action_size: int, config: Any) -> ActorCritic:
    actor = CommNetActor(config.actor_hidden, config.comm_steps, action_size)
    critic = Critic(n_agents, obs_dim, action_size, config.critic_hidden, config.share_params)
    return memoryless(
        actor_init=lambda key: actor.init(key, with_agent_id(jnp.zeros((n_agents, obs_dim)))),
        actor_apply=lambda params, obs: actor.apply(params, with_agent_id(obs)),
        critic_init=critic.init,
        q=critic.q,
        actor_per_agent=False,  # CommNet's parameters are shared
        critic_per_agent=not config.share_params,
    )
