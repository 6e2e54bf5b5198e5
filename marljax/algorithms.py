"""The algorithms on the one learner, as actor and critic networks over the agent axis.

An algorithm is what its actors and critics see; the learner (`marljax.train`) is
the same for all. The networks come as an `ActorCritic` of pure functions:

    actor_params, critic_params = networks.init(key)
    out = networks.policy(actor_params, obs)          # [..., N, D] -> [..., N, A]
    q = networks.q(critic_params, obs, joint_actions)  # joint_actions [..., N, N, A] -> [..., N]

`joint_actions[..., i, :, :]` is the joint action that agent i's critic evaluates: the
same for every agent for the TD target, and with agent i's own action replaced by its
policy's for agent i's policy gradient (eq. 3.9). Communication methods plug in here
as other actors or critics, without a new training loop.

- `ddpg`: independent DDPG. Each critic sees its own observation and action.
- `maddpg`: MADDPG (eq. 3.9-3.10). Each critic sees all observations and actions;
  each actor its own observation.
- `ma_maddpg`: meta-agent MADDPG (section 3.4.1). As MADDPG, and each actor also
  sees every agent's observation, in training and in execution.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from marljax.networks import AgentMLP


@dataclasses.dataclass(frozen=True)
class ActorCritic:
    """An algorithm's networks as pure functions over the whole agent axis."""

    init: Callable[[jax.Array], tuple[Any, Any]]
    policy: Callable[[Any, jax.Array], jax.Array]
    q: Callable[[Any, jax.Array, jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class Algorithm:
    name: str
    summary: str
    actor_sees_all: bool
    critic_sees_all: bool
    action_kinds: tuple[str, ...] = ("discrete", "continuous")

    def networks(self, n_agents: int, obs_dim: int, action_size: int, config: Any) -> ActorCritic:
        """MLP actors and critics fed what this algorithm lets them see."""
        shared = config.share_params
        actor = AgentMLP(config.actor_hidden, action_size, n_agents, shared)
        critic = AgentMLP(config.critic_hidden, 1, n_agents, shared)

        def actor_inputs(obs):
            inputs = everyone(obs) if self.actor_sees_all else obs
            return with_agent_id(inputs) if shared else inputs

        def critic_inputs(obs, joint_actions):
            if self.critic_sees_all:
                flat = joint_actions.reshape(joint_actions.shape[:-2] + (-1,))  # [..., N, N * A]
                inputs = jnp.concatenate([everyone(obs), flat], axis=-1)
            else:
                own = jnp.moveaxis(jnp.diagonal(joint_actions, axis1=-3, axis2=-2), -1, -2)  # [..., N, A]
                inputs = jnp.concatenate([obs, own], axis=-1)
            return with_agent_id(inputs) if shared else inputs

        def init(key):
            key_actor, key_critic = jax.random.split(key)
            obs = jnp.zeros((n_agents, obs_dim))
            joint = jnp.zeros((n_agents, n_agents, action_size))
            return actor.init(key_actor, actor_inputs(obs)), critic.init(key_critic, critic_inputs(obs, joint))

        return ActorCritic(
            init=init,
            policy=lambda params, obs: actor.apply(params, actor_inputs(obs)),
            q=lambda params, obs, joint_actions: critic.apply(params, critic_inputs(obs, joint_actions))[..., 0],
        )


def everyone(obs: jax.Array) -> jax.Array:
    """Every agent's row holds all observations: `[..., N, D] -> [..., N, N * D]`."""
    flat = obs.reshape(obs.shape[:-2] + (1, -1))
    return jnp.broadcast_to(flat, obs.shape[:-1] + (flat.shape[-1],))


def with_agent_id(inputs: jax.Array) -> jax.Array:
    """Appends a one-hot agent index, so that shared parameters can tell agents apart."""
    n = inputs.shape[-2]
    return jnp.concatenate([inputs, jnp.broadcast_to(jnp.eye(n, dtype=inputs.dtype), inputs.shape[:-1] + (n,))], axis=-1)


ALGORITHMS: dict[str, Algorithm] = {
    algorithm.name: algorithm
    for algorithm in (
        Algorithm("ddpg", "independent DDPG: each critic sees its own observation and action", False, False),
        Algorithm("maddpg", "MADDPG: centralised critics see all observations and actions (eq. 3.9-3.10)", False, True),
        Algorithm("ma_maddpg", "meta-agent MADDPG: as MADDPG, and each actor sees all observations", True, True),
    )
}


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; available: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]
