"""CDC, connectivity-driven communication (thesis chapter 4, eq. 4.1-4.11, Algorithm 2).

The agents are the nodes of a graph learned from their observations. At every step, for
every pair (u, v):

    c_uv = phi_c(o_u, o_v)                    eq. 4.1, the pair's local message
    s_uv = sigmoid(phi_s(c_uv))               eq. 4.2, the edge weight
    H*   = the stable heat kernel of S        eq. 4.3-4.5 (`heat_kernel.stable_heat_kernel`)
    m_u  = sum_v H*_uv c_uv                   eq. 4.6, the message agent u acts on
    a_u  = phi_pi(m_u)                        eq. 4.7

with one set of parameters for every agent (section 4.3.2), so the same parameters run
with any N. One critic reads the agents' (o_i, a_i) as a sequence (eq. 4.10):
z_i = LSTM([o_i, a_i], z_{i-1}) over i = 1..N in index order, Q = phi_Q(z_N), a linear
head. Training is the learner's deterministic policy gradient (`objectives.DETERMINISTIC`,
Algorithm 2): the TD target from the target networks' actions a'_k = mu'(m'_k) on the next
observations, and agent i's policy gradient through the critic with its own action from
the policy and the others' from the buffer (eq. 4.11; Gumbel-Softmax for the discrete
actions, the learner's action head). Section 4.3.2's sizes are the defaults: phi_c, phi_s
and phi_pi have two hidden layers of 64 (`cdc_hidden`), the messages 64 numbers
(`message_size`), the LSTM 64 units (`lstm_size`); the learner's `actor_hidden` and
`critic_hidden` are chapter 3's MLPs and CDC does not read them. The optimisers, discount,
buffer, batch, schedule and tau are the learner's defaults, which are section 4.3.2's.

CDC exchanges observations at execution: c_uv needs o_v. Section 4.1's "each agent makes
autonomous decisions using only their own information" cannot hold with eq. 4.1; the
pairwise exchange is CDC's communication channel.

Decisions where the thesis is silent (settings of `CDCSettings`):
- **The grid** (`grid_step`, `grid_points`): p_k = 0.05 k, k = 1..300, i.e. (0, 15].
  Algorithm 2's "for p = 1 to P" read as integer times puts every entry near its
  stationary value (near-uniform averaging); the fine grid keeps most of an agent's own
  message and weights the others selectively (comm-methods.md section 1.3 measured both).
  `grid_step=1` is the literal reading.
- **Symmetry** (`symmetric`): eq. 4.1-4.2 say c_uv = c_vu and s_uv = s_vu, but an MLP on
  [o_u, o_v] is ordered; c_uv is the mean of phi_c(o_u, o_v) and phi_c(o_v, o_u), so S is
  symmetric and so is the heat kernel. `symmetric=False` keeps the ordered pairs (a
  directed graph: the "expm" heat kernel method only).
- **Self-pairs** (`self_pairs`): eq. 4.6 sums over every v in V, and eq. 4.7 acts on the
  message alone, so an agent's own observation reaches its action through c_uu; kept.
- **One critic** (`shared_critic`): section 4.2.5 has "a single, centralised critic";
  Algorithm 2 lists Q_theta_1..Q_theta_N with per-agent rewards r_i. The swarm tasks give
  every agent the same reward, where the two coincide; one shared LSTM is the default,
  `shared_critic=False` gives each agent its own. Where rewards are per agent (the drones),
  the shared value fits the mean of the active agents' targets; with one critic per drone
  CDC stayed as far below the other methods there (experiments/chapter5/README.md), so the
  default stays.
- **The done mask**: the thesis writes y = r + gamma Q' with no mask. A success step of
  Formation and Line ends the episode (a true terminal state), so the learner does not
  bootstrap through it, as for every algorithm; reaching the step limit is not terminal.
- **The heat kernel's route** (`heat_kernel_method`): "taylor" (default), powers of one
  step kernel E = expm(-dp L^) summed as a fixed Taylor series; "expm", the same with
  `jax.scipy.linalg.expm` (directed graphs too); "eigh", the eigen-form (eq. 4.4) with the
  Daleckii-Krein derivative. All three equal `scipy.linalg.expm` (tested); `heat_kernel.py`
  says why "eigh" is not the default (XLA's CPU runtime wedged on it in training).

Ablations of section 4.6 (figure 4.10), as settings of the same algorithm:
- `aggregation`: "heat_kernel" (CDC); "softmax", H*_uv replaced by softmax_v of
  phi_s(c_uv) (the edge logits); "mean", m_u the mean of c_uv over the other agents (the
  global average); "nearest", the mean over the `neighbours` (2) nearest other agents,
  by the positions in the observations (entries 2:4, after the velocity, in every MPE
  task here); "none", a_u = phi_pi(o_u): no communication, which with the LSTM critic is
  figure 4.10's "MADDPG with an LSTM critic".
- `cdc_critic`: "lstm" (eq. 4.10) or "mlp", MADDPG's centralised MLP critics of `cdc_hidden`.
Inactive agents (environments with an `active` mask) neither send nor receive: their
edges are 0, and the LSTM critic passes over them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from envs.core.environment import is_integer
from marljax.algorithms import heat_kernel
from marljax.algorithms.common import ActorCritic, Critic, memoryless
from marljax.networks import MLP, LSTMCell

POSITION = slice(2, 4)  # where an MPE observation holds the agent's own position (after its velocity)
AGGREGATIONS = ("heat_kernel", "softmax", "mean", "nearest", "none")


@dataclasses.dataclass(frozen=True)
class CDCSettings:
    aggregation: Literal["heat_kernel", "softmax", "mean", "nearest", "none"] = "heat_kernel"
    """CDC: how messages are weighted (eq. 4.6): the heat kernel, or an ablation of section 4.6."""
    cdc_critic: Literal["lstm", "mlp"] = "lstm"
    """CDC: the LSTM critic over the agents (eq. 4.10) or MADDPG's MLP critics (section 4.6)."""
    shared_critic: bool = True
    """CDC: one critic for all agents (section 4.2.5); False gives each its own (Algorithm 2)."""
    heat_threshold: float = 0.05
    """CDC: eq. 4.5's threshold on the heat kernel's relative change (table 4.5's s)."""
    grid_step: float = 0.05
    """CDC: the step of the diffusion-time grid p_k = k grid_step."""
    grid_points: int = 300
    """CDC: the grid's number of points P."""
    heat_kernel_method: Literal["taylor", "expm", "eigh"] = "taylor"
    """CDC: the heat kernel by powers of a step kernel (a Taylor series, or expm), or the eigen-form (equal values)."""
    symmetric: bool = True
    """CDC: c_uv = c_vu (the mean over both orders), so that the graph is undirected."""
    self_pairs: bool = True
    """CDC: keep the pairs (u, u), through which an agent's own observation reaches its action."""
    message_size: int = 64
    """CDC: size of the pair messages c_uv."""
    cdc_hidden: tuple[int, ...] = (64, 64)
    """CDC: hidden layers of phi_c, phi_s, phi_pi (and of the MLP critic ablation)."""
    lstm_size: int = 64
    """CDC: units of the LSTM critic."""
    neighbours: int = 2
    """CDC: agents averaged by the "nearest" ablation."""

    def validate(self, config: Any) -> None:
        for name in ("grid_points", "message_size", "lstm_size", "neighbours"):
            value = getattr(self, name)
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.grid_points < 2:
            raise ValueError(f"grid_points must be >= 2 (eq. 4.5 compares consecutive points), got {self.grid_points}")
        if not self.grid_step > 0:
            raise ValueError(f"grid_step must be > 0, got {self.grid_step}")
        if not self.heat_threshold > 0:
            raise ValueError(f"heat_threshold must be > 0, got {self.heat_threshold}")
        if not self.cdc_hidden or any(not is_integer(h) or h < 1 for h in self.cdc_hidden):
            raise ValueError(f"cdc_hidden must be a non-empty tuple of positive layer sizes, got {self.cdc_hidden!r}")
        if not self.symmetric and self.aggregation == "heat_kernel" and self.heat_kernel_method != "expm":
            raise ValueError("symmetric=False makes a directed graph: its heat kernel needs heat_kernel_method='expm'")


