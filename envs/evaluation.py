"""Episode metrics of a policy: many episodes at once, one scan, the thesis metrics.

    metrics = envs.evaluate(env, key, "scripted", n_episodes=1000)
    metrics["return"].mean(), metrics["collisions"].std()

A policy is "scripted" (the environment's reference policy), "random", a function
`(key, obs [B, N, obs_dim], state) -> actions [B, N] or [B, N, 2]`, or a
`RecurrentPolicy`, which keeps a carry between steps (e.g. a memory) and starts each
episode from its `init`.
Each episode runs from a reset to its first `done`; every metric of `env.metrics` is
reduced over those steps as it declares, and `return` is the sum over steps of the
agents' mean reward.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core.wrappers import VecEnv, unwrapped

Policy = Callable[[jax.Array, jax.Array, Any], jax.Array]


@dataclasses.dataclass(frozen=True)
class RecurrentPolicy:
    """A policy with a carry between steps, batch-first like `VecEnv`."""

    init: Callable[[int], Any]
    """`n_envs -> carry` at the start of an episode."""
    step: Callable[[jax.Array, jax.Array, Any, Any], tuple[jax.Array, Any]]
    """`(key, obs, state, carry) -> (actions, carry)`."""


AnyPolicy = str | Policy | RecurrentPolicy


def named_policy(venv: VecEnv, policy: AnyPolicy, params: Any) -> RecurrentPolicy:
    """The policy for a name or a function, as a `RecurrentPolicy` in `venv`'s layout."""
    if isinstance(policy, RecurrentPolicy):
        return policy

    def scripted(key, obs, state):
        return venv.scripted_actions(state, params)

    def random(key, obs, state):
        return venv.sample_actions(key)

    if isinstance(policy, str) and policy in ("scripted", "random"):
        policy = scripted if policy == "scripted" else random
    elif not callable(policy):
        raise ValueError(
            f"policy must be 'scripted', 'random', a function (key, obs, state) -> actions or a RecurrentPolicy, got {policy!r}"
        )
    stateless = policy
    return RecurrentPolicy(init=lambda n_envs: (), step=lambda key, obs, state, carry: (stateless(key, obs, state), carry))


def episode_steps(params: Any) -> int:
    """Steps of a scan that holds every episode: the largest `max_steps` (params may
    hold one per environment). Needs concrete params."""
    return int(np.max(np.asarray(params.max_steps)))


def play(venv: VecEnv, policy: AnyPolicy, key: jax.Array, params: Any = None, n_steps: int | None = None) -> tuple:
    """One episode of every environment of `venv` from a reset, as one scan of `n_steps`
    steps (default: `episode_steps(params)`): (first state, per-step outputs). Per step:
    the state after it, whether the episode was still running before it, the agents'
    mean reward, and `info`. Steps after an episode's end are computed but marked not
    running. The policy's carry after each step comes last (what it kept, e.g. messages to
    record; unused outputs are dropped by XLA)."""
    env = unwrapped(venv)
    params = env.resolve(params)
    n_steps = episode_steps(params) if n_steps is None else n_steps
    policy = named_policy(venv, policy, params)
    key_reset, key_run = jax.random.split(key)
    obs, state = venv.reset(key_reset, params)

    def body(carry, key):
        obs, state, memory, running = carry
        key_act, key_step = jax.random.split(key)
        actions, memory = policy.step(key_act, obs, state, memory)
        obs, state, reward, done, info = venv.step(key_step, state, actions, params)
        # Steps after an episode's end are not counted, so its carry need not be reset.
        return (obs, state, memory, running & ~done), (state, running, jnp.mean(reward, axis=1), info, memory)

    carry = (obs, state, policy.init(venv.n_envs), jnp.ones((venv.n_envs,), bool))
    _, steps = jax.lax.scan(body, carry, jax.random.split(key_run, n_steps))
    return state, steps


def episode_metrics(env: Any, policy: AnyPolicy, n_episodes: int, params: Any = None) -> Callable:
    """A pure function `key -> {metric: [n_episodes]}`, to jit (and vmap over keys)."""
    env = unwrapped(env)
    venv = VecEnv(env, n_episodes)
    n_steps = episode_steps(env.resolve(params))

    def run(key: jax.Array) -> dict[str, jax.Array]:
        _, (_, valid, reward, info, _) = play(venv, policy, key, params, n_steps)
        length = jnp.sum(valid, axis=0)
        out = {"return": jnp.sum(jnp.where(valid, reward, 0.0), axis=0), "length": length}
        for name, metric in env.metrics.items():
            value = info[name].astype(reward.dtype)
            if metric.reduction in ("sum", "mean"):
                total = jnp.sum(jnp.where(valid, value, 0.0), axis=0)
                out[name] = total if metric.reduction == "sum" else total / length
            elif metric.reduction == "max":
                out[name] = jnp.max(jnp.where(valid, value, -jnp.inf), axis=0)
            else:  # last: valid steps are a prefix of each episode's column
                out[name] = jnp.take_along_axis(value, jnp.maximum(length - 1, 0)[None], axis=0)[0]
        return out

    return run


def evaluate(
    env: Any, key: jax.Array, policy: AnyPolicy = "scripted", n_episodes: int = 1000, params: Any = None
) -> dict[str, np.ndarray]:
    """Per-episode metrics of `policy` over `n_episodes` episodes, as numpy arrays."""
    return jax.device_get(jax.jit(episode_metrics(env, policy, n_episodes, params))(key))
