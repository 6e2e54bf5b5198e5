"""The numbers chapter 4 of the thesis publishes, as data (shared/reference/thesis.txt).

Every cell is ``(mean, std)`` as printed, digit for digit (``3.6`` stays ``3.6``, ``50`` is
``50.0``). Where the thesis prints the standard deviation in brackets (``-40.7 ± (5.33)``:
When2Com, TarMAC and IS in table 4.1, every cell of tables 4.4 and 4.5) the number is stored
the same; the brackets carry no other meaning the text explains. tests/test_chapter4_experiments.py
checks every cell against the text of the thesis when it is present.

Sources (line numbers of thesis.txt):

- ``TABLE_4_1[(env, n_agents)][algorithm][metric]``: table 4.1 (section 4.4.1, lines 909-955),
  nine algorithms on the eight settings, the best model by training reward evaluated over
  100 episodes for each of 5 seeds.
- ``TABLE_4_3[n_agents][algorithm]``: table 4.3 (section 4.4.2, lines 1037-1047), DDPG and CDC
  trained with 4 agents on Dynamic Pack Control and tested with 3 to 8: the farthest agent's
  distance to the landmark.
- ``TABLE_4_4[(env, n_agents)][moment]``: table 4.4 (section 4.5, lines 1090-1100), degree
  centrality of CDC's graphs at the first and the last step of the execution episodes.
- ``TABLE_4_5[threshold][metric]``: table 4.5 (section 4.6.2, lines 1152-1162), CDC on Formation
  Control N = 4 with the heat kernel's threshold s.
- ``EPISODES[(env, preset)]``: section 4.3.2 (line 895), training episodes.
- ``SEEDS``: section 4.3.2 (line 899).

Metric names: ``return`` is "Reward"; ``collisions`` "# collisions"; ``distance`` "Distance"
(Navigation: the landmarks' nearest-agent distances summed, the reward's own term; Pack: the
farthest agent's distance to the landmark); ``time_to_solve`` "Time"; ``success`` "Success
Rate"; ``caught`` "Targets caught". These are the environments' own names (envs/README.md).

Cells that look wrong in the text (stored as printed):

- Table 4.1, Dynamic Pack Control N = 8, When2Com repeats its N = 4 standard deviations and
  distance and targets exactly (``1.32 ± (0.33)``, ``0.02 ± (0.14)``, reward std ``73.58``),
  and TarMAC's N = 4 reward std is that same ``73.58``: possibly copied cells.
- Table 4.1, Dynamic Pack Control N = 4, MADDPG ``0.2 ± 0.13`` targets caught fits no reward
  (envs/swarm/control.py: 0.02 would); a likely misprint.
- Table 4.1, Line Control N = 4, When2Com, TarMAC and IS time ``46 ± (0.0)``, ``47.00 ± (0.0)``,
  ``45.20 ± (0.0)``: a time below 50 with no spread while the success rate is not 1.
- Table 4.1, Navigation Control N = 3, the distances (``4.09 ± 6.92`` for DDPG) fit no
  reduction of the reward's distance term (envs/navigation/navigation_control.py).
- Table 4.3's N = 4 row is table 4.1's Pack N = 4 distance for DDPG and CDC: the same runs.
- Table 4.5's s = 0.05 row is table 4.1's CDC on Formation Control N = 4 (the same runs) but
  for the success rate's standard deviation, ``0.1`` there and ``0.12`` in table 4.1.
"""

from __future__ import annotations

Cell = tuple[float, float]

#: Every algorithm of table 4.1, in its order; ours grow into it (`ALGORITHMS` in __main__.py).
THESIS_ALGORITHMS: tuple[str, ...] = (
    "ddpg",
    "maddpg",
    "commnet",
    "maac",
    "st_marl",
    "when2com",
    "tarmac",
    "intention_sharing",
    "cdc",
)
ALGORITHM_LABELS: dict[str, str] = {
    "ddpg": "DDPG",
    "maddpg": "MADDPG",
    "commnet": "CommNet",
    "maac": "MAAC",
    "st_marl": "ST-MARL",
    "when2com": "When2Com",
    "tarmac": "TarMAC",
    "intention_sharing": "IS",
    "cdc": "CDC",
}

