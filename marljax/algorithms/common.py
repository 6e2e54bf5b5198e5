"""What every algorithm provides to the learner, and the pieces they share.

An algorithm is a choice of networks, of its own settings and of an objective; the learner
(`marljax.train`) is the same for all. The networks come as an `ActorCritic` of pure
functions over the whole agent axis. The number of agents N is read from the arrays, never
given when the networks are built:

    actor_params, critic_params = networks.init(key, obs)       # obs [N, D]: one environment's
    out, context, carry = networks.step(actor_params, obs, carry, masks, key)  # one step, [N, D]
    out = networks.policy(actor_params, obs, context, masks)      # [..., N, D] -> [..., N, A]
    q = networks.q(critic_params, obs, joint_actions, masks)       # [..., N, N, A] -> [..., N]

`step` is how the agents act in an environment (collection and execution): `carry` is what
they keep between steps (`networks.init_carry(n_agents, masks)` at an episode's start; MD-MADDPG's
memory, `()` for memoryless agents) and `context` what the learner stores with the
transition so that `policy` can recompute, with the current parameters and differentiably,
the actions of that step in a minibatch. `joint_actions[..., i, :, :]` is the joint action
that agent i's critic evaluates: the same for every agent for the TD target, and with agent
i's own action replaced by its policy's for agent i's policy gradient (eq. 3.9).

`masks` holds the per-agent masks of the observation the environment reports (`envs`:
`"active"` `[..., N]` bool, agents still acting; `"visible"` `[..., N, E]`), and is `{}` for
environments that report none. Networks that let agents attend to or exchange messages with
each other leave inactive agents out; the learner leaves them out of the losses.

What an agent received from the others at an earlier step (a delayed message, used one step
later) must be recomputed from stored inputs inside `policy`, or the message heads get no
gradient: `delayed_messages` builds that contract once (the messages of step t - 1 are
recomputed from the stored observation of t - 1 and the messages of t - 2). Recurrent
agents whose carry cannot be recomputed from one stored step instead replay sequences
(an integer `Algorithm.sequence_length`): the learner stores the carry each step started from and
recomputes it over a burn-in window with the current parameters (`marljax.train`).

Which algorithm replays what: every chapter 3 algorithm replays single transitions (MD-MADDPG
stores the memory each agent read); TarMAC uses `delayed_messages`; Intention Sharing,
whose messages are read in the step they are sent, single transitions; ST-MARL, whose LSTM
carries over time, sequences.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from marljax.losses import own_action_replaced, same_joint_action
from marljax.networks import AgentMLP

Masks = dict  # name -> array; {} where the environment reports none


@dataclasses.dataclass(frozen=True)
class ActorCritic:
    """An algorithm's networks as pure functions over the whole agent axis."""

    init: Callable[[jax.Array, jax.Array], tuple[Any, Any]]
    """`(key, obs [N, D]) -> (actor_params, critic_params)`: N from the observation."""
    actor_per_agent: bool
    """Whether the actor parameters carry a leading agent axis (one optimiser per agent)."""
    critic_per_agent: bool
    """Whether the critic parameters do."""
    step: Callable[..., tuple[jax.Array, Any, Any]]
    """`(actor_params, obs [N, D], carry, masks, key=None, message_noise=0.0) -> (out, context, carry)`."""
    policy: Callable[[Any, jax.Array, Any, Masks], jax.Array]
    q: Callable[[Any, jax.Array, jax.Array, Masks], jax.Array]
    init_carry: Callable[[int, Masks], Any] = lambda n_agents, masks: ()
    """`(n_agents, masks) -> carry` of one environment at an episode's start (the masks of its
    first observation, `{}` where the environment reports none)."""
    q_all: Callable[[Any, jax.Array, jax.Array, Masks], jax.Array] | None = None
    """`(critic_params, obs, joint_actions, masks) -> [..., N, A]`: each agent's value of each
    of its own actions (MAAC's baseline needs it)."""
    messages: Callable[..., tuple[jax.Array, Any, dict]] | None = None
    """`(actor_params, obs, carry, masks, key=None, message_noise=0.0) -> (out, carry, {name:
    [N, size]})`: `step` that also returns what the agents communicated, for the analysis of
    section 3.5 (None where they do not communicate)."""
    auxiliary: tuple = ()
    """Models inside the actor parameters (`actor_params[name]`, which the actors may read)
    trained on losses of their own (`marljax.objectives.Auxiliary`)."""
    q_shared: Callable[[Any, jax.Array, jax.Array, Masks], jax.Array] | None = None
    """`(critic_params, obs, actions [..., N, A], masks) -> [..., N]`: every agent's value of one
    joint action, where that is cheaper than `q` of it repeated per agent (one critic shared by
    all, as CDC's); None computes it through `q`."""
    execute: Callable[..., tuple[jax.Array, Any, Any]] | None = None
    """`step` as the trained agents execute (evaluation, `messages`), where it differs from how
    they act while training (When2Com thresholds its attention only at execution); None:
    `step`."""
    q_replaced: Callable[[Any, jax.Array, jax.Array, jax.Array, Masks], jax.Array] | None = None
    """`(critic_params, obs, buffer_actions [..., N, A], policy_actions [..., N, A], masks) ->
    [..., N]`: agent i's value with its own action from `policy_actions` and the others' from
    `buffer_actions` (eq. 3.9), where that is cheaper than `q` of the N joint actions (CDC's
    LSTM shares the prefix the rows have in common); None computes it through `q`."""

    def execution_step(self, *args, **kwargs) -> tuple[jax.Array, Any, Any]:
        """`step` at execution: `execute` where the algorithm has one."""
        return (self.execute or self.step)(*args, **kwargs)

    def q_same(self, params: Any, obs: jax.Array, actions: jax.Array, masks: Masks) -> jax.Array:
        """Every agent's critic at the same joint action `[B, N, A]` (the TD target, the critic
        loss): `[B, N]`."""
        if self.q_shared is not None:
            return self.q_shared(params, obs, actions, masks)
        return self.q(params, obs, same_joint_action(actions), masks)

    def q_own_replaced(
        self, params: Any, obs: jax.Array, buffer_actions: jax.Array, policy_actions: jax.Array, masks: Masks
    ) -> jax.Array:
        """Agent i's critic with agent i's action from its policy, the others' from the buffer
        (eq. 3.9, the deterministic policy gradient): `[B, N]`."""
        if self.q_replaced is not None:
            return self.q_replaced(params, obs, buffer_actions, policy_actions, masks)
        return self.q(params, obs, own_action_replaced(buffer_actions, policy_actions), masks)


