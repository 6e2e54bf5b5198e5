"""ST-MARL (Wang et al., "STMARL: A Spatio-Temporal Multi-Agent Reinforcement Learning
Approach for Cooperative Traffic Light Control"; thesis section 4.4.1), on the DDPG-family
learner.

A graph over the agents (spatial) and a recurrent network over time (temporal). At step t,
for every agent i (one set of parameters for every agent), in the thesis's order:

    x_i = enc(o_i^t)
    g_i = ||_heads sum_j softmax_j((W_q x_i) . (W_k x_j) / sqrt(d)) W_v x_j     graph attention
    (h_i, c_i)^t = LSTM([x_i, g_i], (h_i, c_i)^{t-1})                          over time
    a_i = pi(h_i^t)

The LSTM state is the carry, zero at an episode's start. What the agents share is read in
the same step (table 4.2: not delayed). The learner replays sequences of `burn_in` + 1
steps and recomputes the carry from the first step's stored state with the current
parameters (`Algorithm.sequence_length`); the gradient of the last step's action reaches
the encoder, the attention and the LSTM (its input and recurrent weights) through that
step, and stops at the carry the burn-in produced, as R2D2's burn-in does (Kapturowski et
al. 2019; `marljax.train`). The critics are MADDPG's.

Decisions where the sources are silent or disagree (comm-methods.md section 4):
- **The order of the two parts** (`order`). The thesis says attention first, its features
  then passed to an LSTM ("graph_then_lstm"); the paper's abstract integrates the history
  with an RNN first and runs the graph network on the temporal features ("lstm_then_graph":
  (h_i, c_i) = LSTM(x_i, .), then g_i attends over the h_j, and a_i = pi([h_i, g_i])). The
  default is the thesis's, because these are the thesis's experiments and its numbers
  are the ones we compare against; the paper's order is the setting.
- **The graph** is fully connected: the particle tasks have no road network to give one.
  Every agent attends to itself too (`self_attention`), inactive agents to nobody.
- **Sizes**: the encoder is `actor_hidden` (64 x 64 in chapter 4) and the LSTM as wide
  as its last layer; 4 heads (the usual graph-attention choice), of width / 4 each. The
  paper's values are not known.
- **The burn-in** (`burn_in`, 4): Formation's and Line's episodes are 50 steps; the stored
  state is at most a few updates old, and 4 steps refresh most of its stale part at 5
  times the forward cost of a single transition's recomputation (the backward pass is
  one step's). `burn_in` 0 starts the trained step from the stored carry as it is.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, Critic
from marljax.networks import LSTMCell

Order = Literal["graph_then_lstm", "lstm_then_graph"]
ORDERS: tuple[str, ...] = typing.get_args(Order)


@dataclasses.dataclass(frozen=True)
class STMARLSettings:
    order: Order = "graph_then_lstm"
    """ST-MARL: graph attention, then the LSTM (the thesis's), or the LSTM first (the paper's)."""
    graph_heads: int = 4
    """ST-MARL: attention heads; they split the encoder's last width."""
    self_attention: bool = True
    """ST-MARL: each agent attends to itself too."""
    burn_in: int = 4
    """ST-MARL: replayed steps before the trained one, over which the LSTM state is recomputed."""

    def validate(self, config: Any) -> None:
        if not is_integer(self.graph_heads) or self.graph_heads < 1 or config.actor_hidden[-1] % self.graph_heads:
            raise ValueError(
                f"graph_heads must be an integer >= 1 that divides the last actor_hidden width {config.actor_hidden[-1]},"
                f" got {self.graph_heads!r}"
            )
        if not is_integer(self.burn_in) or self.burn_in < 0:
            raise ValueError(f"burn_in must be an integer >= 0, got {self.burn_in!r}")


class GraphAttention(nn.Module):
    """g_i = ||_heads sum_j softmax_j(q_i . k_j / sqrt(d)) v_j over the agents: `x [..., N, F]`
    (and `active [..., N]`) -> (`[..., N, F]`, the weights `[..., heads, N, N]`)."""

    heads: int
    self_attention: bool

    @nn.compact
    def __call__(self, x, active=None):
        width = x.shape[-1]
        d = width // self.heads

        def project(name):
            return nn.Dense(width, use_bias=False, name=name)(x).reshape(x.shape[:-1] + (self.heads, d))

        q, k, v = project("query"), project("key"), project("value")
        scores = jnp.einsum("...ihd,...jhd->...hij", q, k) / jnp.sqrt(d)
        n = x.shape[-2]
        allowed = jnp.ones((n, n), bool) if self.self_attention else ~jnp.eye(n, dtype=bool)
        if active is not None:
            allowed = allowed & active[..., None, None, :]
        weights = jax.nn.softmax(jnp.where(allowed, scores, -1e30), axis=-1)  # finite: a lone agent stays a number
        return jnp.einsum("...hij,...jhd->...ihd", weights, v).reshape(x.shape), weights


class STMARLAgent(nn.Module):
    """One step of every agent: `obs [..., N, D]`, the LSTM state ((c, h) `[..., N, H]`) ->
    (logits `[..., N, A]`, the new state, the attention weights `[..., heads, N, N]`)."""

    hidden: tuple[int, ...]
    settings: STMARLSettings
    action_size: int

    @nn.compact
    def __call__(self, obs, carry, active=None):
        cfg = self.settings
        x = obs
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        graph = GraphAttention(cfg.graph_heads, cfg.self_attention, name="graph")
        lstm = LSTMCell(self.hidden[-1], name="lstm")
        if cfg.order == "graph_then_lstm":
            shared, weights = graph(x, active)
            carry, h = lstm(carry, jnp.concatenate([x, shared], axis=-1))
            features = h
        else:
            carry, h = lstm(carry, x)
            shared, weights = graph(h, active)
            features = jnp.concatenate([h, shared], axis=-1)
        return nn.Dense(self.action_size, name="pi")(features), carry, weights


def build(obs_dim: int, action_size: int, config: Any, settings: STMARLSettings) -> ActorCritic:
    agent = STMARLAgent(tuple(config.actor_hidden), settings, action_size)
    critic = Critic(config.critic_hidden, config.share_params)
    width = config.actor_hidden[-1]

    def init_carry(n_agents, masks):
        zeros = jnp.zeros((n_agents, width))
        return zeros, zeros

    def init(key, obs):
        key_actor, key_critic = jax.random.split(key)
        actor = agent.init(key_actor, obs, init_carry(obs.shape[-2], {}))
        return actor, critic.init(key_critic, obs, action_size)

    def step(params, obs, carry, masks, key=None, message_noise=0.0):
        out, carry, _ = agent.apply(params, obs, carry, masks.get("active"))
        return out, (), carry

    def messages(params, obs, carry, masks, key=None, message_noise=0.0):
        out, carry, weights = agent.apply(params, obs, carry, masks.get("active"))
        return out, carry, {"attention": weights}

    return ActorCritic(
        init=init,
        actor_per_agent=False,  # one set of parameters for every agent
        critic_per_agent=not config.share_params,
        step=step,
        policy=None,  # sequence replay recomputes the carry instead
        q=critic.q,
        init_carry=init_carry,
        messages=messages,
    )


def sequence_length(settings: STMARLSettings) -> int:
    return settings.burn_in + 1


def agent_count_free(config: Any, settings: STMARLSettings) -> bool:
    return True  # shared parameters, no agent ids
