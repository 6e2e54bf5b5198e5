"""Throughput of random-action rollouts: the measurement behind the demo (`make demo`,
`marljax.demo`) and benchmarks/env_throughput.py."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from envs.core.wrappers import VecEnv


def rollout_inputs(venv: VecEnv, n_steps: int, seed: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(reset key, step keys `[n_steps]`, random actions `[n_steps, n_envs, ...]`), drawn
    ahead so that a timed rollout holds the environment alone."""
    key_reset, key_steps, key_actions = jax.random.split(jax.random.key(seed), 3)
    actions = jax.jit(jax.vmap(venv.sample_actions))(jax.random.split(key_actions, n_steps))
    return key_reset, jax.random.split(key_steps, n_steps), actions


def make_rollout(venv: VecEnv, params: Any = None, staggered: bool = False) -> Callable:
    """A jitted `(reset key, step keys, actions) -> (last obs, summed reward)`: a reset, then
    one `lax.scan` step per action. The observation stays in the carry, so it is computed
    every step, as a policy would need it, rather than optimised away. `staggered` starts
    each environment at a random time of its episode, so that episodes end on different
    steps: the worst case of the auto-reset, which then resets on most steps."""

    def run(key_reset, step_keys, actions):
        obs, state = venv.reset(key_reset, params)
        if staggered:
            max_steps = venv.resolve(params).max_steps
            state = state.replace(time=jax.random.randint(key_reset, state.time.shape, 0, max_steps))

        def body(carry, inputs):
            obs, state, total = carry
            key, action = inputs
            obs, state, reward, _, _ = venv.step(key, state, action, params)
            return (obs, state, total + reward), None

        carry = (obs, state, jnp.zeros((venv.n_envs, venv.n_agents)))
        (obs, _, total), _ = jax.lax.scan(body, carry, (step_keys, actions))
        return obs, total

    return jax.jit(run)


def jax_runner(run: Callable, inputs: Sequence[tuple]) -> Callable[[int], Any]:
    """`i -> run(*inputs[i])`, waiting for the result."""
    return lambda i: jax.block_until_ready(run(*inputs[i]))


def best_times(runs: Mapping[str, Callable[[int], Any]], repeats: int = 3, min_seconds: float = 0.05) -> dict[str, float]:
    """Best time in seconds of one `run(i)`, over rounds i = 1..repeats, after calls
    `run(0)` that compile or warm up. A round times as many back-to-back calls of a run
    as fill `min_seconds` (as `timeit` does), since a rollout of one environment lasts
    well under a millisecond, where one call's timing is mostly jitter. Within a round
    the runs take turns, so that all of them meet the same machine. A run that times
    itself returns its seconds as a float and is called once per round."""
    calls = {}
    for name, run in runs.items():
        if isinstance(run(0), float):
            calls[name] = 1
            continue
        start = time.perf_counter()
        run(0)  # compiled now: this call tells how many fill min_seconds
        calls[name] = max(1, int(min_seconds / (time.perf_counter() - start)))
    best = dict.fromkeys(runs, float("inf"))
    for i in range(1, repeats + 1):
        for name, run in runs.items():
            start = time.perf_counter()
            for _ in range(calls[name]):
                result = run(i)
            seconds = result if isinstance(result, float) else (time.perf_counter() - start) / calls[name]
            best[name] = min(best[name], seconds)
    return best
