"""Intention Sharing (Kim, Park and Sung, ICLR 2021; thesis section 4.4.1), on the DDPG-family
learner.

Each agent imagines its next steps with a learned environment model and a model of the
agents' actions, and shares an attention-weighted encoding of its current and imagined
steps: its intention. As the thesis adapts it (the footnote of section 4.4.1), one step is
imagined and the message of step t is read at step t (table 4.2: not delayed). At step t,
for every agent i (one set of parameters for every agent; `g` makes action vectors of
outputs, the softmax of logits or the tanh of a force, `ActionHead.expected`):

    x^0 = o_i;  for l = 0 .. H - 1:                          H = `imagined_steps` (1)
        (a~^l, a^l_-i) = g(AM(x^l))                           the action model: the agent's own
                                                              intended action, and the others'
        x^{l+1} = x^l + f([x^l, a~^l, a^l_-i])                the environment model
    a~^H = g(AM(x^H))_own
    tau_i = [(x^0, a~^0), ..., (x^H, a~^H)]                   the steps it attends over
    alpha_l = softmax_l((W_k tau_l) . (W_q e_i) / sqrt(d)),  e_i = enc(o_i)
    m_i = tanh(sum_l alpha_l W_v tau_l)                       its message
    a_i = pi([e_i, m_i, m_-i])                                it acts on every agent's message

The two models are auxiliary models (`objectives.Auxiliary`, inside the actor parameters,
which the agents read to act): the action model regresses g(AM(o_i)) on every agent's
current policy at the stored step, g(pi_j) (the targets without gradient), and the
environment model regresses o^{t+1} - o^t on [o_i, a^t], the executed joint action from the
buffer. The actor loss trains the encoder, the attention and pi: the imagined steps are
constants to it, so the gradient of every receiver's action reaches the senders' W_k, W_v
and W_q through the messages of the same step. The critics are MADDPG's.

Decisions where the sources are silent or differ (comm-methods.md section 5):
- **"IS(H = 1)" imagines one step beyond the current one.** The thesis says one step is
  predicted; under the reference code's indexing H = 1 attends over the current step alone
  (a softmax over one element), so H here counts imagined steps (the code's `msg_idx`
  minus one). `imagined_steps` > 1 rolls further with the same models.
- **Same-step messages** (the thesis; the reference code reads the messages of t - 1 and
  its query comes from them). The steps attended over need the agent's action before it
  has heard anyone, so the action model has a row for the agent itself: its intention,
  a message-free prediction of its own policy's action (the reference code's opponent
  model has N heads, one unused). The query comes from the agent's own encoding, since no
  earlier message exists. No state is carried, so replay is plain.
- **The action model** is one MLP of `actor_hidden` from the agent's own observation to
  N action vectors, its own first and the others' in index order (the reference code: a
  2-layer MLP per other agent, of the policy's sizes, on the same input), and it predicts
  actions at the imagined observations too (the reference code feeds it the real o^t at
  every rollout step). Its targets are the current policies' actions (as the reference).
- **The environment model** learns on the executed joint action, not the action model's
  predictions (the reference code's input), so that it models the dynamics and not the
  action model's error; it is an MLP of `model_hidden` (128, 64, 128) predicting the change
  of the observation, learning rate 1e-4 (the reference code's). It learns on every
  transition, terminal ones included: the buffer stores the true last observation, where the
  reference code's, a reset's, is masked out.
- **Sizes**: messages and attention keys of 5 (the reference code's `msg_dim`, `att_dim`);
  W_k, W_v and W_q are matrices without bias (the reference code's). The encoder is the first
  `actor_hidden` layer and pi the rest (64 x 64 in chapter 4).
- **pi reads the messages in the receiver's order** (its own, then the others' in index
  order), since its parameters are shared; the reference code, one network per agent,
  reads them in index order. Inactive agents send zeros.
- The actor parameters depend on N (the action model predicts N agents, pi reads N messages).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from envs.core.environment import is_integer
from marljax import objectives
from marljax.actions import ActionHead
from marljax.algorithms.common import ActorCritic, Critic
from marljax.networks import MLP

ACTION_MODEL = "action_model"
ENVIRONMENT_MODEL = "environment_model"


@dataclasses.dataclass(frozen=True)
class IntentionSharingSettings:
    intention_size: int = 5
    """Intention Sharing: the size of each agent's message."""
    trajectory_key_size: int = 5
    """Intention Sharing: the size of the keys and the query of the attention over the steps."""
    imagined_steps: int = 1
    """Intention Sharing: H, the steps imagined beyond the current one (the thesis's IS(H = 1))."""
    model_hidden: tuple[int, ...] = (128, 64, 128)
    """Intention Sharing: the environment model's hidden layers."""
    model_learning_rate: float = 1e-4
    """Intention Sharing: the learning rate of the environment and action models."""

    def validate(self, config: Any) -> None:
        for name in ("intention_size", "trajectory_key_size", "imagined_steps"):
            value = getattr(self, name)
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not self.model_hidden or any(not is_integer(s) or s < 1 for s in self.model_hidden):
            raise ValueError(f"model_hidden must be a non-empty tuple of positive layer sizes, got {self.model_hidden!r}")
        if not (math.isfinite(self.model_learning_rate) and self.model_learning_rate > 0):
            raise ValueError(f"model_learning_rate must be a finite number > 0, got {self.model_learning_rate!r}")


