"""What MD-MADDPG's agents write and read over an episode (section 3.5, figures 3.3, 3.4).

`trace` plays episodes of a trained MD-MADDPG policy, greedy and decentralised, and
records at every step each agent's write m' (eq. 3.5) and read r_i (eq. 3.3) and the
task's phase. The episodes are `envs.play`'s (one rollout loop for every evaluation); the
policy steps through `networks.messages`, the agents' one scan over the memory, which
returns the actions and what was written and read. The phase is the environment's
`info["phase"]` (Sequential, Swapping and Synchronous CN); in Waterworld it is the number
of food targets captured so far, so that each capture starts a new phase, as the thesis's
figure marks them. `last_phase` is the phase that completes the task, which the figures'
episode is chosen to reach (`analysis.choose_episode`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs.core.wrappers import unwrapped
from envs.evaluation import play
from marljax.train import Trainer, batched_carry, env_masks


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
    episodes of `envs.play` from `key`, each of the environment's full length."""
    env = unwrapped(trainer.env)
    venv = envs.VecEnv(env, n_episodes)
    networks, head = trainer.networks, trainer.head
    record = jax.vmap(networks.messages, in_axes=(None, 0, 0, 0))

    def init(n_envs):
        memory = batched_carry(networks, env.n_agents, n_envs, {})
        _, _, messages = jax.eval_shape(record, actor, jnp.zeros((n_envs,) + (env.n_agents, env.obs_dim)), memory, {})
        return memory, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), messages)

    def step(key, obs, state, carry):
        memory, _ = carry
        out, memory, messages = record(actor, obs, memory, env_masks(venv, state))
        return head.to_env(head.greedy(out)), (memory, messages)

    @jax.jit
    def run(key):
        _, (_, _, _, info, (_, messages)) = play(venv, envs.RecurrentPolicy(init, step), key)
        if "phase" in info:
            phase = info["phase"]
        else:  # Waterworld: the captures so far
            phase = jnp.cumsum(jnp.asarray(info["food"], jnp.int32), axis=0)
        return messages["write"], messages["read"], phase

    write, read, phase = jax.device_get(run(key))
    return {
        "write": np.swapaxes(write, 0, 1),  # [T, E, ...] -> [E, T, ...]
        "read": np.swapaxes(read, 0, 1),
        "phase": np.swapaxes(phase, 0, 1),
    }