#: Table 4.1's eight settings, (environment, number of agents), in its order; basic then scalable.
SETTINGS: tuple[tuple[str, int], ...] = (
    ("navigation_control", 3),
    ("navigation_control", 10),
    ("formation_control", 4),
    ("formation_control", 10),
    ("line_control", 4),
    ("line_control", 10),
    ("pack_control", 4),
    ("pack_control", 8),
)
ENV_LABELS: dict[str, str] = {
    "navigation_control": "Navigation Control",
    "formation_control": "Formation Control",
    "line_control": "Line Control",
    "pack_control": "Dynamic Pack Control",
}
#: Table 4.1's metrics of each environment, the reward first.
ENV_METRICS: dict[str, tuple[str, ...]] = {
    "navigation_control": ("return", "collisions", "distance"),
    "formation_control": ("return", "time_to_solve", "success"),
    "line_control": ("return", "time_to_solve", "success"),
    "pack_control": ("return", "distance", "caught"),
}
METRIC_LABELS: dict[str, str] = {
    "return": "Reward",
    "collisions": "# collisions",
    "distance": "Distance",
    "time_to_solve": "Time",
    "success": "Success Rate",
    "caught": "Targets caught",
}

#: Section 4.3.2: "the number E of episodes is set to 50,000 for the basic versions (30,000 for
#: scalable versions), while for Navigation Control is set to 100,000 (30,000 for scalable versions)".
EPISODES: dict[tuple[str, str], int] = {
    ("navigation_control", "basic"): 100_000,
    ("navigation_control", "scalable"): 30_000,
    ("formation_control", "basic"): 50_000,
    ("formation_control", "scalable"): 30_000,
    ("line_control", "basic"): 50_000,
    ("line_control", "scalable"): 30_000,
    ("pack_control", "basic"): 50_000,
    ("pack_control", "scalable"): 30_000,
}
#: Section 4.3.2: "5 times with different seeds (1,2001,4001,6001,8001)".
SEEDS: tuple[int, ...] = (1, 2001, 4001, 6001, 8001)
#: Section 4.4.1: "executing the best model ... for an additional 100 episodes", per seed.
TEST_EPISODES = 100


def _row(*cells: Cell) -> tuple[Cell, ...]:
    return cells


