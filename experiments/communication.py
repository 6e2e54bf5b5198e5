"""What trained agents communicate over whole episodes, for the analyses of sections 3.5
and 4.5: one playback shared by the chapters.

`play_messages` plays episodes of a trained policy, greedy and decentralised, through
`envs.play` (the one rollout loop of every evaluation), with a policy that steps through
the algorithm's `networks.messages`: the agents' step that also returns what they
communicated (MD-MADDPG's writes and reads, CDC's heat kernel and edge weights). It
returns those messages at every step with the environment's states, `info` and which
steps were still in their episode.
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


def play_messages(trainer: Trainer, actor: Any, key: jax.Array, n_episodes: int, env: Any = None) -> dict[str, Any]:
    """`n_episodes` episodes of `envs.play` from `key`, each of the environment's full length
    T, in the trained environment or in `env` (another number of agents, for actors
    independent of it). Returns numpy arrays, episodes first:

    - `messages`: `{name: [E, T, ...]}`, what `networks.messages` returned at each step;
    - `info`: `{name: [E, T]}`, the environment's metrics at each step;
    - `running`: `[E, T]`, whether the episode was still going before the step (steps
      after an episode's end are computed but not part of it);
    - `state`: the environment's state after each step, every leaf `[E, T, ...]`;
    - `initial_state`: the state each episode starts from (the reset's), every leaf `[E, ...]`.
    """
    if trainer.networks.messages is None:
        raise ValueError(f"{trainer.config.algo}'s agents do not communicate (no networks.messages)")
    env = unwrapped(trainer.env if env is None else env)
    venv = envs.VecEnv(env, n_episodes)
    networks, head = trainer.networks, trainer.head
    record = jax.vmap(networks.messages, in_axes=(None, 0, 0, 0))

    def init(n_envs):
        carry = batched_carry(networks, env.n_agents, n_envs, {})
        _, _, messages = jax.eval_shape(record, actor, jnp.zeros((n_envs, env.n_agents, env.obs_dim)), carry, {})
        return carry, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), messages)

    def step(key, obs, state, carry):
        carry, _ = carry
        out, carry, messages = record(actor, obs, carry, env_masks(venv, state))
        return head.to_env(head.greedy(out)), (carry, messages)

    @jax.jit
    def run(key):
        first, (states, running, _, info, (_, messages)) = play(venv, envs.RecurrentPolicy(init, step), key)
        return first, states, running, info, messages

    first, states, running, info, messages = jax.device_get(run(key))
    batch_first = lambda x: np.swapaxes(np.asarray(x), 0, 1)  # noqa: E731  [T, E, ...] -> [E, T, ...]
    return {
        "messages": jax.tree.map(batch_first, messages),
        "info": jax.tree.map(batch_first, info),
        "running": batch_first(running),
        # The states are batch-last inside (`envs.core.environment`): [T, ..., E] -> [E, T, ...].
        "state": jax.tree.map(lambda x: np.moveaxis(np.asarray(x), -1, 0), states),
        "initial_state": jax.tree.map(lambda x: np.moveaxis(np.asarray(x), -1, 0), first),
    }
