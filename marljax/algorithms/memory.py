"""MD-MADDPG's shared memory device (thesis section 3.2.2, eq. 3.1-3.8).

Each agent i, in agent order within every time step, reads the memory m left by the
agents before it and writes its update m' for the agents after it:

    e_i = phi_enc(o_i)                          eq. 3.1  (one ReLU layer of 512, then E = 200)
    h_i = W_h e_i                               the context vector (H = 200)
    k_i = sigmoid(W_k [e_i, h_i, m])            eq. 3.2
    r_i = m * k_i                               eq. 3.3
    c_i = tanh(W_c [e_i, m])                    the candidate
    g_i = sigmoid(W_g [e_i, m])                 the input gate
    f_i = sigmoid(W_f [e_i, m])                 the forget gate
    m'  = g_i * c_i + f_i * m                   eq. 3.5
    a_i = phi_act([e_i, r_i, m'])               eq. 3.7  (one ReLU layer of 256)

The sequential read-then-write over agents is a `lax.scan` over the agent axis inside
the environment step (`step`). Training follows Algorithm 1: the memory each agent
read (Phi = m_1 ... m_N) is stored with the transition, and the policy gradient
evaluates mu_i(o_i, m_i) at the stored m_i for every agent at once (`policy`).

Decisions where the thesis is silent or ambiguous:
- W_h, W_k, W_c, W_g, W_f are written without biases and have none here.
- The encoder is one hidden ReLU layer (512) and a ReLU output layer of size E: section
  3.4.2 gives "one layer of 512 units" for the encoder and E = 200 for e_i.
- The memory starts each episode at zeros (Algorithm 1, line 6, "initialise").
- Algorithm 1, line 24 writes the target action a'_k = mu'_k(o_k, m_k) with the
  current step's m_k. The next state's memory is what the next step's agents read, so
  the TD target runs the target actors' scan over the next observations from the
  memory the step left behind (stored with the transition), which is how the policy
  would act there. Through a time limit that memory carries on, as the episode would.
- Ablations (section 3.6.1): without the context vector, k_i = sigmoid(W_k [e_i, m]).
  Without the read, nothing the agent takes from the memory reaches its action: the
  action selector gets zeros in place of r_i and m' (eq. 3.7 on [e_i, 0, 0]), while the
  agent still writes eq. 3.5 to the device. Without the write, the device is never
  updated, so every agent reads the initial memory (zeros) and acts on
  [e_i, r_i, g_i * c_i + f_i * m]. Either way no information passes between agents;
  the two differ in what the action selector sees of the agent's own write.
- Corruption (section 3.6.2, evaluation only): Gaussian noise of the given standard
  deviation is added to the device's content before every agent's access.
- Where the environment reports which agents are active, an inactive agent passes its
  turn: the device goes on to the next agent unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.core.environment import is_integer
from marljax.algorithms.common import ActorCritic, Critic, with_agent_id
from marljax.networks import MLP


@dataclasses.dataclass(frozen=True)
class MemorySettings:
    encoder_hidden: tuple[int, ...] = (512,)
    """MD-MADDPG: hidden layers of each agent's observation encoder (eq. 3.1)."""
    embedding_size: int = 200
    """MD-MADDPG: size E of the observation embedding e_i."""
    context_size: int = 200
    """MD-MADDPG: size H of the context vector h_i."""
    memory_size: int = 200
    """MD-MADDPG: size M of the shared memory m."""
    action_hidden: tuple[int, ...] = (256,)
    """MD-MADDPG: hidden layers of each agent's action selector (eq. 3.7)."""
    memory_context: bool = True
    """MD-MADDPG: the read gate sees the context vector h_i (ablation: False)."""
    memory_read: bool = True
    """MD-MADDPG: agents read the memory (ablation: False, they see a blank memory)."""
    memory_write: bool = True
    """MD-MADDPG: agents write the memory (ablation: False, it stays as initialised)."""

    def validate(self, config: Any) -> None:
        for name in ("encoder_hidden", "action_hidden"):
            sizes = getattr(self, name)
            if not sizes or any(not is_integer(s) or s < 1 for s in sizes):
                raise ValueError(f"{name} must be a non-empty tuple of positive layer sizes, got {sizes!r}")
        for name in ("embedding_size", "context_size", "memory_size"):
            value = getattr(self, name)
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