class CDCActor(nn.Module):
    """Eq. 4.1-4.7 for all agents: `obs [..., N, D]` (and `active [..., N]`) -> (logits
    `[..., N, A]`, the weights H* of eq. 4.6 `[..., N, N]`, the edge weights S `[..., N, N]`)."""

    settings: CDCSettings
    action_size: int

    @nn.compact
    def __call__(self, obs: jax.Array, active: jax.Array | None = None):
        cfg, n = self.settings, obs.shape[-2]
        selector = MLP(cfg.cdc_hidden, self.action_size, name="phi_pi")  # eq. 4.7
        if cfg.aggregation == "none":
            zeros = jnp.zeros(obs.shape[:-1] + (n,), obs.dtype)
            return selector(obs), zeros, zeros
        receivers = jnp.broadcast_to(obs[..., :, None, :], obs.shape[:-1] + obs.shape[-2:])  # o_u at [u, v]
        senders = jnp.swapaxes(receivers, -2, -3)  # o_v at [u, v]
        pair_encoder = MLP(cfg.cdc_hidden, cfg.message_size, name="phi_c")  # eq. 4.1
        messages = pair_encoder(jnp.concatenate([receivers, senders], axis=-1))  # c_uv [..., N, N, C]
        edge_encoder = MLP(cfg.cdc_hidden, 1, name="phi_s")  # eq. 4.2, before the sigmoid
        if cfg.symmetric:
            messages = 0.5 * (messages + jnp.swapaxes(messages, -2, -3))
            # s_uv = s_vu: phi_s runs on the N (N + 1) / 2 unordered pairs only.
            first, second = np.triu_indices(n)
            pair_of = np.zeros((n, n), int)
            pair_of[first, second] = pair_of[second, first] = np.arange(first.size)
            logits = edge_encoder(messages[..., first, second, :])[..., 0][..., pair_of]
        else:
            logits = edge_encoder(messages)[..., 0]
        pairs = jnp.ones((n, n), bool) if cfg.self_pairs else ~jnp.eye(n, dtype=bool)
        if active is not None:
            pairs = pairs & active[..., :, None] & active[..., None, :]
        edges = jnp.where(pairs, jax.nn.sigmoid(logits), 0.0)  # S
        weights = jnp.where(pairs, self.weights(obs, edges, logits, pairs), 0.0)
        received = jnp.einsum("...uv,...uvc->...uc", weights, messages)  # eq. 4.6
        return selector(received), weights, edges

    def weights(self, obs, edges, logits, pairs):
        """The weight of each pair's message in eq. 4.6, `[..., N, N]`."""
        cfg, n = self.settings, obs.shape[-2]
        if cfg.aggregation == "heat_kernel":
            return heat_kernel.stable_heat_kernel(
                edges, cfg.grid_step, cfg.grid_points, cfg.heat_threshold, cfg.heat_kernel_method
            )
        if cfg.aggregation == "softmax":
            return jax.nn.softmax(jnp.where(pairs, logits, -1e30), axis=-1)
        others = pairs & ~jnp.eye(n, dtype=bool)
        if cfg.aggregation == "nearest":
            position = obs[..., POSITION]
            distance = jnp.linalg.norm(position[..., :, None, :] - position[..., None, :, :] + 1e-12, axis=-1)
            distance = jnp.where(others, distance, jnp.inf)
            _, nearest = jax.lax.top_k(-distance, min(cfg.neighbours, max(n - 1, 1)))  # [..., N, K]
            chosen = jnp.any(jax.nn.one_hot(nearest, n, dtype=bool), axis=-2)
            others = others & chosen
        count = jnp.sum(others, axis=-1, keepdims=True)
        return others / jnp.maximum(count, 1)  # "mean" and "nearest"


