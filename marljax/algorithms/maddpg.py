"""The MLP family: DDPG, MADDPG (eq. 3.9-3.10) and meta-agent MADDPG (section 3.4.1).

- `ddpg`: independent DDPG. Each critic sees its own observation and action.
- `maddpg`: MADDPG. Each critic sees all observations and actions; each actor its own
  observation.
- `ma_maddpg`: meta-agent MADDPG. As MADDPG, and each actor also sees every agent's
  observation, in training and in execution.
"""

from __future__ import annotations

import functools
from typing import Any

import jax.numpy as jnp

from marljax.algorithms.common import ActorCritic, Critic, everyone, memoryless, with_agent_id
from marljax.networks import AgentMLP


def build(n_agents: int, obs_dim: int, action_size: int, config: Any, actor_sees_all: bool, critic_sees_all: bool) -> ActorCritic:
    shared = config.share_params
    actor = AgentMLP(config.actor_hidden, action_size, n_agents, shared)

    def actor_inputs(obs):
        inputs = everyone(obs) if actor_sees_all else obs
        return with_agent_id(inputs) if shared else inputs

    critic = Critic(n_agents, obs_dim, action_size, config.critic_hidden, shared, critic_sees_all)
    return memoryless(
        actor_init=lambda key: actor.init(key, actor_inputs(jnp.zeros((n_agents, obs_dim)))),
        actor_apply=lambda params, obs: actor.apply(params, actor_inputs(obs)),
        critic_init=critic.init,
        q=critic.q,
        actor_per_agent=not shared,
        critic_per_agent=not shared,
    )


ddpg = functools.partial(build, actor_sees_all=False, critic_sees_all=False)
maddpg = functools.partial(build, actor_sees_all=False, critic_sees_all=True)
ma_maddpg = functools.partial(build, actor_sees_all=True, critic_sees_all=True)