# Each row: the basic setting's three metrics, then the scalable one's, as the table prints them.
_TABLE_4_1_ROWS: dict[str, dict[str, tuple[Cell, ...]]] = {
    "navigation_control": {
        "ddpg": _row((-57.3, 9.94), (1.24, 0.39), (4.09, 6.92), (-115.93, 21.26), (8.83, 6.41), (3.6, 0.85)),
        "maddpg": _row((-45.23, 6.59), (0.77, 0.24), (3.16, 5.74), (-112.17, 13.23), (12.29, 7.45), (3.44, 0.53)),
        "commnet": _row((-48.95, 6.25), (0.92, 0.24), (3.49, 5.09), (-104.49, 10.45), (12.21, 6.87), (3.14, 0.41)),
        "maac": _row((-43.18, 6.44), (0.71, 0.24), (1.46, 2.97), (-107.38, 11.81), (9.04, 6.46), (3.26, 0.46)),
        "st_marl": _row((-55.36, 8.17), (1.54, 3.56), (1.2, 0.33), (-110.69, 15.75), (32.73, 32.77), (3.27, 0.57)),
        "when2com": _row((-40.7, 5.33), (0.61, 0.21), (1.06, 3.26), (-112.51, 14.48), (13.68, 11.29), (3.45, 0.57)),
        "tarmac": _row((-44.9, 6.22), (0.77, 0.24), (2.14, 4.36), (-110.67, 13.76), (9.81, 7.66), (3.39, 0.54)),
        "intention_sharing": _row((-42.6, 6.70), (0.70, 0.29), (1.22, 3.56), (-111.67, 9.18), (12.28, 7.27), (3.39, 0.68)),
        "cdc": _row((-39.16, 4.77), (0.56, 0.19), (0.4, 1.66), (-102.68, 10.1), (9.03, 9.36), (3.06, 0.4)),
    },
    "formation_control": {
        "ddpg": _row((-39.43, 12.37), (50, 0.0), (0, 0.0), (-49.27, 6.11), (50, 0.0), (0, 0.0)),
        "maddpg": _row((-19.86, 6.04), (50, 0.0), (0, 0.0), (-20.65, 7.11), (50, 0.0), (0, 0.0)),
        "commnet": _row((-7.77, 2.06), (45.8, 10.19), (0.18, 0.38), (-10.22, 1.03), (48.89, 5.5), (0.04, 0.2)),
        "maac": _row((-5.77, 1.53), (26.66, 17.2), (0.66, 0.47), (-9.63, 1.35), (50, 0.0), (0, 0.0)),
        "st_marl": _row((-20.24, 3.0), (50, 0.0), (0, 0.0), (-19.81, 5.74), (50, 0.0), (0, 0.0)),
        "when2com": _row((-17.00, 4.16), (48.21, 10.11), (0.12, 0.31), (-18.49, 1.23), (48.72, 0.9), (0.01, 0.1)),
        "tarmac": _row((-14.25, 2.58), (47.35, 12.87), (0.13, 0.45), (-19.06, 1.23), (49.44, 5.6), (0.01, 0.1)),
        "intention_sharing": _row((-18.72, 3.43), (49.79, 9.96), (0.1, 0.41), (-18.30, 4.36), (50, 0.0), (0, 0.0)),
        "cdc": _row((-4.22, 1.46), (11.82, 5.49), (0.99, 0.12), (-7.51, 1.06), (15.21, 9.23), (0.99, 0.1)),
    },
    "line_control": {
        "ddpg": _row((-33.45, 10.58), (49.99, 0.22), (0, 0.0), (-68.19, 10.2), (50, 0.0), (0, 0.0)),
        "maddpg": _row((-18.75, 2.32), (47.32, 9.14), (0.08, 0.27), (-12.69, 2.11), (48.48, 7.12), (0.04, 0.21)),
        "commnet": _row((-10.99, 2.24), (46.97, 8.93), (0.12, 0.33), (-9.58, 1.28), (37.73, 14.85), (0.47, 0.5)),
        "maac": _row((-7.38, 2.09), (17.08, 12.17), (0.89, 0.32), (-8.58, 1.52), (22.55, 16.09), (0.76, 0.43)),
        "st_marl": _row((-23.87, 7.77), (50, 0.0), (0, 0.0), (-19.24, 6.26), (50, 0.0), (0, 0.0)),
        "when2com": _row((-16.45, 3.01), (46, 0.0), (0.11, 0.3), (-10.1, 2.8), (49.55, 4.24), (0.01, 0.12)),
        "tarmac": _row((-17.75, 4.24), (47.00, 0.0), (0.09, 0.31), (-11.83, 1.63), (49.91, 1.12), (0.01, 0.09)),
        "intention_sharing": _row((-16.11, 4.24), (45.20, 0.0), (0.10, 0.15), (-11.90, 1.52), (49.84, 1.15), (0.01, 0.03)),
        "cdc": _row((-5.97, 1.73), (10.42, 5.58), (0.98, 0.13), (-7.96, 1.19), (15.06, 12.02), (0.91, 0.29)),
    },
    "pack_control": {
        "ddpg": _row((-224.77, 87.65), (3.52, 1.67), (0, 0.0), (-279.67, 70.18), (4.58, 1.4), (0, 0.0)),
        "maddpg": _row((-116.15, 71.37), (1.46, 0.72), (0.2, 0.13), (-110.86, 28.66), (1.22, 0.28), (0.0, 0.05)),
        "commnet": _row((293.35, 446.89), (1.11, 0.12), (0.81, 0.89), (-76.18, 138.73), (1.13, 0.25), (0.07, 0.28)),
        "maac": _row((-95.29, 61.65), (1.25, 0.21), (0.01, 0.12), (-105.15, 46.42), (1.15, 0.28), (0.01, 0.09)),
        "st_marl": _row((-107.02, 71.84), (1.26, 0.3), (0.02, 0.14), (-123.91, 16.89), (1.42, 0.36), (0, 0.0)),
        "when2com": _row((-108.47, 73.58), (1.32, 0.33), (0.02, 0.14), (-111.47, 73.58), (1.32, 0.33), (0.02, 0.14)),
        "tarmac": _row((50.47, 73.58), (1.20, 0.21), (0.3, 0.55), (-78.18, 42.5), (1.18, 0.76), (0.05, 0.21)),
        "intention_sharing": _row((235.74, 446.89), (1.06, 0.35), (0.80, 0.63), (50.19, 310.44), (1.10, 0.29), (0.34, 0.98)),
        "cdc": _row((369.5, 463.92), (1.09, 0.1), (0.96, 0.93), (58.03, 279.05), (1.12, 0.14), (0.35, 0.56)),
    },
}


