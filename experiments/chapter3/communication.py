"""What MD-MADDPG's agents write and read over an episode (section 3.5, figures 3.3, 3.4).

`trace` plays one episode of a trained MD-MADDPG policy, greedy and decentralised, and
records at every step each agent's write m' (eq. 3.5) and read r_i (eq. 3.3) and the
task's phase. The phase is the environment's `info["phase"]` (Sequential, Swapping and
Synchronous CN); in Waterworld it is the number of food targets captured so far, so that
each capture starts a new phase, as the thesis's figure marks them.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core.wrappers import unwrapped
from marljax.train import Trainer


def trace(trainer: Trainer, actor: Any, key: jax.Array) -> dict[str, np.ndarray]:
    """`{"write": [T, N, M], "read": [T, N, M], "phase": [T]}` over one episode."""
    env = unwrapped(trainer.env)
    params = env.default_params
    networks, head = trainer.networks, trainer.head
    key_reset, key_run = jax.random.split(key)
    obs, state = env.reset(key_reset, params)

    def step(carry, key):
        obs, state, memory, captured = carry
        messages = networks.messages(actor, obs, memory)
        out, _, memory = networks.step(actor, obs, memory)
        obs, state, _, _, info = env.step(key, state, head.to_env(head.greedy(out)), params)
        if "phase" in info:
            phase = info["phase"]
        else:
            captured = captured + jnp.asarray(info.get("food", 0), jnp.int32)
            phase = captured
        return (obs, state, memory, captured), (messages["write"], messages["read"], phase)

    n_steps = int(params.max_steps)
    carry = (obs, state, networks.init_carry(), jnp.zeros((), jnp.int32))
    _, (write, read, phase) = jax.jit(lambda c, k: jax.lax.scan(step, c, k))(carry, jax.random.split(key_run, n_steps))
    return {"write": np.asarray(write), "read": np.asarray(read), "phase": np.asarray(phase)}
