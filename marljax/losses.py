"""The learner's losses as pure functions (thesis section 3.2.2, eq. 3.9 and 3.10).

Shapes: B transitions, N agents, A the action width. Every loss is returned per agent
(`[N]`); the learner sums them, and since agent i's parameters enter only agent i's
loss, the gradient of the sum is each agent's own gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def td_target(reward: jax.Array, terminated: jax.Array, next_q: jax.Array, gamma: jax.Array) -> jax.Array:
    """Eq. 3.10: y_i = r_i + gamma Q'_i(x', a'), not bootstrapped through a terminal state
    (a time limit is not terminal). `reward`, `next_q` `[B, N]`, `terminated` `[B]`."""
    keep = 1.0 - terminated.astype(next_q.dtype)
    return jax.lax.stop_gradient(reward + gamma * keep[:, None] * next_q)


def critic_loss(q: jax.Array, target: jax.Array) -> jax.Array:
    """Eq. 3.10: the mean squared TD error of each agent's critic, `[N]`."""
    return jnp.mean((q - target) ** 2, axis=0)


def same_joint_action(actions: jax.Array) -> jax.Array:
    """`[B, N, A] -> [B, N, N, A]`: every agent's critic evaluates the same joint action."""
    return jnp.broadcast_to(actions[:, None], (actions.shape[0], actions.shape[1]) + actions.shape[1:])


def own_action_replaced(buffer_actions: jax.Array, policy_actions: jax.Array) -> jax.Array:
    """Eq. 3.9's joint actions `[B, N, N, A]`: for agent i's critic, agent i's action from its
    policy and every other agent's from the buffer."""
    own = jnp.eye(buffer_actions.shape[1], dtype=buffer_actions.dtype)[:, :, None]  # [N critic, N actor, 1]
    return own * policy_actions[:, None] + (1.0 - own) * buffer_actions[:, None]


def actor_loss(q: jax.Array, out: jax.Array, actor_reg: jax.Array) -> jax.Array:
    """Eq. 3.9 as a loss: -Q_i at agent i's policy action, plus `actor_reg` times the mean
    squared actor output (openai/maddpg), `[N]`. `q` `[B, N]`, `out` `[B, N, A]`."""
    return -jnp.mean(q, axis=0) + actor_reg * jnp.mean(out**2, axis=(0, 2))
