"""Small algorithms and an environment that exercise the learner's contracts the chapter 3
algorithms do not use: delayed messages recomputed in the loss, an auxiliary model with its
own loss, sequence replay with a burn-in, and per-agent masks. The tests register them
(`register`) so that the conformance suite runs them like any registered algorithm.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.navigation import CooperativeNavigation
from marljax import algorithms, objectives
from marljax.algorithms.common import ActorCritic, Critic, delayed_messages
from marljax.networks import MLP

MESSAGE = 3


class Sender(nn.Module):
    @nn.compact
    def __call__(self, obs, received):
        return jnp.tanh(nn.Dense(MESSAGE, name="message")(jnp.concatenate([obs, received], -1)))


def _mean_of_active(messages, masks):
    """What each agent hears: the mean message of the active agents `[N, M]`."""
    active = masks.get("active")
    weight = jnp.ones(messages.shape[:-1], messages.dtype) if active is None else active.astype(messages.dtype)
    mean = jnp.sum(weight[..., None] * messages, -2, keepdims=True) / jnp.maximum(jnp.sum(weight, -1)[..., None, None], 1.0)
    return jnp.broadcast_to(mean, messages.shape)


def build_delayed(obs_dim: int, action_size: int, config: Any, settings: Any) -> ActorCritic:
    """Shared sender and actor: each agent broadcasts a message from its observation and what
    it heard, and acts on its observation and the mean message of the previous step. An
    auxiliary model predicts each agent's next observation."""
    sender, actor, critic = Sender(), MLP(config.actor_hidden, action_size), Critic(config.critic_hidden, False)
    model = MLP((8,), obs_dim)

    def init(key, obs):
        keys = jax.random.split(key, 4)
        n = obs.shape[-2]
        received = jnp.zeros((n, MESSAGE))
        params = {
            "sender": sender.init(keys[0], obs, received),
            "actor": actor.init(keys[1], jnp.concatenate([obs, received], -1)),
            "model": model.init(keys[3], jnp.concatenate([obs, jnp.zeros(obs.shape[:-1] + (action_size,))], -1)),
        }
        return params, critic.init(keys[2], obs, action_size)

    def send(params, obs, messages, masks):
        return sender.apply(params["sender"], obs, _mean_of_active(messages, masks))

    def act(params, obs, messages, masks):
        return actor.apply(params["actor"], jnp.concatenate([obs, _mean_of_active(messages, masks)], -1))

    def model_loss(params, replay, key):
        batch = replay.batch
        predicted = batch.obs + model.apply(params["model"], jnp.concatenate([batch.obs, batch.action], -1))
        loss = jnp.mean((predicted - batch.next_obs) ** 2)
        return loss, {"loss": loss}

    auxiliary = objectives.Auxiliary("model", model_loss, learning_rate=1e-3)
    return delayed_messages(
        obs_dim,
        init,
        send,
        act,
        lambda n: jnp.zeros((n, MESSAGE)),
        critic.q,
        actor_per_agent=False,
        critic_per_agent=True,
        auxiliary=(auxiliary,),
    )


@dataclasses.dataclass(frozen=True)
class RecurrentSettings:
    burn_in: int = 2
    """Steps replayed before the trained one."""


def build_recurrent(obs_dim: int, action_size: int, config: Any, settings: RecurrentSettings) -> ActorCritic:
    """A shared GRU actor: its carry is the hidden state, replayed by sequences."""
    width = 8
    cell, head, critic = nn.GRUCell(width), nn.Dense(action_size), Critic(config.critic_hidden, False)

    def init(key, obs):
        keys = jax.random.split(key, 3)
        carry = jnp.zeros((obs.shape[-2], width))
        params = {"cell": cell.init(keys[0], carry, obs), "head": head.init(keys[1], carry)}
        return params, critic.init(keys[2], obs, action_size)

    def step(params, obs, carry, masks, key=None, message_noise=0.0):
        carry, h = cell.apply(params["cell"], carry, obs)
        return head.apply(params["head"], h), (), carry

    return ActorCritic(
        init=init,
        step=step,
        policy=None,  # sequence replay recomputes the carry instead
        q=critic.q,
        actor_per_agent=False,
        critic_per_agent=True,
        init_carry=lambda n, masks: jnp.zeros((n, width)),
    )


DELAYED = algorithms.Algorithm(
    "toy_delayed",
    "test only: delayed messages and an auxiliary model",
    build_delayed,
    objectives.DETERMINISTIC,
    agent_count_free=lambda config, settings: True,
)
RECURRENT = algorithms.Algorithm(
    "toy_recurrent",
    "test only: a GRU actor replayed by sequences",
    build_recurrent,
    objectives.DETERMINISTIC,
    agent_count_free=lambda config, settings: True,
    sequence_length=lambda settings: RecurrentSettings().burn_in + 1,
)
TOYS = {algorithm.name: algorithm for algorithm in (DELAYED, RECURRENT)}


@dataclasses.dataclass(frozen=True)
class FadingCN(CooperativeNavigation):
    """Cooperative Navigation in which agent i stops acting after 3 (i + 1) steps: it reports
    the `active` mask, and an inactive agent gets reward 0 (as the drones will)."""

    name = "fading_cn"
    masks = ("active",)

    def masks_of(self, state, params=None):
        deadline = 3 * (jnp.arange(self.n_agents) + 1).reshape((self.n_agents,) + (1,) * state.time.ndim)
        return {"active": state.time < deadline}

    def step_env(self, key, state, actions, params):
        obs, state, reward, terminated, info = super().step_env(key, state, actions, params)
        active = self.masks_of(state)["active"]
        return obs, state, jnp.where(active, reward, 0.0), terminated, {**info, "active": active}


def register(monkeypatch) -> None:
    """Adds the toy algorithms and environment to the registries for one test."""
    for name, algorithm in TOYS.items():
        monkeypatch.setitem(algorithms.ALGORITHMS, name, algorithm)
    from envs import registry

    monkeypatch.setitem(registry._REGISTRY, FadingCN.name, FadingCN)
