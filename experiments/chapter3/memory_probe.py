"""Does MD-MADDPG's memory carry information the task uses? (sections 3.5, 3.6)

Table 3.5's N(0, 1) noise measures how sensitive the agents are to a perturbation of the
device, not what the device tells them. Two interventions and one probe measure the
information directly, on trained actors, greedy and decentralised, in `envs.play`:

- **swapped**: at every step each episode's agents act on the device content of *another*
  episode at the same time step (the next one in the batch), while each episode's own
  device evolves undisturbed (a second, unperturbed pass of the agents' turns writes it).
  The content's statistics are kept; only what it says about *this* episode is lost.
- **reset**: at every step the agents act on the device as it was at the episode's start
  (zeros, Algorithm 1's initialisation): nothing passes from one step to the next, while
  within a step agent i still reads what agents before it wrote.
- **probe**: a linear decoder (ridge regression, fitted on half of the episodes, scored on
  the other half) of the partner's position relative to the reader, from the reader's own
  observation alone and from its observation with what it read (r_i, eq. 3.3), scored
  overall and on the steps where the partner is outside the reader's vision radius (the
  partially observed tasks: Sync and Swapping CN). If the memory carries the partner's
  position, the read adds to the observation where the observation does not have it.

Returns are the agents' mean reward summed over the episode, as every table's.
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

INTERVENTIONS = ("none", "swapped", "reset")
RIDGE = 1e-2  # the decoder's L2 penalty, on standardised features


def play_intervened(trainer: Trainer, actor: Any, key: jax.Array, n_episodes: int, intervention: str) -> dict[str, np.ndarray]:
    """`n_episodes` episodes with the device intervened on as `intervention` says. Returns
    numpy arrays, episodes first: `return` [E], `read` [E, T, N, M] (what each agent read
    and acted on), `obs` [E, T, N, D], `positions` [E, T, N, 2] (those the agents observed),
    `running` [E, T]."""
    if intervention not in INTERVENTIONS:
        raise ValueError(f"unknown intervention {intervention!r}; allowed: {', '.join(INTERVENTIONS)}")
    if trainer.networks.messages is None or trainer.config.algo != "md_maddpg":
        raise ValueError(f"the memory probe reads MD-MADDPG's device; got {trainer.config.algo}")
    env = unwrapped(trainer.env)
    venv = envs.VecEnv(env, n_episodes)
    networks, head = trainer.networks, trainer.head
    turns = jax.vmap(networks.messages, in_axes=(None, 0, 0, 0))

    def init(n_envs):
        device = batched_carry(networks, env.n_agents, n_envs, {})
        read = jnp.zeros((n_envs, env.n_agents, device.shape[-1]), device.dtype)
        return device, read, jnp.zeros((n_envs, env.n_agents, env.obs_dim))

    def step(key, obs, state, carry):
        device, _, _ = carry
        masks = env_masks(venv, state)
        seen = {"none": device, "swapped": jnp.roll(device, 1, axis=0), "reset": jnp.zeros_like(device)}[intervention]
        out, after, messages = turns(actor, obs, seen, masks)
        if intervention != "none":  # the episode's own device, written by its agents' unperturbed turns
            _, after, _ = turns(actor, obs, device, masks)
        return head.to_env(head.greedy(out)), (after, messages["read"], obs)

    @jax.jit
    def run(key):
        first, (states, running, reward, _, (_, read, obs)) = play(venv, envs.RecurrentPolicy(init, step), key)
        return first, states, running, reward, read, obs

    first, states, running, reward, read, obs = jax.device_get(run(key))
    batch_first = lambda x: np.swapaxes(np.asarray(x), 0, 1)  # noqa: E731  [T, E, ...] -> [E, T, ...]
    # The positions each step's observation was made at: the reset's, then each step's result (batch-last inside).
    after = np.moveaxis(np.asarray(states.agent_pos), -1, 0)  # [E, T, N, 2]
    before = np.concatenate([np.moveaxis(np.asarray(first.agent_pos), -1, 0)[:, None], after[:, :-1]], axis=1)
    return {
        "return": np.sum(np.where(running, reward, 0.0), axis=0),
        "read": batch_first(read),
        "obs": batch_first(obs),
        "positions": before,
        "running": batch_first(running),
    }


def ridge_r2(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray) -> float:
    """R^2 on the test rows of a ridge regression fitted on the training rows (features
    standardised on the training rows; R^2 pooled over the targets' columns)."""
    mean, std = train_x.mean(0), train_x.std(0) + 1e-8
    a, b = (train_x - mean) / std, (test_x - mean) / std
    a, b = np.hstack([a, np.ones((len(a), 1))]), np.hstack([b, np.ones((len(b), 1))])
    weights = np.linalg.solve(a.T @ a + RIDGE * len(a) * np.eye(a.shape[1]), a.T @ train_y)
    residual = ((b @ weights - test_y) ** 2).sum()
    total = ((test_y - train_y.mean(0)) ** 2).sum()
    return float(1.0 - residual / total)


def partner_probe(played: dict[str, np.ndarray], vision_radius: float) -> dict[str, float]:
    """R^2 of the partner's relative position decoded from each reader's observation, and
    from its observation with its read, on held-out episodes; overall and where the partner
    is beyond `vision_radius` (NaN where there are too few such steps)."""
    obs, read, positions = played["obs"], played["read"], played["positions"]
    n_episodes, _, n_agents = obs.shape[:3]
    half = n_episodes // 2
    rows = {"obs": [], "obs_read": [], "target": [], "unseen": []}
    for reader in range(n_agents):
        partner = (reader + 1) % n_agents
        relative = positions[:, :, partner] - positions[:, :, reader]  # [E, T, 2]
        rows["obs"].append(obs[:, :, reader])
        rows["obs_read"].append(np.concatenate([obs[:, :, reader], read[:, :, reader]], axis=-1))
        rows["target"].append(relative)
        rows["unseen"].append(np.linalg.norm(relative, axis=-1) >= vision_radius)
    stacked = {name: np.concatenate(values, axis=1) for name, values in rows.items()}  # readers side by side in time
    result = {}
    for subset in ("all", "unseen"):
        for features in ("obs", "obs_read"):
            x, y, keep = stacked[features], stacked["target"], stacked["unseen"] if subset == "unseen" else None
            train = (slice(0, half),)
            test = (slice(half, None),)
            xs = [x[s].reshape(-1, x.shape[-1]) for s in (train, test)]
            ys = [y[s].reshape(-1, 2) for s in (train, test)]
            if keep is not None:
                masks = [keep[s].reshape(-1) for s in (train, test)]
                if min(m.sum() for m in masks) < 50:
                    result[f"{subset}/{features}"] = float("nan")
                    continue
                xs, ys = [v[m] for v, m in zip(xs, masks)], [v[m] for v, m in zip(ys, masks)]
            result[f"{subset}/{features}"] = ridge_r2(xs[0], ys[0], xs[1], ys[1])
    result["unseen_fraction"] = float(stacked["unseen"].mean())
    return result
