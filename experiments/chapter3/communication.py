"""What MD-MADDPG's agents write and read over an episode (section 3.5, figures 3.3, 3.4).

`trace` plays episodes of a trained MD-MADDPG policy, greedy and decentralised, and
records at every step each agent's write m' (eq. 3.5) and read r_i (eq. 3.3) and the
task's phase. The phase is the environment's `info["phase"]` (Sequential, Swapping and
Synchronous CN); in Waterworld it is the number of food targets captured so far, so that
each capture starts a new phase, as the thesis's figure marks them. `last_phase` is the
phase that completes the task, which the figures' episode is chosen to reach
(`analysis.choose_episode`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core.wrappers import unwrapped
from marljax.train import Trainer


def last_phase(env: Any) -> int | None:
    """The phase index that means the task is done: Sequential CN's every landmark visited
    (one phase per landmark), Sync CN's every landmark occupied at once (2), Swapping CN's
    swap completed (2). None for Waterworld, whose phases (captures) have no last one."""
    env = unwrapped(env)
    if env.name == "sequential_cn":
        return env.n_landmarks
    return 2 if env.name in ("sync_cn", "swapping_cn") else None


def trace(trainer: Trainer, actor: Any, key: jax.Array, n_episodes: int) -> dict[str, np.ndarray]:
    """`{"write": [E, T, N, M], "read": [E, T, N, M], "phase": [E, T]}` over `n_episodes`
    episodes, episode `e` started from `jax.random.split(key, n_episodes)[e]`."""
    env = unwrapped(trainer.env)
    params = env.default_params
    networks, head = trainer.networks, trainer.head
    n_steps = int(params.max_steps)

    def episode(key):
        key_reset, key_run = jax.random.split(key)
        obs, state = env.reset(key_reset, params)
        carry = (obs, state, networks.init_carry(), jnp.zeros((), jnp.int32))
        _, (write, read, phase) = jax.lax.scan(step, carry, jax.random.split(key_run, n_steps))
        return write, read, phase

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

    write, read, phase = jax.jit(jax.vmap(episode))(jax.random.split(key, n_episodes))
    return {"write": np.asarray(write), "read": np.asarray(read), "phase": np.asarray(phase)}
