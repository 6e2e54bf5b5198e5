"""Wrappers: automatic reset, and a batch of environments with the batch axis first."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core.environment import Environment, is_integer


def _forward(wrapper: Any, name: str) -> Any:
    """Attribute lookup falls through to the wrapped environment (not for `env` itself,
    which is missing only while a copy is being built)."""
    if name == "env":
        raise AttributeError(name)
    return getattr(wrapper.env, name)


#: fold_in data of the reset key: distinct from the small counters that split() and an
#: environment's own fold_in use, so the reset stream is independent of the step's.
_RESET_STREAM = 0x7E5E7


@dataclasses.dataclass(frozen=True)
class AutoReset:
    """Starts a new episode wherever one ended, inside `step` (gymnax's `step` over `step_env`).

    Where `done`, the returned observation and state are those of a fresh episode;
    the last observation of the finished one stays in `info["final_obs"]`, which a
    learner needs to bootstrap through a time limit. The per-agent masks an environment
    reports (`info["active"]`, `info["visible"]`) are left as `step` made them, so they
    too describe that last observation, not the new episode's first (where every agent
    is active). On a trailing batch the reset runs only on steps where some environment
    finished (`lax.cond`); under `jax.vmap` the condition becomes a select, as in every
    vmapped auto-reset.
    """

    env: Environment

    def __getattr__(self, name: str) -> Any:
        return _forward(self, name)

    def step(self, key: jax.Array, state: Any, actions: jax.Array, params: Any = None) -> tuple:
        params = self.env.resolve(params)
        obs, state, reward, done, info = self.env.step(key, state, actions, params)
        info = {**info, "final_obs": obs}

        def start_new_episodes(_):
            # fold_in inside the branch rather than a split on every step: each random
            # call is a loop on the CPU, and most steps start no episode.
            new_obs, new_state = self.env.reset(jax.random.fold_in(key, _RESET_STREAM), params, done.shape)
            # done has the batch shape, which every leaf ends with: where() broadcasts it.
            return jax.tree.map(lambda new, old: jnp.where(done, new, old), (new_obs, new_state), (obs, state))

        obs, state = jax.lax.cond(jnp.any(done), start_new_episodes, lambda _: (obs, state), None)
        return obs, state, reward, done, info


#: What a VecEnv passes through from the environment it wraps.
_DESCRIPTION = frozenset(
    {"name", "n_agents", "obs_dim", "action_shape", "action_size", "action_names", "continuous", "metrics", "masks"}
    | {"default_params", "resolve", "validate"}
)


def _batch_first(x: jax.Array) -> jax.Array:
    return jnp.moveaxis(x, -1, 0)


@dataclasses.dataclass(frozen=True)
class VecEnv:
    """`n_envs` environments stepped together, batch axis first on the outside.

    Inside, the state is held in structure-of-arrays form (batch axis last, see
    `envs.core.environment`), which on a 2-core CPU ran several times faster than
    `jax.vmap` over the single-environment step with the batch axis first
    (benchmarks/results/env_throughput.md, column VecEnv / vmap). Outputs are moved to batch-first:
    `obs [n_envs, N, obs_dim]`, `reward [n_envs, N]`, `done [n_envs]`, info
    leaves `[n_envs, ...]`; actions are taken as `[n_envs, N]` or `[n_envs, N, 2]`.
    Params may be shared (scalar leaves) or per environment (`[n_envs]` leaves).
    The state is opaque: `envs.host_state(state, i)` extracts environment i.
    One key drives all `n_envs` environments, so results differ from `jax.vmap`
    over split keys, though the dynamics are the same (tested). Nor are the two
    layouts bitwise equal: XLA may sum in another order, a difference of 1e-7 that
    chaotic dynamics (three agents in contact) can grow over tens of steps.
    Of the wrapped environment it exposes the description (`name`, `n_agents`,
    `obs_dim`, `action_shape`, `action_size`, `action_names`, `continuous`, `metrics`,
    `masks`, `default_params`, `resolve`, `validate`); its other methods work on the
    batch-last layout and stay at `venv.env`.
    """

    env: Environment | AutoReset
    n_envs: int

    def __post_init__(self):
        if isinstance(self.env, VecEnv):
            raise ValueError("VecEnv: the environment is already a VecEnv; wrap the single environment instead")
        if not is_integer(self.n_envs) or np.ndim(self.n_envs) != 0 or self.n_envs < 1:
            raise ValueError(f"VecEnv: n_envs must be an integer >= 1, got {self.n_envs!r}")
        object.__setattr__(self, "n_envs", int(self.n_envs))

    def __getattr__(self, name: str) -> Any:
        if name not in _DESCRIPTION:
            raise AttributeError(f"VecEnv has no {name!r}; the batch-last methods of the environment are at .env")
        return _forward(self, name)

    def reset(self, key: jax.Array, params: Any = None) -> tuple:
        obs, state = self.env.reset(key, params, (self.n_envs,))
        return _batch_first(obs), state

    def step(self, key: jax.Array, state: Any, actions: jax.Array, params: Any = None) -> tuple:
        self.env.check_state(state)
        if tuple(state.time.shape) != (self.n_envs,):
            raise ValueError(f"{self.env.name}: VecEnv of {self.n_envs} environments got a state of {state.time.shape} ones")
        self.env.check_actions(actions, (self.n_envs,), batch_first=True)
        obs, state, reward, done, info = self.env.step(key, state, jnp.moveaxis(actions, 0, -1), params)
        return _batch_first(obs), state, _batch_first(reward), done, jax.tree.map(_batch_first, info)

    def sample_actions(self, key: jax.Array) -> jax.Array:
        return _batch_first(self.env.sample_actions(key, (self.n_envs,)))

    def masks_of(self, state: Any, params: Any = None) -> dict[str, jax.Array]:
        """The masks of the current observations, batch axis first (`Environment.masks_of`)."""
        return jax.tree.map(_batch_first, unwrapped(self).masks_of(state, params))

    def scripted_actions(self, state: Any, params: Any = None) -> jax.Array:
        return _batch_first(self.env.scripted_actions(state, params))


def unwrapped(env: Any) -> Environment:
    """The environment inside any wrappers."""
    while isinstance(env, (AutoReset, VecEnv)):
        env = env.env
    return env
