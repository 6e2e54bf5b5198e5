"""What every algorithm provides to the learner, and the pieces they share.

An algorithm is a choice of actor and critic networks; the learner (`marljax.train`) is
the same for all. The networks come as an `ActorCritic` of pure functions:

    actor_params, critic_params = networks.init(key)
    out, context, carry = networks.step(actor_params, obs, carry, key)  # one environment step, [N, D]
    out = networks.policy(actor_params, obs, context)                 # [..., N, D] -> [..., N, A]
    q = networks.q(critic_params, obs, joint_actions)                 # [..., N, N, A] -> [..., N]

`step` is how the agents act in an environment (collection and execution): `carry` is
what they keep between steps (MD-MADDPG's memory; `()` for the others) and `context`
what the learner stores with the transition so that `policy` can recompute the
actions of that step in a minibatch (the memory each agent read; `()` for the others).
`joint_actions[..., i, :, :]` is the joint action that agent i's critic evaluates: the
same for every agent for the TD target, and with agent i's own action replaced by its
policy's for agent i's policy gradient (eq. 3.9).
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
    actor_per_agent: bool
    """Whether the actor parameters carry a leading agent axis (one optimiser per agent)."""
    critic_per_agent: bool
    """Whether the critic parameters do."""
    step: Callable[..., tuple[jax.Array, Any, Any]]
    policy: Callable[[Any, jax.Array, Any], jax.Array]
    q: Callable[[Any, jax.Array, jax.Array], jax.Array]
    init_carry: Callable[[], Any] = tuple
    q_all: Callable[[Any, jax.Array, jax.Array], jax.Array] | None = None
    """`(critic_params, obs, joint_actions) -> [..., N, A]`: each agent's value of each of its
    own actions (MAAC's baseline needs it)."""
    messages: Callable[..., dict] | None = None
    """`(actor_params, obs, carry) -> {name: [N, size]}`: what the agents communicated in
    a step, for the analysis of section 3.5 (None where they do not communicate)."""


@dataclasses.dataclass(frozen=True)
class Algorithm:
    name: str
    summary: str
    build: Callable[[int, int, int, Any], ActorCritic]
    """`(n_agents, obs_dim, action_size, config) -> ActorCritic`."""
    action_kinds: tuple[str, ...] = ("discrete", "continuous")
    corruptible: bool = False
    """Whether its messages can be corrupted at evaluation (`message_noise`)."""
    objective: str = "deterministic"
    """"deterministic" (eq. 3.9-3.10) or "soft" (MAAC); the learner's losses for it."""


def everyone(obs: jax.Array) -> jax.Array:
    """Every agent's row holds all observations: `[..., N, D] -> [..., N, N * D]`."""
    flat = obs.reshape(obs.shape[:-2] + (1, -1))
    return jnp.broadcast_to(flat, obs.shape[:-1] + (flat.shape[-1],))


def with_agent_id(inputs: jax.Array) -> jax.Array:
    """Appends a one-hot agent index, so that shared parameters can tell agents apart."""
    n = inputs.shape[-2]
    return jnp.concatenate([inputs, jnp.broadcast_to(jnp.eye(n, dtype=inputs.dtype), inputs.shape[:-1] + (n,))], axis=-1)


@dataclasses.dataclass(frozen=True)
class Critic:
    """MLP critics, one per agent (or shared), fed all observations and actions
    (centralised, eq. 3.9-3.10) or only their agent's own."""

    n_agents: int
    obs_dim: int
    action_size: int
    hidden: tuple[int, ...]
    shared: bool
    sees_all: bool = True

    @property
    def module(self) -> AgentMLP:
        return AgentMLP(self.hidden, 1, self.n_agents, self.shared)

    def inputs(self, obs: jax.Array, joint_actions: jax.Array) -> jax.Array:
        if self.sees_all:
            flat = joint_actions.reshape(joint_actions.shape[:-2] + (-1,))  # [..., N, N * A]
            inputs = jnp.concatenate([everyone(obs), flat], axis=-1)
        else:
            own = jnp.moveaxis(jnp.diagonal(joint_actions, axis1=-3, axis2=-2), -1, -2)  # [..., N, A]
            inputs = jnp.concatenate([obs, own], axis=-1)
        return with_agent_id(inputs) if self.shared else inputs

    def init(self, key: jax.Array) -> Any:
        obs = jnp.zeros((self.n_agents, self.obs_dim))
        joint = jnp.zeros((self.n_agents, self.n_agents, self.action_size))
        return self.module.init(key, self.inputs(obs, joint))

    def q(self, params: Any, obs: jax.Array, joint_actions: jax.Array) -> jax.Array:
        return self.module.apply(params, self.inputs(obs, joint_actions))[..., 0]


def memoryless(
    actor_init: Callable[[jax.Array], Any],
    actor_apply: Callable[[Any, jax.Array], jax.Array],
    critic_init: Callable[[jax.Array], Any],
    q: Callable[[Any, jax.Array, jax.Array], jax.Array],
    actor_per_agent: bool,
    critic_per_agent: bool,
    **extra: Any,
) -> ActorCritic:
    """An `ActorCritic` whose actors act on the current observations alone."""

    def init(key):
        key_actor, key_critic = jax.random.split(key)
        return actor_init(key_actor), critic_init(key_critic)

    return ActorCritic(
        init=init,
        actor_per_agent=actor_per_agent,
        critic_per_agent=critic_per_agent,
        step=lambda params, obs, carry, key=None, message_noise=0.0: (actor_apply(params, obs), (), carry),
        policy=lambda params, obs, context: actor_apply(params, obs),
        q=q,
        **extra,
    )
