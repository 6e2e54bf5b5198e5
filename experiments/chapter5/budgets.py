"""The three budgets of the chapter 5 benchmark, as `TrainConfig`s (chapter 4's `Budget`,
with chapter 5's episode count).

- `thesis`: section 5.4's settings (networks of two layers of 64, Adam 1e-3 / 1e-4, T = 75,
  an update round every 100 transitions, tau 0.01, seeds 1, 2001, 4001, 6001, 8001), 4
  drones, and `THESIS_EPISODES` training episodes.
- `reduced`: a tenth of those episodes, everything else the thesis's: what this project's
  2-core CPU machine runs for the whole table (README.md says what a cell took).
- `smoke`: seconds per cell, tiny networks; CI runs it to keep every command working.

**The episode count is ours.** Chapter 5 gives none, nor does the author's environment
code (emanuelepesce/unmanned-aerial-vehicles-marl-env has no training script). We train
30,000 episodes: chapter 4's count for its settings with the most agents, by the same
author on the same learner, and at T = 75 about the transitions of chapter 4's basic
settings (2.25M against 50,000 x 50 = 2.5M). Figure 5.2's horizontal axes are not legible
in the text we have, so they cannot settle it.

The schedule, the buffer, the best model by training reward and the test episodes are
chapter 4's (experiments/chapter4/budgets.py), for the same reasons: the thesis says no
more for chapter 5 than it does there.
"""

from __future__ import annotations

import dataclasses

from experiments.chapter4 import budgets as chapter4
from experiments.chapter5 import thesis_numbers as thesis

THESIS_EPISODES = 30_000
N_DRONES = 4  # section 5.4


@dataclasses.dataclass(frozen=True)
class Budget(chapter4.Budget):
    def episodes(self, env: str, n_agents: int) -> int:
        """Training episodes of every condition, warm-up included."""
        if self.smoke_episodes is not None:
            return self.smoke_episodes
        return round(THESIS_EPISODES * self.episode_fraction)


def _chapter5(budget: chapter4.Budget) -> Budget:
    return Budget(**{f.name: getattr(budget, f.name) for f in dataclasses.fields(budget)})


BUDGETS: dict[str, Budget] = {name: _chapter5(budget) for name, budget in chapter4.BUDGETS.items()}
assert thesis.SEEDS == tuple(BUDGETS["thesis"].seed_numbers())  # chapter 4's seeds are chapter 5's


def get(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; available: {', '.join(BUDGETS)}")
    return BUDGETS[name]
