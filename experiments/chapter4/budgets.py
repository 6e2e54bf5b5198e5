"""The three budgets of the chapter 4 experiments, as `TrainConfig`s.

- `thesis`: section 4.3.2. Episodes of T = 50 steps (Navigation Control 25), 50,000 training
  episodes for the basic settings and 30,000 for the scalable ones (Navigation Control
  100,000 and 30,000), minibatches of 1,024 from a buffer of 10^6, networks of two layers of
  64 for every algorithm, 5 seeds (1, 2001, 4001, 6001, 8001), and 100 test episodes per seed
  of the best model by training reward.
- `reduced`: what this project's 2-core CPU machine runs for every cell: a tenth of the
  thesis's episodes, everything else the thesis's (README.md says what one cell took).
- `smoke`: seconds per cell, tiny networks; CI runs it to keep every command working.

Schedule (the thesis is silent on it; the same at every budget): the learning curve has a
point, and the best model a candidate, every `episodes_per_period` training episodes (1,000
at the thesis's budget: openai/maddpg's `save_rate`, the episodes over which it reports the
mean training reward); the first period is the warm-up (`learning_starts`, no update
before it), so that the thesis's E x T transitions split into whole periods, as in
chapter 3. Ten environments collect in parallel and an update round follows every 100
transitions (the thesis's update-to-data ratio, `TrainConfig`'s defaults).
"""

from __future__ import annotations

import dataclasses

import envs
from envs.evaluation import episode_steps
from experiments.chapter4 import thesis_numbers as thesis
from marljax.config import TrainConfig
from marljax.sweep import seed_numbers

#: Section 4.3.2: "two hidden layers (64 each)" for every module; the baselines get the same.
_THESIS_NETWORKS = {"actor_hidden": (64, 64), "critic_hidden": (64, 64)}
_TINY_NETWORKS = {"actor_hidden": (16,), "critic_hidden": (16,), "attention_heads": 2}
#: Settings of one algorithm's own group, applied to its cells only (and only where the
#: algorithm is built: the group exists once it is). "Every module" includes Intention
#: Sharing's environment model, whose library default is its reference code's 128-64-128,
#: and MD-MADDPG's device (chapter 5's table 5.4 runs it; section 5.4 says 64-unit layers),
#: whose library defaults are chapter 3's section 3.4.2 (encoder 512, E = H = M = 200,
#: action selector 256): every layer and vector of it is 64 here.
_THESIS_ALGORITHM_SETTINGS = {
    "intention_sharing": {"model_hidden": (64, 64)},
    "md_maddpg": {"encoder_hidden": (64,), "embedding_size": 64, "context_size": 64, "memory_size": 64, "action_hidden": (64,)},
}
_TINY_ALGORITHM_SETTINGS = {
    "cdc": {"message_size": 8, "grid_points": 20, "cdc_hidden": (16,), "lstm_size": 16},
    "intention_sharing": {"model_hidden": (16,)},
    "md_maddpg": {"encoder_hidden": (16,), "embedding_size": 8, "context_size": 8, "memory_size": 8, "action_hidden": (16,)},
}


@dataclasses.dataclass(frozen=True)
class Budget:
    name: str
    seeds: int
    episode_fraction: float  # of the thesis's training episodes (section 4.3.2)
    episodes_per_period: int  # training episodes between evaluations (the warm-up is one period)
    eval_episodes: int  # greedy episodes of each evaluation during training (the learning curve)
    test_episodes: int  # per seed, of the final and of the best model, after training
    batch_size: int
    buffer_size: int
    sizes: dict
    algorithm_settings: dict = dataclasses.field(default_factory=dict)
    smoke_episodes: int | None = None  # training episodes of every setting, in place of the fraction

    def seed_numbers(self) -> list[int]:
        """The budget's seeds: the thesis's 1, 2001, 4001, ... (section 4.3.2), as many as `seeds`."""
        return seed_numbers(thesis.SEEDS[0], self.seeds, thesis.SEEDS[1] - thesis.SEEDS[0])

    def episodes(self, env: str, n_agents: int) -> int:
        """Training episodes of a setting, warm-up included."""
        if self.smoke_episodes is not None:
            return self.smoke_episodes
        return round(thesis.EPISODES[env, preset(env, n_agents)] * self.episode_fraction)

    def config(self, env: str, n_agents: int, algo: str, **changes) -> TrainConfig:
        """The run of one cell: `algo` on `env` with `n_agents` agents, over the budget's seeds."""
        length = episode_steps(envs.make(env, n_agents=n_agents).resolve(None))
        episodes = self.episodes(env, n_agents)
        if episodes % self.episodes_per_period or episodes < 2 * self.episodes_per_period:
            raise ValueError(
                f"{self.name}: {episodes} episodes of {env} do not split into two or more periods of {self.episodes_per_period}"
            )
        period = self.episodes_per_period * length
        total = episodes * length
        config = TrainConfig(
            env=env,
            algo=algo,
            n_agents=n_agents,
            seed=thesis.SEEDS[0],
            seeds=self.seeds,
            seed_stride=thesis.SEEDS[1] - thesis.SEEDS[0],
            total_steps=total,
            learning_starts=period,
            eval_every=period,
            # A buffer larger than the run holds the same transitions: never more than it collects.
            buffer_size=min(self.buffer_size, total),
            batch_size=self.batch_size,
            eval_episodes=self.eval_episodes,
            final_eval_episodes=self.test_episodes,
        )
        own = self.algorithm_settings.get(algo, {}) if hasattr(config, algo) else {}
        return config.replace(**{**self.sizes, **own, **changes})


def preset(env: str, n_agents: int) -> str:
    """The preset ("basic" or "scalable") of a setting of table 4.1."""
    presets = envs.make(env).presets
    names = [name for name, n in presets.items() if n == n_agents]
    if not names:
        allowed = ", ".join(f"{n} ({name})" for name, n in presets.items())
        raise ValueError(f"{env} has no preset with {n_agents} agents; table 4.1 runs {allowed}")
    return names[0]


BUDGETS: dict[str, Budget] = {
    "smoke": Budget(
        name="smoke",
        seeds=2,  # 1 and 2001: the stride is exercised
        episode_fraction=0.0,
        smoke_episodes=60,
        episodes_per_period=20,
        eval_episodes=4,
        test_episodes=8,
        batch_size=64,
        buffer_size=5_000,
        sizes=_TINY_NETWORKS,
        algorithm_settings=_TINY_ALGORITHM_SETTINGS,
    ),
    "reduced": Budget(
        name="reduced",
        seeds=5,
        episode_fraction=0.1,
        episodes_per_period=100,
        eval_episodes=20,
        test_episodes=thesis.TEST_EPISODES,
        batch_size=1_024,
        buffer_size=1_000_000,
        sizes=_THESIS_NETWORKS,
        algorithm_settings=_THESIS_ALGORITHM_SETTINGS,
    ),
    "thesis": Budget(
        name="thesis",
        seeds=5,
        episode_fraction=1.0,
        episodes_per_period=1_000,
        eval_episodes=100,
        test_episodes=thesis.TEST_EPISODES,
        batch_size=1_024,
        buffer_size=1_000_000,
        sizes=_THESIS_NETWORKS,
        algorithm_settings=_THESIS_ALGORITHM_SETTINGS,
    ),
}


def get(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; available: {', '.join(BUDGETS)}")
    return BUDGETS[name]