def _table_4_1() -> dict[tuple[str, int], dict[str, dict[str, Cell]]]:
    table: dict[tuple[str, int], dict[str, dict[str, Cell]]] = {}
    for (env, n_agents), half in zip(SETTINGS, (0, 1) * 4):
        metrics = ENV_METRICS[env]
        table[env, n_agents] = {
            algo: {metric: (float(m), float(s)) for metric, (m, s) in zip(metrics, cells[3 * half : 3 * half + 3])}
            for algo, cells in _TABLE_4_1_ROWS[env].items()
        }
    return table


TABLE_4_1: dict[tuple[str, int], dict[str, dict[str, Cell]]] = _table_4_1()

#: Table 4.3: trained on Dynamic Pack Control with 4 agents, tested with 3 to 8; the farthest
#: agent's distance to the landmark.
TABLE_4_3: dict[int, dict[str, Cell]] = {
    3: {"ddpg": (2.34, 0.61), "cdc": (1.06, 0.12)},
    4: {"ddpg": (3.52, 1.67), "cdc": (1.09, 0.1)},
    5: {"ddpg": (3.90, 1.68), "cdc": (1.08, 0.15)},
    6: {"ddpg": (4.44, 1.7), "cdc": (1.08, 0.18)},
    7: {"ddpg": (5.21, 1.98), "cdc": (1.12, 0.12)},
    8: {"ddpg": (6.49, 2.17), "cdc": (1.13, 0.11)},
}
TABLE_4_3_TRAINED = ("pack_control", 4)

#: Table 4.4: degree centrality (mean ± (std) over the nodes) of CDC's graphs.
TABLE_4_4: dict[tuple[str, int], dict[str, Cell]] = {
    ("navigation_control", 10): {"first": (1.7, 1.5), "last": (2.4, 0.5)},
    ("line_control", 10): {"first": (2.5, 0.9), "last": (1.8, 0.4)},
    ("formation_control", 10): {"first": (2.2, 1.7), "last": (2.1, 0.3)},
    ("pack_control", 8): {"first": (1.4, 0.91), "last": (1.6, 1.4)},
}

#: Table 4.5: CDC on Formation Control N = 4 with the heat kernel's threshold s (eq. 4.5).
TABLE_4_5: dict[float, dict[str, Cell]] = {
    0.01: {"return": (-4.48, 1.62), "time_to_solve": (13.52, 9.83), "success": (0.93, 0.21)},
    0.025: {"return": (-4.33, 1.28), "time_to_solve": (14.01, 9.74), "success": (0.94, 0.24)},
    0.05: {"return": (-4.22, 1.46), "time_to_solve": (11.82, 5.49), "success": (0.99, 0.1)},
    0.075: {"return": (-4.34, 1.43), "time_to_solve": (12.88, 9.13), "success": (0.95, 0.22)},
    0.1: {"return": (-4.31, 1.57), "time_to_solve": (12.52, 8.39), "success": (0.96, 0.2)},
}
THRESHOLD_SETTING = ("formation_control", 4)
DEFAULT_THRESHOLD = 0.05  # section 4.3.2: "a threshold for getting stable values set to s = 0.05"
