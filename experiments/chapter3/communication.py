"""What MD-MADDPG's agents write and read over an episode (section 3.5, figures 3.3, 3.4).

`trace` plays episodes of a trained MD-MADDPG policy, greedy and decentralised, and
records at every step each agent's write m' (eq. 3.5) and read r_i (eq. 3.3) and the
task's phase. The episodes are `experiments.communication.play_messages`'s (`envs.play`'s
rollout, shared with chapter 4); its policy steps through `networks.messages`, the agents'
one scan over the memory, which returns the actions and what was written and read. The phase is the environment's
`info["phase"]` (Sequential, Swapping and Synchronous CN); in Waterworld it is the number
of food targets captured so far, so that each capture starts a new phase, as the thesis's
figure marks them. `last_phase` is the phase that completes the task, which the figures'
episode is chosen to reach (`analysis.choose_episode`).
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from envs.core.wrappers import unwrapped
from experiments.communication import play_messages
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
    episodes of `envs.play` from `key`, each of the environment's full length."""
    played = play_messages(trainer, actor, key, n_episodes)
    info = played["info"]
    if "phase" in info:
        phase = info["phase"]
    else:  # Waterworld: the captures so far
        phase = np.cumsum(np.asarray(info["food"], np.int32), axis=1)
    return {"write": played["messages"]["write"], "read": played["messages"]["read"], "phase": phase}
