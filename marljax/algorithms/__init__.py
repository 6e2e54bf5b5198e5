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
| `when2com` | encodings weighted by attention, thresholded at execution | all obs. and actions | deterministic | `when2com` |
| `tarmac` | own obs., the last step's messages weighted by attention | all obs. and actions | deterministic | `tarmac` |
| `st_marl` | graph attention over encodings, then an LSTM over time | all obs. and actions | deterministic | `st_marl` |
| `intention_sharing` | own obs., messages from an imagined step | all obs. and actions | deterministic | `intention_sharing` |

Every one of them but ST-MARL replays single transitions (MD-MADDPG with the memory each
agent read; TarMAC with the previous step's observations and the messages they heard, to
recompute its messages); ST-MARL replays sequences, its LSTM state recomputed over a
burn-in. Intention Sharing's actor parameters hold its environment and action models, trained
on their own losses (`objectives.Auxiliary`). CDC's, TarMAC's, When2Com's and ST-MARL's actor
parameters are independent of the number of agents, and so are CommNet's without agent ids
(`--agent-ids False`).
"""

from __future__ import annotations

from marljax import objectives
from marljax.algorithms import cdc, commnet, intention_sharing, maac, maddpg, memory, st_marl, tarmac, when2com
from marljax.algorithms.common import (
    CENTRALISED_CRITIC,
    ActorCritic,
    Algorithm,
    Communication,
    NoSettings,
    everyone,
    with_agent_id,
)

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
            communication=CENTRALISED_CRITIC,
        ),
        Algorithm(
            "ma_maddpg",
            "meta-agent MADDPG: as MADDPG, and each actor sees all observations",
            maddpg.ma_maddpg,
            objectives.DETERMINISTIC,
            communication=Communication(explicit=False, aggregation="observation concatenation (actor and critic)"),
        ),
        Algorithm(
            "md_maddpg",
            "MD-MADDPG: agents read and write a shared memory in turn (section 3.2)",
            memory.build,
            objectives.DETERMINISTIC,
            settings=memory.MemorySettings,
            corruptible=True,
            communication=Communication(explicit=True, targeted=False, aggregation="memory cell", delayed=False),
        ),
        Algorithm(
            "commnet",
            "CommNet: agents' hidden states averaged and fed back (section 2.6)",
            commnet.build,
            objectives.DETERMINISTIC,
            settings=commnet.CommNetSettings,
            communication=Communication(explicit=True, targeted=False, aggregation="mean of hidden states", delayed=False),
            agent_count_free=commnet.agent_count_free,
        ),
        Algorithm(
            "maac",
            "MAAC: attention critics, soft actor-critic (section 2.4)",
            maac.build,
            objectives.SOFT,
            settings=maac.MAACSettings,
            communication=Communication(explicit=False, aggregation="attention (critic)"),
            action_kinds=("discrete",),
        ),
        Algorithm(
            "cdc",
            "CDC: messages weighted by the heat kernel of a learned graph, LSTM critic (chapter 4)",
            cdc.build,
            objectives.DETERMINISTIC,
            settings=cdc.CDCSettings,
            communication=Communication(
                explicit=True, targeted=False, aggregation="heat kernel", graph_based=True, delayed=False
            ),
            agent_count_free=cdc.agent_count_free,
        ),
        Algorithm(
            "tarmac",
            "TarMAC: signed messages read by key-query attention at the next step (section 4.4.1)",
            tarmac.build,
            objectives.DETERMINISTIC,
            settings=tarmac.TarMACSettings,
            communication=Communication(explicit=True, targeted=False, aggregation="attention", delayed=True),
            corruptible=True,
            agent_count_free=tarmac.agent_count_free,
        ),
        Algorithm(
            "when2com",
            "When2Com: encodings weighted by key-query attention, thresholded at execution (section 4.4.1)",
            when2com.build,
            objectives.DETERMINISTIC,
            settings=when2com.When2ComSettings,
            communication=Communication(explicit=True, targeted=True, aggregation="attention", graph_based=True, delayed=False),
            agent_count_free=when2com.agent_count_free,
        ),
        Algorithm(
            "st_marl",
            "ST-MARL: graph attention over the agents, then an LSTM over time (section 4.4.1)",
            st_marl.build,
            objectives.DETERMINISTIC,
            settings=st_marl.STMARLSettings,
            communication=Communication(
                explicit=True, targeted=False, aggregation="graph attention + LSTM", graph_based=True, delayed=False
            ),
            agent_count_free=st_marl.agent_count_free,
            sequence_length=st_marl.sequence_length,
        ),
        Algorithm(
            "intention_sharing",
            "Intention Sharing: messages attend over steps imagined with learned models (section 4.4.1)",
            intention_sharing.build,
            objectives.DETERMINISTIC,
            settings=intention_sharing.IntentionSharingSettings,
            communication=Communication(
                explicit=True, targeted=False, aggregation="attention over imagined steps", delayed=False
            ),
            corruptible=True,
        ),
    )
}


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; available: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


__all__ = ["ALGORITHMS", "ActorCritic", "Algorithm", "Communication", "NoSettings", "everyone", "get", "with_agent_id"]
