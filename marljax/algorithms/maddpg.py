"""The MLP family: DDPG, MADDPG (eq. 3.9-3.10) and meta-agent MADDPG (section 3.4.1).

- `ddpg`: independent DDPG. Each critic sees its own observation and action.
- `maddpg`: MADDPG. Each critic sees all observations and actions; each actor its own
  observation.
- `ma_maddpg`: meta-agent MADDPG. As MADDPG, and each actor also sees every agent's
  observation, in training and in execution.

They have no settings of their own: `actor_hidden`, `critic_hidden` and `share_params` are
the learner's. Their parameters depend on N: per-agent parameters have an agent axis, and
shared ones read a one-hot agent id.
"""

from __future__ import annotations

import functools
from typing import Any

from marljax.algorithms.common import ActorCritic, Critic, everyone, memoryless, with_agent_id
from marljax.networks import AgentMLP


def build(obs_dim: int, action_size: int, config: Any, settings: Any, actor_sees_all: bool, critic_sees_all: bool) -> ActorCritic:
    shared = config.share_params
    actor = AgentMLP(config.actor_hidden, action_size, shared)

    def actor_inputs(obs):
        inputs = everyone(obs) if actor_sees_all else obs
        return with_agent_id(inputs) if shared else inputs

    critic = Critic(config.critic_hidden, shared, critic_sees_all)
    return memoryless(
        actor_init=lambda key, obs: actor.init(key, actor_inputs(obs)),
        actor_apply=lambda params, obs, masks: actor.apply(params, actor_inputs(obs)),
        critic_init=lambda key, obs: critic.init(key, obs, action_size),
        q=critic.q,
        actor_per_agent=not shared,
        critic_per_agent=not shared,
    )


ddpg = functools.partial(build, actor_sees_all=False, critic_sees_all=False)
maddpg = functools.partial(build, actor_sees_all=False, critic_sees_all=True)
ma_maddpg = functools.partial(build, actor_sees_all=True, critic_sees_all=True)
