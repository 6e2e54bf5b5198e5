"""TarMAC, targeted multi-agent communication (Das et al. 2019; thesis section 4.4.1), on the
DDPG-family learner.

Each agent broadcasts a message of two parts, a signature (key) k_i and a value v_i; a
receiver weighs every sender's value by how well the sender's key matches its own query,
and the messages of step t are read at step t + 1 (table 4.2: delayed). At step t, for
agent i (one set of parameters for every agent):

    e_i = enc(o_i^t)                                          the observation's encoding
    q_i = W_q e_i                                             the query
    alpha_ij = softmax_j(q_i . k_j^{t-1} / sqrt(d_k))         over every sender j, i itself included
    c_i = sum_j alpha_ij v_j^{t-1}                            what agent i receives
    h_i = relu(W_h [e_i, c_i])
    a_i = pi(h_i);  k_i^t = W_k h_i,  v_i^t = W_v h_i         the action and the message it sends

At an episode's first step nothing was sent: the keys and values are zero, so c_i = 0.
The learner replays (o^{t-1}, messages^{t-2}) with each transition and recomputes the
messages of t - 1 with the current parameters (`common.delayed_messages`), so that the
gradient of every receiver's action reaches the senders' W_k, W_v and encoders; messages
replayed as stored constants would train the queries only (comm-methods.md section 2.4).
The critics are MADDPG's (all observations and actions).

Decisions where the sources are silent or differ (comm-methods.md section 2.5):
- **The actor is feed-forward**, as the thesis's other DDPG-family actors: `actor_hidden`
  gives the encoder (all but the last width) and h (the last width), 64 x 64 in chapter 4.
  The paper's GRU policy and the reference code's LSTM carry a hidden state over time;
  here the only state carried is the message, which is what makes TarMAC delayed.
- **Sizes**: keys and queries of 16 and values of 32 (the paper, as quoted), scaled by
  1 / sqrt(d_k) (the paper; the reference code divides by sqrt of its hidden size).
- **One round** of communication per step (the reference code's default `comm_passes`).
- **Self-attention is kept**: the paper found it helps, and the reference code removes
  CommNet's self-mask on purpose. Inactive senders get no weight.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, Critic, delayed_messages


@dataclasses.dataclass(frozen=True)
class TarMACSettings:
    key_size: int = 16
    """TarMAC: the size of the signatures and queries."""
    value_size: int = 32
    """TarMAC: the size of the message values."""

    def validate(self, config: Any) -> None:
        for name in ("key_size", "value_size"):
            value = getattr(self, name)
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def attention(queries: jax.Array, keys: jax.Array, active: jax.Array | None = None) -> jax.Array:
    """alpha_ij = softmax_j(q_i . k_j / sqrt(d_k)) over the active senders j, i included:
    `[..., N, d_k]` twice (and `active [..., N]`) -> `[..., N receivers, N senders]`."""
    scores = jnp.einsum("...ik,...jk->...ij", queries, keys) / jnp.sqrt(queries.shape[-1])
    if active is not None:
        scores = jnp.where(active[..., None, :], scores, -1e30)  # finite: a row with no sender stays a number
    return jax.nn.softmax(scores, axis=-1)


class TarMACAgent(nn.Module):
    """One step of every agent: `obs [..., N, D]` and the messages received (keys `[..., N,
    d_k]`, values `[..., N, d_v]`) -> (logits `[..., N, A]`, the messages sent, the weights
    alpha `[..., N, N]`)."""

    hidden: tuple[int, ...]
    settings: TarMACSettings
    action_size: int

    @nn.compact
    def __call__(self, obs, received, active=None):
        keys, values = received
        encoded = obs
        for width in self.hidden[:-1]:
            encoded = nn.relu(nn.Dense(width)(encoded))
        queries = nn.Dense(self.settings.key_size, name="query")(encoded)
        weights = attention(queries, keys, active)
        heard = jnp.einsum("...ij,...jv->...iv", weights, values)
        h = nn.relu(nn.Dense(self.hidden[-1], name="hidden")(jnp.concatenate([encoded, heard], axis=-1)))
        sent = (nn.Dense(self.settings.key_size, name="key")(h), nn.Dense(self.settings.value_size, name="value")(h))
        return nn.Dense(self.action_size, name="action")(h), sent, weights


def no_messages(settings: TarMACSettings, n_agents: int) -> tuple[jax.Array, jax.Array]:
    return jnp.zeros((n_agents, settings.key_size)), jnp.zeros((n_agents, settings.value_size))


def build(obs_dim: int, action_size: int, config: Any, settings: TarMACSettings) -> ActorCritic:
    agent = TarMACAgent(tuple(config.actor_hidden), settings, action_size)
    critic = Critic(config.critic_hidden, config.share_params)

    def init(key, obs):
        key_actor, key_critic = jax.random.split(key)
        actor = agent.init(key_actor, obs, no_messages(settings, obs.shape[-2]))
        return actor, critic.init(key_critic, obs, action_size)

    def send(params, obs, received, masks):
        return agent.apply(params, obs, received, masks.get("active"))[1]

    def act(params, obs, received, masks):
        return agent.apply(params, obs, received, masks.get("active"))[0]

    return delayed_messages(
        obs_dim,
        init,
        send,
        act,
        lambda n: no_messages(settings, n),
        critic.q,
        actor_per_agent=False,  # one set of parameters for every agent
        critic_per_agent=not config.share_params,
    )


def agent_count_free(config: Any, settings: TarMACSettings) -> bool:
    return True  # shared parameters, no agent ids
