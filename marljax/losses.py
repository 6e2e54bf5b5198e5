"""The learner's losses as pure functions (thesis section 3.2.2, eq. 3.9 and 3.10).

Shapes: B transitions, N agents, A the action width. Every loss is returned per agent
(`[N]`); the learner sums them, and since agent i's parameters enter only agent i's
loss, the gradient of the sum is each agent's own gradient.

`active` (`[B, N]` bool, where the environment reports it) leaves out the agents that no
longer act: an inactive agent's transitions give no TD error and no policy gradient, each
agent's loss is its mean over the transitions in which it acts, and no value is bootstrapped
from an agent that is inactive in the next state (it gets reward 0 to the episode's end).
`None` (environments without the mask) is the plain mean over the minibatch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def agent_mean(x: jax.Array, active: jax.Array | None) -> jax.Array:
    """Each agent's mean over the minibatch `[B, N] -> [N]`, over its active transitions only."""
    if active is None:
        return jnp.mean(x, axis=0)
    weight = active.astype(x.dtype)
    return jnp.sum(weight * x, axis=0) / jnp.maximum(jnp.sum(weight, axis=0), 1.0)


def td_target(
    reward: jax.Array, terminated: jax.Array, next_q: jax.Array, gamma: jax.Array, next_active: jax.Array | None = None
) -> jax.Array:
    """Eq. 3.10: y_i = r_i + gamma Q'_i(x', a'), not bootstrapped through a terminal state
    (a time limit is not terminal) nor for an agent inactive in x'. `reward`, `next_q`
    `[B, N]`, `terminated` `[B]`, `next_active` `[B, N]`."""
    keep = (1.0 - terminated.astype(next_q.dtype))[:, None]
    if next_active is not None:
        keep = keep * next_active.astype(next_q.dtype)
    return jax.lax.stop_gradient(reward + gamma * keep * next_q)


def critic_loss(q: jax.Array, target: jax.Array, active: jax.Array | None = None) -> jax.Array:
    """Eq. 3.10: the mean squared TD error of each agent's critic, `[N]`."""
    return agent_mean((q - target) ** 2, active)


def same_joint_action(actions: jax.Array) -> jax.Array:
    """`[B, N, A] -> [B, N, N, A]`: every agent's critic evaluates the same joint action."""
    return jnp.broadcast_to(actions[:, None], (actions.shape[0], actions.shape[1]) + actions.shape[1:])


def own_action_replaced(buffer_actions: jax.Array, policy_actions: jax.Array) -> jax.Array:
    """Eq. 3.9's joint actions `[B, N, N, A]`: for agent i's critic, agent i's action from its
    policy and every other agent's from the buffer."""
    own = jnp.eye(buffer_actions.shape[1], dtype=buffer_actions.dtype)[:, :, None]  # [N critic, N actor, 1]
    return own * policy_actions[:, None] + (1.0 - own) * buffer_actions[:, None]


def actor_loss(q: jax.Array, out: jax.Array, actor_reg: jax.Array, active: jax.Array | None = None) -> jax.Array:
    """Eq. 3.9 as a loss: -Q_i at agent i's policy action, plus `actor_reg` times the mean
    squared actor output (openai/maddpg), `[N]`. `q` `[B, N]`, `out` `[B, N, A]`."""
    if active is None:
        return -jnp.mean(q, axis=0) + actor_reg * jnp.mean(out**2, axis=(0, 2))
    return -agent_mean(q, active) + actor_reg * agent_mean(jnp.mean(out**2, axis=-1), active)


# --- the soft actor-critic of MAAC (section 2.4) ------------------------------------------
def sample_one_hot(key: jax.Array, logits: jax.Array) -> jax.Array:
    """One-hot samples of the categorical policies, without gradient, `[..., A]`."""
    sample = jax.random.categorical(key, jax.lax.stop_gradient(logits))
    return jax.nn.one_hot(sample, logits.shape[-1], dtype=logits.dtype)


def log_prob(logits: jax.Array, one_hot: jax.Array) -> jax.Array:
    """log pi(a | o) of one-hot actions, `[..., A] -> [...]`."""
    return jnp.sum(one_hot * jax.nn.log_softmax(logits), axis=-1)


def soft_actor_loss(
    logits: jax.Array,
    actions: jax.Array,
    q_all: jax.Array,
    entropy_coef: jax.Array,
    actor_reg: jax.Array,
    active: jax.Array | None = None,
) -> jax.Array:
    """MAAC's policy loss per agent `[N]`: -log pi(a_i) times the advantage over the
    counterfactual baseline b_i = sum_a pi(a) Q_i(o, a, a_-i), with the entropy bonus
    -alpha log pi(a_i); plus `actor_reg` times the mean squared logits. `logits`,
    `actions`, `q_all` `[B, N, A]` (actions sampled from the policies)."""
    log_pi = jax.nn.log_softmax(logits)
    baseline = jnp.sum(jnp.exp(log_pi) * q_all, axis=-1)
    taken = jnp.sum(actions * log_pi, axis=-1)
    advantage = jax.lax.stop_gradient(jnp.sum(actions * q_all, axis=-1) - baseline - entropy_coef * taken)
    if active is None:
        return -jnp.mean(taken * advantage, axis=0) + actor_reg * jnp.mean(logits**2, axis=(0, 2))
    return -agent_mean(taken * advantage, active) + actor_reg * agent_mean(jnp.mean(logits**2, axis=-1), active)
