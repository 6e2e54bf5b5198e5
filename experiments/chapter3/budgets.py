"""The three budgets of the chapter 3 experiments, as `TrainConfig`s.

- `smoke`: seconds per cell, tiny networks; CI runs it to keep every command working.
- `reduced`: what this project's 2-core CPU machine runs for the committed results:
  1,000,000 transitions per run (10,000 episodes of 100 steps, a sixth of the thesis's
  schedule; Waterworld 1,000 episodes of 1,000 steps, a twentieth), networks of 64 units
  (MD-MADDPG: encoder 64, M = H = E = 32, action selector 64), minibatches of 256, 2 seeds;
  Waterworld's replay buffer holds 250,000 transitions (its observations are 16 times
  larger, and 2 seeds of 10^6 would take 8 GB).
- `long`: the thesis's episode counts (60,000 of 100 steps; Waterworld 20,000 of 1,000)
  with the reduced budget's networks, minibatches and buffers, 3 seeds (the thesis's): at
  the reduced budget none of the coordination tasks is solved, and a probe with these
  networks at the thesis's episodes showed most of that gap was the budget, at minutes per
  cell here (Waterworld's many hours: README). 60 evaluations, one every 998 episodes after the
  warm-up (a period is whole update rounds): 59,980 episodes in all.
- `thesis`: section 3.4.2: 60,000 episodes of 100 steps (Waterworld 20,000 of 1,000), the
  thesis's networks (`TrainConfig`'s defaults), minibatches of 1,024, 3 seeds.

Every budget evaluates 1,000 episodes in all after training, as the thesis's tables do, shared
between its seeds in whole episodes (3 seeds: 333 each, 999 in all).
"""

from __future__ import annotations

import dataclasses

from marljax.config import TrainConfig

#: The network sizes of every algorithm by budget: the actors and critics of all five, MD-MADDPG's
#: encoder, memory and action selector, MAAC's attention heads (the thesis's are TrainConfig's defaults).
_TINY_NETWORKS = {
    "actor_hidden": (16,),
    "critic_hidden": (16,),
    "encoder_hidden": (16,),
    "embedding_size": 8,
    "context_size": 8,
    "memory_size": 8,
    "action_hidden": (16,),
    "attention_heads": 2,
}
_SMALL_NETWORKS = {
    "actor_hidden": (64, 64),
    "critic_hidden": (64, 64),
    "encoder_hidden": (64,),
    "embedding_size": 32,
    "context_size": 32,
    "memory_size": 32,
    "action_hidden": (64,),
}


@dataclasses.dataclass(frozen=True)
class Budget:
    name: str
    seeds: int
    episodes: int  # training episodes of the 100-step environments
    waterworld_episodes: int  # training episodes of Waterworld (1,000 steps unless changed)
    waterworld_episode_length: int
    eval_episodes: int  # during training, per evaluation
    final_episodes: int  # after training, over all seeds
    periods: int  # evaluations during training (the learning curve's points)
    learning_starts: int
    batch_size: int
    buffer_size: int
    waterworld_buffer_size: int  # its observations are 16 times CN's
    sizes: dict
    memory_sizes: tuple[int, ...]  # figure 3.7's x axis
    seed_study: int  # seeds of figures 3.5 and 3.6

    def config(self, env: str, algo: str, n_agents: int = 2, **changes) -> TrainConfig:
        """The run of one cell of a table: `algo` on `env` with `n_agents` agents."""
        waterworld = env == "waterworld"
        length = self.waterworld_episode_length if waterworld else 100
        steps = (self.waterworld_episodes if waterworld else self.episodes) * length
        eval_every = (steps - self.learning_starts) // self.periods
        eval_every -= eval_every % 100
        config = TrainConfig(
            env=env,
            algo=algo,
            n_agents=n_agents,
            episode_length=length,
            seeds=self.seeds,
            total_steps=self.learning_starts + self.periods * eval_every,
            learning_starts=self.learning_starts,
            eval_every=eval_every,
            buffer_size=self.waterworld_buffer_size if waterworld else self.buffer_size,
            batch_size=self.batch_size,
            eval_episodes=self.eval_episodes,
            final_eval_episodes=self.test_episodes_per_seed,
        )
        return config.replace(**{**self.sizes, **changes})

    @property
    def test_episodes_per_seed(self) -> int:
        """`final_episodes` shared between the seeds (3 seeds test 333 each, 999 in all)."""
        return max(1, self.final_episodes // self.seeds)


BUDGETS: dict[str, Budget] = {
    "smoke": Budget(
        name="smoke",
        seeds=2,
        episodes=30,
        waterworld_episodes=30,
        waterworld_episode_length=100,
        eval_episodes=4,
        final_episodes=16,
        periods=2,
        learning_starts=1_000,
        batch_size=64,
        buffer_size=5_000,
        waterworld_buffer_size=5_000,
        sizes=_TINY_NETWORKS,
        memory_sizes=(4, 8),
        seed_study=2,
    ),
    "reduced": Budget(
        name="reduced",
        seeds=2,
        episodes=10_000,
        waterworld_episodes=1_000,
        waterworld_episode_length=1_000,
        eval_episodes=50,
        final_episodes=1_000,
        periods=10,
        learning_starts=10_000,
        batch_size=256,
        buffer_size=1_000_000,
        waterworld_buffer_size=250_000,
        sizes=_SMALL_NETWORKS,
        memory_sizes=(8, 16, 32, 64),
        seed_study=5,
    ),
    "thesis": Budget(
        name="thesis",
        seeds=3,
        episodes=60_000,
        waterworld_episodes=20_000,
        waterworld_episode_length=1_000,
        eval_episodes=100,
        final_episodes=1_000,
        periods=100,
        learning_starts=60_000,
        batch_size=1_024,
        buffer_size=1_000_000,
        waterworld_buffer_size=1_000_000,
        sizes={},
        memory_sizes=(50, 100, 200, 300, 400),
        seed_study=5,
    ),
}


# The thesis's episode counts and seeds on the reduced budget's networks, minibatches and buffers.
BUDGETS["long"] = dataclasses.replace(
    BUDGETS["reduced"],
    name="long",
    seeds=BUDGETS["thesis"].seeds,
    episodes=BUDGETS["thesis"].episodes,
    waterworld_episodes=BUDGETS["thesis"].waterworld_episodes,
    periods=60,  # an evaluation every 1,000 episodes (Waterworld 333)
)


def get(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; available: {', '.join(BUDGETS)}")
    return BUDGETS[name]