class SequenceCritic(nn.Module):
    """Eq. 4.10: z_i = LSTM([o_i, a_i], z_{i-1}) over the agents, Q = phi_Q(z_N). `obs [..., N,
    D]`, `joint_actions [..., R, N, A]` (R joint actions to evaluate), `active [..., N]` ->
    `[..., R]`. An inactive agent leaves z unchanged."""

    size: int

    def setup(self):
        self.lstm = LSTMCell(self.size)
        self.phi_q = nn.Dense(1)

    def read(self, carry, inputs, active_i):
        """z_i from z_{i-1} and agent i's inputs; `active_i` broadcasts against `carry`'s
        leading axes (None: every agent acts)."""
        new, _ = self.lstm(carry, inputs)
        if active_i is None:
            return new
        return tuple(jnp.where(active_i[..., None], x, old) for x, old in zip(new, carry))

    def __call__(self, obs: jax.Array, joint_actions: jax.Array, active: jax.Array | None = None) -> jax.Array:
        observed = jnp.broadcast_to(obs[..., None, :, :], joint_actions.shape[:-1] + obs.shape[-1:])
        inputs = jnp.concatenate([observed, joint_actions], axis=-1)  # [..., R, N, D + A]
        zeros = jnp.zeros(inputs.shape[:-2] + (self.size,), inputs.dtype)
        carry = (zeros, zeros)
        for i in range(inputs.shape[-2]):  # the agents in index order (N is static and small)
            carry = self.read(carry, inputs[..., i, :], None if active is None else active[..., None, i])
        return self.phi_q(carry[1])[..., 0]

    def own_replaced(
        self, obs: jax.Array, buffer_actions: jax.Array, policy_actions: jax.Array, active: jax.Array | None = None
    ) -> jax.Array:
        """`__call__` of eq. 3.9's N joint actions (row i: agent i's action from the policy,
        the others' from the buffer), `[..., N]`, without running N full sequences: rows i
        and j agree on agents 0..min(i, j) - 1, all at the buffer's actions, so the LSTM
        reads that prefix once and row i starts from it at agent i. N(N + 1) / 2 + N - 1
        LSTM steps in place of N^2 (13 of 16 at N = 4, 64 of 100 at N = 10)."""
        buffer_inputs = jnp.concatenate([obs, buffer_actions], axis=-1)  # [..., N, D + A]
        policy_inputs = jnp.concatenate([obs, policy_actions], axis=-1)
        n = obs.shape[-2]
        zeros = jnp.zeros(obs.shape[:-2] + (1, self.size), obs.dtype)
        prefix = [(zeros, zeros)]  # z after agents 0..i-1 at the buffer's actions, [..., 1, H]
        for i in range(n - 1):
            prefix.append(
                self.read(prefix[-1], buffer_inputs[..., i : i + 1, :], None if active is None else active[..., i, None])
            )
        rows = None  # z of rows 0..i-1 after agent i - 1, [..., i, H]
        for i in range(n):  # row i joins at agent i, with its policy action
            own = policy_inputs[..., i : i + 1, :]
            if rows is None:
                carry, inputs = prefix[0], own
            else:
                carry = tuple(jnp.concatenate([r, p], axis=-2) for r, p in zip(rows, prefix[i]))
                others = jnp.broadcast_to(buffer_inputs[..., i : i + 1, :], own.shape[:-2] + (i, own.shape[-1]))
                inputs = jnp.concatenate([others, own], axis=-2)
            rows = self.read(carry, inputs, None if active is None else active[..., i, None])
        return self.phi_q(rows[1])[..., 0]


