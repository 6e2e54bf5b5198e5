"""What the learner minimises: each algorithm's objective, as pure functions.

An `Objective` gives the critics' TD targets and the actors' losses; the learner
(`marljax.train`) fits every critic to its target by the mean squared TD error (eq. 3.10,
over the agents that act), steps the actors on their loss, then steps each auxiliary loss
of the networks (`ActorCritic.auxiliary`: models inside the actor parameters with losses and
optimisers of their own, such as Intention Sharing's environment and action models) and
moves the targets.

The losses see a minibatch as a `Replay`: the trained transitions and two functions that
recompute the actors' outputs with given parameters, at the stored observation and at the
next one, from whatever the algorithm stores (its context, or a burn-in over a replayed
sequence; `marljax.train` builds them). Losses never read a network's internals.

- `DETERMINISTIC`, the DDPG family (eq. 3.9-3.10): y_i = r_i + gamma Q'_i(o', mu'(o')), and
  agent i's actor ascends Q_i at its own relaxed action with the other agents' actions from
  the buffer.
- `SOFT`, MAAC's soft actor-critic (section 2.4): the target policies' sampled next actions
  minus alpha log pi', and the policy gradient against the counterfactual baseline.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax

from marljax import losses


@dataclasses.dataclass(frozen=True)
class Replay:
    """A minibatch as the losses see it."""

    batch: Any
    """The trained transitions (`marljax.train.Transition`, leaves `[B, ...]`)."""
    outputs: Callable[[Any], jax.Array]
    """`actor_params -> [B, N, A]`: the actors' outputs at `batch.obs`, recomputed differentiably."""
    next_outputs: Callable[[Any], jax.Array]
    """`actor_params -> [B, N, A]`: their outputs at `batch.next_obs`, from the carry the step left."""
    masks: dict
    """The masks of `batch.obs` (`{}` where the environment reports none)."""
    next_masks: dict
    """The masks of `batch.next_obs`."""

    @property
    def active(self) -> jax.Array | None:
        return self.masks.get("active")

    @property
    def next_active(self) -> jax.Array | None:
        return self.next_masks.get("active")


@dataclasses.dataclass(frozen=True)
class Auxiliary:
    """A model trained beside the actors on a loss of its own, with its own optimiser.

    Its parameters are `actor_params[name]` (the actor parameters are then a dict, which the
    algorithm's `init` fills): the actors may read the model to act, as Intention Sharing's
    agents imagine their next step with their environment model, and a saved actor holds
    everything the agents need. The actor loss does not train it (the actor optimiser
    steps the other entries), this loss does, and the targets average it with the rest."""

    name: str
    loss: Callable[[Any, Replay, jax.Array], tuple[jax.Array, dict]]
    """`(actor_params, replay, key) -> (scalar loss, metrics)`, differentiated with respect to
    `actor_params[name]` only; a target computed by actors that read the model stops its
    gradient (`jax.lax.stop_gradient`)."""
    learning_rate: float
    per_agent: bool = False
    """Whether its parameters carry a leading agent axis (one optimiser per agent)."""


def split_models(models: tuple[Auxiliary, ...], actor_params: Any) -> tuple[Any, dict]:
    """(the actors' own parameters, {name: each auxiliary model's}); with no models, the
    actor parameters as they are."""
    if not models:
        return actor_params, {}
    names = {model.name for model in models}
    return {k: v for k, v in actor_params.items() if k not in names}, {k: actor_params[k] for k in names}


def join_models(own: Any, models: dict) -> Any:
    """`split_models` undone."""
    return {**own, **models} if models else own


@dataclasses.dataclass(frozen=True)
class Objective:
    name: str
    critic_target: Callable[..., jax.Array]
    """`(networks, head, replay, target_actor, target_critic, key, hparams) -> y [B, N]`."""
    actor_loss: Callable[..., jax.Array]
    """`(networks, head, replay, actor_params, critic_params, key, hparams) -> per agent [N]`."""


def critic_loss(networks: Any, replay: Replay, critic: Any, target: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Eq. 3.10 for every critic at the stored joint action: (per agent `[N]`, the Q values)."""
    batch = replay.batch
    q = networks.q_same(critic, batch.obs, batch.action, replay.masks)
    return losses.critic_loss(q, target, replay.active), q


def deterministic_target(networks, head, replay, target_actor, target_critic, key, hparams):
    """Eq. 3.10's y_i, the target actors acting in the next state from the carry the step
    left (MD-MADDPG: the memory after every agent's write)."""
    batch = replay.batch
    next_actions = head.relaxed(key, replay.next_outputs(target_actor))
    next_q = networks.q_same(target_critic, batch.next_obs, next_actions, replay.next_masks)
    return losses.td_target(batch.reward, batch.terminated, next_q, hparams.gamma, replay.next_active)


def deterministic_actor_loss(networks, head, replay, actor, critic, key, hparams):
    """Eq. 3.9: agent i's action from its policy (recomputed at the stored step), the others'
    from the buffer, through agent i's critic."""
    batch = replay.batch
    out = replay.outputs(actor)
    q = networks.q_own_replaced(critic, batch.obs, batch.action, head.relaxed(key, out), replay.masks)
    return losses.actor_loss(q, out, hparams.actor_reg, replay.active)


def soft_target(networks, head, replay, target_actor, target_critic, key, hparams):
    """MAAC's y_i: the target policies' sampled next actions, minus alpha log pi'."""
    batch = replay.batch
    logits = replay.next_outputs(target_actor)
    next_actions = losses.sample_one_hot(key, logits)
    next_q = networks.q_same(target_critic, batch.next_obs, next_actions, replay.next_masks)
    soft_q = next_q - hparams.entropy_coef * losses.log_prob(logits, next_actions)
    return losses.td_target(batch.reward, batch.terminated, soft_q, hparams.gamma, replay.next_active)


def soft_actor_loss(networks, head, replay, actor, critic, key, hparams):
    """MAAC's policy gradient with the counterfactual baseline, every agent's action sampled
    from its current policy."""
    batch = replay.batch
    logits = replay.outputs(actor)
    actions = losses.sample_one_hot(key, logits)
    q_all = networks.q_all(critic, batch.obs, losses.same_joint_action(actions), replay.masks)
    return losses.soft_actor_loss(logits, actions, q_all, hparams.entropy_coef, hparams.actor_reg, replay.active)


DETERMINISTIC = Objective("deterministic", deterministic_target, deterministic_actor_loss)
SOFT = Objective("soft", soft_target, soft_actor_loss)
