"""The algorithms on the one learner (`marljax.train`), by name.

Each is a choice of actor and critic networks (`common.ActorCritic`), of its own settings
(a field of `TrainConfig` named after it, validated only when it runs) and of an
objective (`marljax.objectives`): the DDPG family's deterministic policy gradient
(eq. 3.9-3.10) or MAAC's soft actor-critic.

| name | actor | critic | objective | settings |
| --- | --- | --- | --- | --- |
| `ddpg` | own observation | own observation and action | deterministic | none |
| `maddpg` | own observation | all observations and actions | deterministic | none |
| `ma_maddpg` | all observations | all observations and actions | deterministic | none |
| `md_maddpg` | own observation and the shared memory | all observations and actions | deterministic | `md_maddpg` |
| `commnet` | own observation, hidden states averaged over agents | all observations and actions | deterministic | `commnet` |
| `maac` | own observation | attention over the others | soft | `maac` |
| `cdc` | pair messages weighted by a learned graph's heat kernel | LSTM over the agents | deterministic | `cdc` |

Every one of them replays single transitions (MD-MADDPG with the memory each agent read).
CDC's actor parameters are independent of the number of agents, and so are CommNet's
without agent ids (`--agent-ids False`).
"""

from __future__ import annotations

from marljax import objectives
from marljax.algorithms import cdc, commnet, maac, maddpg, memory
from marljax.algorithms.common import ActorCritic, Algorithm, NoSettings, everyone, with_agent_id

ALGORITHMS: dict[str, Algorithm] = {
    algorithm.name: algorithm
    for algorithm in (
        Algorithm(
            "ddpg", "independent DDPG: each critic sees its own observation and action", maddpg.ddpg, objectives.DETERMINISTIC
        ),
        Algorithm(
            "maddpg",
            "MADDPG: centralised critics see all obs. and actions (eq. 3.9-3.10)",
            maddpg.maddpg,
            objectives.DETERMINISTIC,
        ),
        Algorithm(
            "ma_maddpg",
            "meta-agent MADDPG: as MADDPG, and each actor sees all observations",
            maddpg.ma_maddpg,
            objectives.DETERMINISTIC,
        ),
        Algorithm(
            "md_maddpg",
            "MD-MADDPG: agents read and write a shared memory in turn (section 3.2)",
            memory.build,
            objectives.DETERMINISTIC,
            settings=memory.MemorySettings,
            corruptible=True,
        ),
        Algorithm(
            "commnet",
            "CommNet: agents' hidden states averaged and fed back (section 2.6)",
            commnet.build,
            objectives.DETERMINISTIC,
            settings=commnet.CommNetSettings,
            agent_count_free=commnet.agent_count_free,
        ),
        Algorithm(
            "maac",
            "MAAC: attention critics, soft actor-critic (section 2.4)",
            maac.build,
            objectives.SOFT,
            settings=maac.MAACSettings,
            action_kinds=("discrete",),
        ),
        Algorithm(
            "cdc",
            "CDC: messages weighted by the heat kernel of a learned graph, LSTM critic (chapter 4)",
            cdc.build,
            objectives.DETERMINISTIC,
            settings=cdc.CDCSettings,
            agent_count_free=cdc.agent_count_free,
        ),
    )
}


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; available: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


__all__ = ["ALGORITHMS", "ActorCritic", "Algorithm", "NoSettings", "everyone", "get", "with_agent_id"]
