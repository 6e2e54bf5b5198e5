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
the policies are the MADDPG actors (`actor_hidden`). Where the environment reports which
agents are active, a critic attends to the other active agents only.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, memoryless, own_actions
from marljax.networks import AgentMLP


@dataclasses.dataclass(frozen=True)
class MAACSettings:
    attention_heads: int = 4
    """MAAC: attention heads of the critics (must divide critic_hidden[-1])."""
    entropy_coef: float = 0.01
    """MAAC: weight alpha of the entropy term of the soft actor-critic."""

    def validate(self, config: Any) -> None:
        if not is_integer(self.attention_heads) or self.attention_heads < 1:
            raise ValueError(f"attention_heads must be an integer >= 1, got {self.attention_heads!r}")
        if not self.entropy_coef >= 0:
            raise ValueError(f"entropy_coef must be >= 0, got {self.entropy_coef}")
        if config.share_params:
            raise ValueError(
                "share_params has no effect on maac (one actor per agent; the attention critic is shared by design):"
                " leave it False"
            )
        if config.critic_hidden[-1] % self.attention_heads:
            raise ValueError(
                f"attention_heads ({self.attention_heads}) must divide the last critic layer ({config.critic_hidden[-1]})"
            )


class AttentionCritic(nn.Module):
    action_size: int
    width: int
    heads: int

    @nn.compact
    def __call__(self, obs: jax.Array, joint_actions: jax.Array, active: jax.Array | None = None) -> jax.Array:
        """`obs [..., N, D]`, `joint_actions [..., N, N, A]` (row i: what critic i sees), `active
        [..., N]` -> `[..., N, A]`: each agent's value of each of its own actions."""
        n, width, heads = obs.shape[-2], self.width, self.heads
        state = nn.relu(AgentMLP((), width)(obs))  # s_i [..., N, W]
        others_obs = jnp.broadcast_to(obs[..., None, :, :], obs.shape[:-2] + (n,) + obs.shape[-2:])
        pairs = jnp.concatenate([others_obs, joint_actions], axis=-1)  # [..., N critic, N other, D + A]
        # e_j with agent j's encoder, for every critic row: the agent axis is the second to last.
        embedding = nn.relu(AgentMLP((), width)(pairs))  # [..., N, N, W]

        d = width // heads
        query = nn.Dense(width, use_bias=False, name="query")(state).reshape(state.shape[:-1] + (heads, d))
        key = nn.Dense(width, use_bias=False, name="key")(embedding).reshape(embedding.shape[:-1] + (heads, d))
        value = nn.relu(nn.Dense(width, name="value")(embedding)).reshape(embedding.shape[:-1] + (heads, d))
        logits = jnp.einsum("...ihd,...ijhd->...ijh", query, key) / jnp.sqrt(d)
        others = ~jnp.eye(n, dtype=bool)[..., None]  # [N, N, 1]: a critic attends to the other agents
        if active is not None:
            others = others & active[..., None, :, None]  # ... that act
        # A finite floor, not -inf: a critic with no one to attend to (one agent, or every other
        # inactive) gets zero weights and finite gradients; elsewhere exp() makes it exactly 0.
        weights = jax.nn.softmax(jnp.where(others, logits, -1e30), axis=-2)
        weights = jnp.where(others, weights, 0.0)
        attended = jnp.einsum("...ijh,...ijhd->...ihd", weights, value).reshape(state.shape)
        return AgentMLP((width,), self.action_size)(jnp.concatenate([state, attended], axis=-1))


def build(obs_dim: int, action_size: int, config: Any, settings: MAACSettings) -> ActorCritic:
    actor = AgentMLP(config.actor_hidden, action_size)
    critic = AttentionCritic(action_size, config.critic_hidden[-1], settings.attention_heads)

    def q_all(params, obs, joint_actions, masks):
        return critic.apply(params, obs, joint_actions, masks.get("active"))

    def q(params, obs, joint_actions, masks):
        return jnp.sum(own_actions(joint_actions) * q_all(params, obs, joint_actions, masks), axis=-1)

    def critic_init(key, obs):
        n = obs.shape[-2]
        return critic.init(key, obs, jnp.zeros((n, n, action_size)))

    return memoryless(
        actor_init=actor.init,
        actor_apply=lambda params, obs, masks: actor.apply(params, obs),
        critic_init=critic_init,
        q=q,
        actor_per_agent=True,
        critic_per_agent=False,  # the attention is shared: one optimiser for all critics
        q_all=q_all,
    )