def receiver_order(n_agents: int) -> np.ndarray:
    """`[N, N]`: row i lists agent i, then the others in index order."""
    return np.array([[i, *(j for j in range(n_agents) if j != i)] for i in range(n_agents)])


def as_received(x: jax.Array) -> jax.Array:
    """Every agent's view of a per-agent array: `[..., N, F] -> [..., N, N, F]`, row i holding
    x_i, then the others' in index order."""
    return x[..., receiver_order(x.shape[-2]), :]


class ActionModel(nn.Module):
    """AM: an agent's observation -> outputs of every agent's action, its own first:
    `[..., D] -> [..., N, A]`."""

    hidden: tuple[int, ...]
    n_agents: int
    action_size: int

    @nn.compact
    def __call__(self, obs):
        out = MLP(self.hidden, self.n_agents * self.action_size)(obs)
        return out.reshape(out.shape[:-1] + (self.n_agents, self.action_size))


class IntentionAgent(nn.Module):
    """The encoder, the attention over the steps and pi: `obs [..., N, D]` and the steps
    `[..., N, H + 1, D + A]` (and `active [..., N]`) -> (logits `[..., N, A]`, the messages
    `[..., N, intention_size]`, the weights `[..., N, H + 1]`)."""

    hidden: tuple[int, ...]
    settings: IntentionSharingSettings
    action_size: int

    @nn.compact
    def __call__(self, obs, steps, active=None, message_noise=0.0, key=None):
        size = self.settings.trajectory_key_size
        encoded = nn.relu(nn.Dense(self.hidden[0], name="encoder")(obs))
        query = nn.Dense(size, use_bias=False, name="query")(encoded)
        keys = nn.Dense(size, use_bias=False, name="key")(steps)
        scores = jnp.einsum("...lk,...k->...l", keys, query) / jnp.sqrt(size)
        weights = jax.nn.softmax(scores, axis=-1)
        values = nn.Dense(self.settings.intention_size, use_bias=False, name="value")(steps)
        messages = jnp.tanh(jnp.einsum("...l,...lv->...v", weights, values))
        if message_noise:  # section 3.6.2: the messages corrupted on their way
            messages = messages + message_noise * jax.random.normal(key, messages.shape, messages.dtype)
        if active is not None:
            messages = jnp.where(active[..., None], messages, 0.0)
        heard = as_received(messages).reshape(messages.shape[:-2] + (messages.shape[-2], -1))
        pi = MLP(self.hidden[1:], self.action_size, name="pi")
        return pi(jnp.concatenate([encoded, heard], axis=-1)), messages, weights


