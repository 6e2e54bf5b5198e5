"""The algorithms on the one learner (`marljax.train`), by name.

Each is a choice of actor and critic networks (`common.ActorCritic`) and of objective:
"deterministic" (the DDPG family: eq. 3.9-3.10) or "soft" (MAAC's soft actor-critic).

| name | actor | critic | module |
| --- | --- | --- | --- |
| `ddpg` | own observation | own observation and action | `maddpg` |
| `maddpg` | own observation | all observations and actions | `maddpg` |
| `ma_maddpg` | all observations | all observations and actions | `maddpg` |
| `md_maddpg` | own observation and the shared memory | all observations and actions | `memory` |
| `commnet` | own observation, hidden states averaged over agents | all observations and actions | `commnet` |
| `maac` | own observation | attention over the others (soft actor-critic) | `maac` |
"""

from __future__ import annotations

from marljax.algorithms import commnet, maac, maddpg, memory
from marljax.algorithms.common import ActorCritic, Algorithm, everyone, with_agent_id

ALGORITHMS: dict[str, Algorithm] = {
    algorithm.name: algorithm
    for algorithm in (
        Algorithm("ddpg", "independent DDPG: each critic sees its own observation and action", maddpg.ddpg),
        Algorithm("maddpg", "MADDPG: centralised critics see all observations and actions (eq. 3.9-3.10)", maddpg.maddpg),
        Algorithm("ma_maddpg", "meta-agent MADDPG: as MADDPG, and each actor sees all observations", maddpg.ma_maddpg),
        Algorithm(
            "md_maddpg",
            "MD-MADDPG: agents read and write a shared memory in turn (section 3.2)",
            memory.build,
            corruptible=True,
        ),
        Algorithm("commnet", "CommNet: agents' hidden states averaged and fed back (section 2.6)", commnet.build),
        Algorithm(
            "maac",
            "MAAC: attention critics, soft actor-critic (section 2.4)",
            maac.build,
            action_kinds=("discrete",),
            objective="soft",
        ),
    )
}


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; available: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


__all__ = ["ALGORITHMS", "ActorCritic", "Algorithm", "everyone", "get", "with_agent_id"]