class MemoryAgent(nn.Module):
    """One agent's encoder, read, write and action selector (eq. 3.1-3.7)."""

    encoder_hidden: Sequence[int]
    embedding_size: int
    context_size: int
    memory_size: int
    action_hidden: Sequence[int]
    out: int
    use_context: bool = True
    use_read: bool = True
    use_write: bool = True

    @nn.compact
    def __call__(self, obs: jax.Array, memory: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """`obs [..., D]`, `memory [..., M]` -> (actor output, read r_i, the device's content after)."""
        e = obs
        for width in self.encoder_hidden:
            e = nn.relu(nn.Dense(width)(e))
        e = nn.relu(nn.Dense(self.embedding_size, name="embedding")(e))  # eq. 3.1
        gate_inputs = [e, memory]
        if self.use_context:
            gate_inputs.insert(1, nn.Dense(self.context_size, use_bias=False, name="context")(e))  # h_i = W_h e_i
        k = nn.sigmoid(nn.Dense(self.memory_size, use_bias=False, name="read_gate")(jnp.concatenate(gate_inputs, -1)))  # eq. 3.2
        read = memory * k  # eq. 3.3

        e_m = jnp.concatenate([e, memory], axis=-1)
        candidate = jnp.tanh(nn.Dense(self.memory_size, use_bias=False, name="candidate")(e_m))
        input_gate = nn.sigmoid(nn.Dense(self.memory_size, use_bias=False, name="input_gate")(e_m))
        forget_gate = nn.sigmoid(nn.Dense(self.memory_size, use_bias=False, name="forget_gate")(e_m))
        own_write = input_gate * candidate + forget_gate * memory  # eq. 3.5
        written = own_write if self.use_write else memory

        seen = [e, read, own_write] if self.use_read else [e, jnp.zeros_like(read), jnp.zeros_like(own_write)]
        out = MLP(self.action_hidden, self.out, name="action_selector")(jnp.concatenate(seen, -1))  # eq. 3.7
        return out, read, written


def build(obs_dim: int, action_size: int, config: Any, settings: MemorySettings) -> ActorCritic:
    """MD-MADDPG: memory-driven actors, MADDPG critics (all observations and actions)."""
    shared = config.share_params
    size = settings.memory_size
    agent = MemoryAgent(
        encoder_hidden=settings.encoder_hidden,
        embedding_size=settings.embedding_size,
        context_size=settings.context_size,
        memory_size=size,
        action_hidden=settings.action_hidden,
        out=action_size,
        use_context=settings.memory_context,
        use_read=settings.memory_read,
        use_write=settings.memory_write,
    )
    critic = Critic(config.critic_hidden, shared)

    def inputs(obs):
        return with_agent_id(obs) if shared else obs

    def init(key, obs):
        key_actor, key_critic = jax.random.split(key)
        agent_obs = inputs(obs)
        memory = jnp.zeros((size,))
        if shared:
            actor = agent.init(key_actor, agent_obs[0], memory)
        else:  # one set of parameters per agent, stacked on a leading agent axis
            keys = jax.random.split(key_actor, obs.shape[-2])
            actor = jax.vmap(agent.init, in_axes=(0, 0, None))(keys, agent_obs, memory)
        return actor, critic.init(key_critic, obs, action_size)

    def policy(params, obs, memories, masks):
        """Every agent's output from its observation and the memory it read (Algorithm 1,
        line 27), all agents at once: `[..., N, D]`, `[..., N, M]`."""
        if shared:
            return agent.apply(params, inputs(obs), memories)[0]
        apply = jax.vmap(agent.apply, in_axes=(0, -2, -2), out_axes=-2)
        return apply(params, inputs(obs), memories)[0]

    def scan_agents(params, obs, memory, masks, key, message_noise):
        """The agents in turn within one time step (section 3.2.3): agent i reads what
        agent i - 1 wrote. Returns (outputs, what each read, r_i, what each wrote)."""
        n_agents = obs.shape[-2]
        keys = jax.random.split(key, n_agents) if message_noise else None
        active = masks.get("active")

        def turn(memory, agent_inputs):
            agent_params, agent_obs, agent_key, agent_active = agent_inputs
            if message_noise:  # section 3.6.2: the device's content corrupted at each access
                memory = memory + message_noise * jax.random.normal(agent_key, memory.shape, memory.dtype)
            out, read, written = agent.apply(params if shared else agent_params, agent_obs, memory)
            if agent_active is not None:  # an inactive agent passes its turn
                written = jnp.where(agent_active, written, memory)
            return written, (out, memory, read, written)

        per_agent = None if shared else params
        # Unrolled: N is a handful of agents, and straight-line code leaves XLA free to fuse across turns.
        memory, (out, memories, reads, writes) = jax.lax.scan(turn, memory, (per_agent, inputs(obs), keys, active), unroll=True)
        return out, memories, reads, writes, memory

    def step(params, obs, memory, masks, key=None, message_noise=0.0):
        out, memories, _, _, memory = scan_agents(params, obs, memory, masks, key, message_noise)
        return out, memories, memory

    def messages(params, obs, memory, masks, key=None, message_noise=0.0):
        out, _, reads, writes, memory = scan_agents(params, obs, memory, masks, key, message_noise)
        return out, memory, {"write": writes, "read": reads}

    return ActorCritic(
        init=init,
        step=step,
        policy=policy,
        q=critic.q,
        actor_per_agent=not shared,
        critic_per_agent=not shared,
        init_carry=lambda n_agents, masks: jnp.zeros((size,)),
        messages=messages,
    )