def build(obs_dim: int, action_size: int, config: Any, settings: IntentionSharingSettings) -> ActorCritic:
    head = ActionHead.from_config(config, action_size, config.make_env().continuous)
    agent = IntentionAgent(tuple(config.actor_hidden), settings, action_size)
    environment_model = MLP(settings.model_hidden, obs_dim)
    critic = Critic(config.critic_hidden, config.share_params)

    def action_model(n_agents):
        return ActionModel(tuple(config.actor_hidden), n_agents, action_size)

    def predicted(params, obs):
        """g(AM(obs)): `[..., N, D] -> [..., N, N, A]`, each agent's prediction, its own first."""
        return head.expected(action_model(obs.shape[-2]).apply(params[ACTION_MODEL], obs))

    def next_obs(params, obs, joint_actions):
        """o + f([o, a]) with each agent's joint action `[..., N, N, A]` in its own order."""
        flat = joint_actions.reshape(joint_actions.shape[:-2] + (-1,))
        return obs + environment_model.apply(params[ENVIRONMENT_MODEL], jnp.concatenate([obs, flat], axis=-1))

    def imagined(params, obs):
        """tau: every agent's current and imagined steps, `[..., N, H + 1, D + A]`."""
        steps, x = [], obs
        for _ in range(settings.imagined_steps):
            actions = predicted(params, x)
            steps.append(jnp.concatenate([x, actions[..., 0, :]], axis=-1))
            x = next_obs(params, x, actions)
        steps.append(jnp.concatenate([x, predicted(params, x)[..., 0, :]], axis=-1))
        return jnp.stack(steps, axis=-2)

    def apply(params, obs, masks, key=None, message_noise=0.0):
        return agent.apply(params["agent"], obs, imagined(params, obs), masks.get("active"), message_noise, key)

    def init(key, obs):
        keys = jax.random.split(key, 4)
        n = obs.shape[-2]
        actions = jnp.zeros((n, n, action_size))
        actor = {
            ACTION_MODEL: action_model(n).init(keys[0], obs),
            ENVIRONMENT_MODEL: environment_model.init(keys[1], jnp.concatenate([obs, actions.reshape(n, -1)], axis=-1)),
        }
        actor["agent"] = agent.init(keys[2], obs, imagined(actor, obs))
        return actor, critic.init(keys[3], obs, action_size)

    def action_model_loss(params, replay, key):
        """Mean squared error of g(AM(o_i)) to every agent's current policy, g(pi_j) (no
        gradient to the targets), over the pairs of active agents."""
        targets = as_received(head.expected(jax.lax.stop_gradient(replay.outputs(params))))
        errors = jnp.mean((predicted(params, replay.batch.obs) - targets) ** 2, axis=-1)  # [B, N, N]
        active = replay.active
        weights = jnp.ones_like(errors) if active is None else active[..., :, None] & as_received(active[..., None])[..., 0]
        loss = jnp.sum(errors * weights) / jnp.maximum(jnp.sum(weights), 1.0)
        return loss, {"loss": loss}

    def environment_model_loss(params, replay, key):
        """Mean squared error of the predicted next observation, given the executed joint
        action, over the agents active at the stored step."""
        batch = replay.batch
        errors = jnp.mean((next_obs(params, batch.obs, as_received(batch.action)) - batch.next_obs) ** 2, axis=-1)
        weights = jnp.ones_like(errors) if replay.active is None else replay.active.astype(errors.dtype)
        loss = jnp.sum(errors * weights) / jnp.maximum(jnp.sum(weights), 1.0)
        return loss, {"loss": loss}

    def step(params, obs, carry, masks, key=None, message_noise=0.0):
        return apply(params, obs, masks, key, message_noise)[0], (), carry

    def messages(params, obs, carry, masks, key=None, message_noise=0.0):
        out, sent, weights = apply(params, obs, masks, key, message_noise)
        return out, carry, {"message": sent, "weights": weights}

    return ActorCritic(
        init=init,
        actor_per_agent=False,  # one set of parameters for every agent
        critic_per_agent=not config.share_params,
        step=step,
        policy=lambda params, obs, context, masks: apply(params, obs, masks)[0],
        q=critic.q,
        messages=messages,
        auxiliary=(
            objectives.Auxiliary(ACTION_MODEL, action_model_loss, settings.model_learning_rate),
            objectives.Auxiliary(ENVIRONMENT_MODEL, environment_model_loss, settings.model_learning_rate),
        ),
    )