@dataclasses.dataclass(frozen=True)
class NoSettings:
    """An algorithm without settings of its own."""


@dataclasses.dataclass(frozen=True)
class Communication:
    """How an algorithm's agents share information (the columns of thesis tables 4.2 and
    5.2), each field as this code does it; None where the question does not apply (no
    exchange at all, or no messages to target or delay). Definitions, as tables 4.2 and 5.2
    are read here (section 4.4.1, 5.3):

    - `explicit`: the agents send something computed for the purpose (a message, an
      encoding, a hidden state, a memory); implicit: the others' information reaches an
      agent only through a centralised critic in training.
    - `targeted`: a message reaches a selected subset of the agents, the rest getting a
      weight of exactly zero; soft weights that are all positive are not.
    - `aggregation`: how an agent combines what the others share.
    - `graph_based`: the agents are the nodes of a graph the method builds and uses.
    - `delayed`: what is sent at step t is read at step t + 1.
    """

    explicit: bool | None = None
    targeted: bool | None = None
    aggregation: str | None = None
    graph_based: bool = False
    delayed: bool | None = None


CENTRALISED_CRITIC = Communication(explicit=False, aggregation="observation and action concatenation (critic)")


@dataclasses.dataclass(frozen=True)
class Algorithm:
    name: str
    summary: str
    build: Callable[[int, int, Any, Any], ActorCritic]
    """`(obs_dim, action_size, config, settings) -> ActorCritic`: `config` is the learner's
    `TrainConfig` (network sizes, `share_params`), `settings` this algorithm's own."""
    objective: Any
    """Its losses (`marljax.objectives.Objective`), which the learner runs."""
    settings: type = NoSettings
    """Its own settings (a frozen dataclass with a `validate(config)` method where values can
    be wrong): `TrainConfig.<name>`, validated only when this algorithm runs."""
    action_kinds: tuple[str, ...] = ("discrete", "continuous")
    corruptible: bool = False
    """Whether its messages can be corrupted at evaluation (`message_noise`)."""
    agent_count_free: Callable[[Any, Any], bool] = lambda config, settings: False
    """`(config, settings) -> bool`: whether the trained actor parameters are independent of
    the number of agents, so that they run with any N (shared parameters that read N from
    the arrays, and no agent ids)."""
    communication: Communication = Communication()
    """How its agents share information (tables 4.2 and 5.2 are written from it)."""
    sequence_length: Callable[[Any], int | None] = lambda settings: None
    """`settings -> None` replays single transitions; `-> L` (an integer >= 1) replays
    sequences of L steps, the carry recomputed over the first L - 1 (the burn-in, without
    gradient; L = 1 starts from the stored carry)."""


