"""MAAC (Iqbal and Sha 2019; thesis section 2.4): attention critics, soft actor-critic.

Agent i's critic embeds its own observation, s_i = relu(W_s o_i), and every other
agent's observation and action, e_j = relu(W_e [o_j, a_j]). Attention heads shared by
all critics let agent i select what to take from the others,

    alpha_ij = softmax_{j != i}((W_q s_i) . (W_k e_j) / sqrt(d)),  x_i = sum_j alpha_ij relu(W_v e_j),

and its head gives a value for each of its own actions, Q_i(o, ., a_-i) = f_i([s_i, x_i]).
Training is the soft actor-critic of MAAC, on the same learner (`marljax.train`, the
"soft" objective): the TD target is y_i = r_i + gamma (Q'_i(o', a') - alpha log pi'_i(a'_i | o'_i))
with a' sampled from the target policies, and the policy gradient weights
grad log pi_i(a_i | o_i) by the advantage against the counterfactual baseline
b_i = sum_a pi_i(a | o_i) Q_i(o, a, a_-i) (all actions sampled from the current
policies), minus alpha log pi_i. Discrete actions only: the baseline sums over agent
i's actions, so MAAC is NA on Waterworld (table 3.1).

Decisions: embeddings and heads are `critic_hidden[-1]` wide (256) with
`attention_heads` heads (4, as MAAC); encoders and heads have per-agent parameters,
the attention is shared; `entropy_coef` alpha = 0.01 (MAAC's reward scale of 100);
the policies are the MADDPG actors (`actor_hidden`).
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from marljax.algorithms.common import ActorCritic, memoryless
from marljax.networks import AgentMLP


class AttentionCritic(nn.Module):
    n_agents: int
    action_size: int
    width: int
    heads: int

    @nn.compact
    def __call__(self, obs: jax.Array, joint_actions: jax.Array) -> jax.Array:
        """`obs [..., N, D]`, `joint_actions [..., N, N, A]` (row i: what critic i sees)
        -> `[..., N, A]`: each agent's value of each of its own actions."""
        n, width, heads = self.n_agents, self.width, self.heads
        if width % heads:
            raise ValueError(f"the critic width ({width}) must be a multiple of attention_heads ({heads})")
        state = nn.relu(AgentMLP((), width, n)(obs))  # s_i [..., N, W]
        others_obs = jnp.broadcast_to(obs[..., None, :, :], obs.shape[:-2] + (n,) + obs.shape[-2:])
        pairs = jnp.concatenate([others_obs, joint_actions], axis=-1)  # [..., N critic, N other, D + A]
        # e_j with agent j's encoder, for every critic row: the agent axis is the second to last.
        embedding = nn.relu(AgentMLP((), width, n)(pairs))  # [..., N, N, W]

        d = width // heads
        query = nn.Dense(width, use_bias=False, name="query")(state).reshape(state.shape[:-1] + (heads, d))
        key = nn.Dense(width, use_bias=False, name="key")(embedding).reshape(embedding.shape[:-1] + (heads, d))
        value = nn.relu(nn.Dense(width, name="value")(embedding)).reshape(embedding.shape[:-1] + (heads, d))
        logits = jnp.einsum("...ihd,...ijhd->...ijh", query, key) / jnp.sqrt(d)
        others = ~jnp.eye(n, dtype=bool)[..., None]  # [N, N, 1]: a critic attends to the other agents
        weights = jax.nn.softmax(jnp.where(others, logits, -jnp.inf), axis=-2)
        weights = jnp.where(others, weights, 0.0)  # one agent: nothing to attend to
        attended = jnp.einsum("...ijh,...ijhd->...ihd", weights, value).reshape(state.shape)
        return AgentMLP((width,), self.action_size, n)(jnp.concatenate([state, attended], axis=-1))


def build(n_agents: int, obs_dim: int, action_size: int, config: Any) -> ActorCritic:
    actor = AgentMLP(config.actor_hidden, action_size, n_agents)
    critic = AttentionCritic(n_agents, action_size, config.critic_hidden[-1], config.attention_heads)

    obs = jnp.zeros((n_agents, obs_dim))

    def q(params, obs, joint_actions):
        own = jnp.moveaxis(jnp.diagonal(joint_actions, axis1=-3, axis2=-2), -1, -2)  # [..., N, A]
        return jnp.sum(own * critic.apply(params, obs, joint_actions), axis=-1)

    return memoryless(
        actor_init=lambda key: actor.init(key, obs),
        actor_apply=actor.apply,
        critic_init=lambda key: critic.init(key, obs, jnp.zeros((n_agents, n_agents, action_size))),
        q=q,
        actor_per_agent=True,
        critic_per_agent=False,  # the attention is shared: one optimiser for all critics
        q_all=critic.apply,
    )