def lstm_critic(settings: CDCSettings, action_size: int):
    """(init, q, q_shared, q_replaced, per_agent) of the LSTM critic: one shared, or one per agent (a
    leading agent axis on the parameters)."""
    if settings.shared_critic:
        module = SequenceCritic(settings.lstm_size)

        def q(params, obs, joint_actions, masks):
            return module.apply(params, obs, joint_actions, masks.get("active"))

        def q_shared(params, obs, actions, masks):
            # Every agent's critic is the same network: one pass for a joint action shared by all.
            value = module.apply(params, obs, actions[..., None, :, :], masks.get("active"))
            return jnp.broadcast_to(value, actions.shape[:-1])

        def q_replaced(params, obs, buffer_actions, policy_actions, masks):
            return module.apply(params, obs, buffer_actions, policy_actions, masks.get("active"), method="own_replaced")

    else:  # one LSTM per agent: agent i's evaluates row i of the joint actions
        module = nn.vmap(
            SequenceCritic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=(None, -4, None),
            out_axes=-2,
        )(settings.lstm_size)

        def q(params, obs, joint_actions, masks):
            return module.apply(params, obs, joint_actions[..., :, None, :, :], masks.get("active"))[..., 0]

        q_shared = q_replaced = None

    def init(key, obs):
        n = obs.shape[-2]
        rows = (n, n, action_size) if settings.shared_critic else (n, 1, n, action_size)
        return module.init(key, obs, jnp.zeros(rows), None)

    return init, q, q_shared, q_replaced, not settings.shared_critic


def build(obs_dim: int, action_size: int, config: Any, settings: CDCSettings) -> ActorCritic:
    actor = CDCActor(settings, action_size)

    def act(params, obs, masks):
        return actor.apply(params, obs, masks.get("active"))

    def messages(params, obs, carry, masks, key=None, message_noise=0.0):
        out, weights, edges = act(params, obs, masks)
        return out, carry, {"heat_kernel": weights, "edge_weights": edges}

    if settings.cdc_critic == "lstm":
        critic_init, q, q_shared, q_replaced, critic_per_agent = lstm_critic(settings, action_size)
    else:
        critic = Critic(settings.cdc_hidden, config.share_params)
        critic_init, q = (lambda key, obs: critic.init(key, obs, action_size)), critic.q
        q_shared = q_replaced = None
        critic_per_agent = not config.share_params
    return memoryless(
        actor_init=lambda key, obs: actor.init(key, obs),
        actor_apply=lambda params, obs, masks: act(params, obs, masks)[0],
        critic_init=critic_init,
        q=q,
        actor_per_agent=False,  # one set of parameters for all agents (section 4.3.2)
        critic_per_agent=critic_per_agent,
        messages=messages,
        q_shared=q_shared,
        q_replaced=q_replaced,
    )


def agent_count_free(config: Any, settings: CDCSettings) -> bool:
    return True  # shared parameters, no agent ids: the actor runs with any N