def everyone(obs: jax.Array) -> jax.Array:
    """Every agent's row holds all observations: `[..., N, D] -> [..., N, N * D]`."""
    flat = obs.reshape(obs.shape[:-2] + (1, -1))
    return jnp.broadcast_to(flat, obs.shape[:-1] + (flat.shape[-1],))


def with_agent_id(inputs: jax.Array) -> jax.Array:
    """Appends a one-hot agent index, so that shared parameters can tell agents apart (which
    ties the parameters to N: only algorithms that ask for it)."""
    n = inputs.shape[-2]
    return jnp.concatenate([inputs, jnp.broadcast_to(jnp.eye(n, dtype=inputs.dtype), inputs.shape[:-1] + (n,))], axis=-1)


def own_actions(joint_actions: jax.Array) -> jax.Array:
    """Each critic's own agent's action: `[..., N, N, A] -> [..., N, A]`."""
    return jnp.moveaxis(jnp.diagonal(joint_actions, axis1=-3, axis2=-2), -1, -2)


@dataclasses.dataclass(frozen=True)
class Critic:
    """MLP critics, one per agent (or shared), fed all observations and actions
    (centralised, eq. 3.9-3.10) or only their agent's own."""

    hidden: tuple[int, ...]
    shared: bool
    sees_all: bool = True

    @property
    def module(self) -> AgentMLP:
        return AgentMLP(self.hidden, 1, self.shared)

    def inputs(self, obs: jax.Array, joint_actions: jax.Array) -> jax.Array:
        if self.sees_all:
            flat = joint_actions.reshape(joint_actions.shape[:-2] + (-1,))  # [..., N, N * A]
            inputs = jnp.concatenate([everyone(obs), flat], axis=-1)
        else:
            inputs = jnp.concatenate([obs, own_actions(joint_actions)], axis=-1)
        return with_agent_id(inputs) if self.shared else inputs

    def init(self, key: jax.Array, obs: jax.Array, action_size: int) -> Any:
        n = obs.shape[-2]
        return self.module.init(key, self.inputs(obs, jnp.zeros((n, n, action_size))))

    def q(self, params: Any, obs: jax.Array, joint_actions: jax.Array, masks: Masks = None) -> jax.Array:
        return self.module.apply(params, self.inputs(obs, joint_actions))[..., 0]


def memoryless(
    actor_init: Callable[[jax.Array, jax.Array], Any],
    actor_apply: Callable[[Any, jax.Array, Masks], jax.Array],
    critic_init: Callable[[jax.Array, jax.Array], Any],
    q: Callable[[Any, jax.Array, jax.Array, Masks], jax.Array],
    actor_per_agent: bool,
    critic_per_agent: bool,
    **extra: Any,
) -> ActorCritic:
    """An `ActorCritic` whose actors act on the current observations (and masks) alone."""

    def init(key, obs):
        key_actor, key_critic = jax.random.split(key)
        return actor_init(key_actor, obs), critic_init(key_critic, obs)

    return ActorCritic(
        init=init,
        actor_per_agent=actor_per_agent,
        critic_per_agent=critic_per_agent,
        step=lambda params, obs, carry, masks, key=None, message_noise=0.0: (actor_apply(params, obs, masks), (), carry),
        policy=lambda params, obs, context, masks: actor_apply(params, obs, masks),
        q=q,
        **extra,
    )


def delayed_messages(
    obs_dim: int,
    init: Callable[[jax.Array, jax.Array], tuple[Any, Any]],
    send: Callable[[Any, jax.Array, Any, Masks], Any],
    act: Callable[[Any, jax.Array, Any, Masks], jax.Array],
    no_messages: Callable[[int], Any],
    q: Callable[[Any, jax.Array, jax.Array, Masks], jax.Array],
    actor_per_agent: bool,
    critic_per_agent: bool,
    **extra: Any,
) -> ActorCritic:
    """An `ActorCritic` whose agents act on the messages sent at the previous step.

    `send(params, obs_t, messages_{t-1}, masks) -> messages_t` is what the agents broadcast
    after seeing step t (it may read what they received, as TarMAC's recurrent version and
    the reference code's Intention Sharing do), and `act(params, obs_t, messages_{t-1}, masks) -> out` how
    they act on what they received. The carry is (obs_{t-1}, messages_{t-2}) and the masks of
    t - 1, so that `policy` recomputes messages_{t-1} with the current parameters: the
    gradient of every receiver's action reaches the senders' message heads (Intention
    Sharing's reference code stores o^{t-1} and m^{t-2} for this). At an episode's start the
    first step receives `no_messages(n_agents)`.
    """

    def received(params, carry, masks):
        previous_obs, earlier_messages, previous_masks, started = carry
        messages = send(params, previous_obs, earlier_messages, previous_masks)
        return jax.tree.map(lambda m, none: jnp.where(started, m, none), messages, earlier_messages)

    def step(params, obs, carry, masks, key=None, message_noise=0.0):
        messages = received(params, carry, masks)
        if message_noise:
            leaves, tree = jax.tree.flatten(messages)
            keys = jax.random.split(key, len(leaves))
            noisy = [m + message_noise * jax.random.normal(k, m.shape, m.dtype) for m, k in zip(leaves, keys)]
            messages = jax.tree.unflatten(tree, noisy)
        return act(params, obs, messages, masks), carry, (obs, messages, masks, jnp.ones((), bool))

    def policy(params, obs, context, masks):
        # vmap over any batch axes: the carry's leaves are those of one environment.
        def one(p, o, c, m):
            return act(p, o, received(p, c, m), m)

        batch_axes = obs.ndim - 2
        for _ in range(batch_axes):
            one = jax.vmap(one, in_axes=(None, 0, 0, 0))
        return one(params, obs, context, masks)

    def init_carry(n_agents, masks):
        # Nothing was sent before the first step: `started` is False, so it receives no_messages.
        return jnp.zeros((n_agents, obs_dim)), no_messages(n_agents), masks, jnp.zeros((), bool)

    return ActorCritic(
        init=init,
        actor_per_agent=actor_per_agent,
        critic_per_agent=critic_per_agent,
        step=step,
        policy=policy,
        q=q,
        init_carry=init_carry,
        **extra,
    )
