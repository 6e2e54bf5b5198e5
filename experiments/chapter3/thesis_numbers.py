"""The numbers chapter 3 of the thesis publishes, as data (shared/reference/thesis.txt).

Every cell is ``(mean, std)`` as printed, ``std`` is ``None`` where the thesis prints a bare
number, and the whole cell is ``None`` where it prints NA. Values are copied digit for digit
(``-2.7`` stays ``-2.7``, ``0.051`` stays ``0.051``); tests/test_chapter3_analysis.py checks
them against the text of the thesis when it is present.

Sources (line numbers of thesis.txt):

- ``TABLE_3_1[env][metric][algorithm]``: table 3.1 (section 3.4.1, lines 418-437), six
  environments, five algorithms, evaluation over 1,000 episodes after training.
- ``TABLE_3_2[n_agents][metric][algorithm]``: table 3.2 (section 3.4.3, lines 453-468),
  Cooperative Navigation with 3 to 6 agents.
- ``TABLE_3_3[n_agents][metric][algorithm]``: table 3.3 (section 3.4.3, lines 472-487),
  Partially Observable CN with 3 to 6 agents.
- ``TABLE_3_4[env][metric][variant]``: table 3.4 (section 3.6.1, lines 529-548), ablations.
- ``TABLE_3_5[env][metric]``: table 3.5 (section 3.6.2, lines 552-571), MD-MADDPG with
  N(0, 1) noise added to the memory at test time.
- ``MANOVA_P_VALUES``: section 3.6.3 and figures 3.5, 3.6 (the text writes "0,8357").
- ``BEST_MEMORY_SIZE``: section 3.4.2 and figure 3.7 (the figure's points are not printed).
- ``PCA_EXPLAINED_VARIANCE_AT_LEAST``: section 3.5 (three PCs explain over 80% "in all cases").

Metric names: ``return`` is the tables' "Reward"; ``distance`` is "Average distance", which
for Sequential and Swapping CN is on another scale (hundreds) and, as the text of 3.4.1 says
("the average distance travelled by the agents"), a path length; ``collisions`` is
"# collisions"; ``sync_occupations`` / ``not_sync_occupations`` are "# sync occup." /
"# not sync occup."; ``food`` / ``poison`` are "# food targets" / "# poison targets".
``ENV_METRIC_NAMES`` maps these to the names the environments of this repository use.

Cells that are ambiguous or look wrong in the text (stored as printed):

- Table 3.1, CN, CommNet, Average distance: ``-0.35 ± 0.13``, a negative distance; probably a
  stray sign (0.35), but kept as printed.
- Table 3.1, CN, MADDPG, distance ``0.15 ± 0.051``: the only std with three decimals.
- Table 3.1, PO CN, MAAC, collisions ``0.58 ± 0.31`` repeats the mean of CN's MAAC cell
  (``0.58 ± 1.42``) with a std far below every other collision std; possibly a copy error.
- Table 3.4, Waterworld, no write, Reward: ``21.95`` with no std (stored ``(21.95, None)``).
- Table 3.4, Sync CN, no write, Reward: printed ``-16 ± 0.1`` (stored ``-16.0``).
- Table 3.4's MD-MADDPG column equals table 3.1's MD-MADDPG column cell for cell (tested): the
  same runs, consistent.
- Table 3.5: the CN rows repeat other cells exactly (Reward ``-2.28 ± 0.1`` is table 3.4's
  no-context cell; distance ``0.15 ± 0.051`` and collisions ``0.11 ± 0.76`` are table 3.1's
  MADDPG cells) and the PO-CN rows equal table 3.4's no-context PO-CN rows; possibly copied.
- Section 3.6.1's text says that without the context vector on Sync CN "sync occupations worsen
  (... five times) and sync occupations improve (... twice)", which contradicts itself and
  table 3.4 (no-context sync occupations are higher, 51.61 versus 31.6); the table is used.
- Table 3.3, 6 agents, MD-MADDPG Reward ``-39.83 ± 2.29`` is about twice every other method's,
  against the text's "competitive performance"; kept as printed.
"""

from __future__ import annotations

from typing import Optional

Cell = Optional[tuple[float, Optional[float]]]

ALGORITHMS: tuple[str, ...] = ("maddpg", "ma_maddpg", "commnet", "maac", "md_maddpg")
ALGORITHM_LABELS: dict[str, str] = {
    "maddpg": "MADDPG",
    "ma_maddpg": "MA-MADDPG",
    "commnet": "CommNet",
    "maac": "MAAC",
    "md_maddpg": "MD-MADDPG",
}
VARIANTS: tuple[str, ...] = ("no_context", "no_read", "no_write", "md_maddpg")
VARIANT_LABELS: dict[str, str] = {
    "no_context": "no context",
    "no_read": "no read",
    "no_write": "no write",
    "md_maddpg": "MD-MADDPG",
}
ENVS: tuple[str, ...] = ("cn", "po_cn", "sync_cn", "sequential_cn", "swapping_cn", "waterworld")
ENV_LABELS: dict[str, str] = {
    "cn": "CN",
    "po_cn": "PO CN",
    "sync_cn": "Sync CN",
    "sequential_cn": "Sequential CN",
    "swapping_cn": "Swapping CN",
    "waterworld": "Waterworld",
}
METRIC_LABELS: dict[str, str] = {
    "return": "Reward",
    "distance": "Average distance",
    "collisions": "# collisions",
    "sync_occupations": "# sync occup.",
    "not_sync_occupations": "# not sync occup.",
    "food": "# food targets",
    "poison": "# poison targets",
}
#: The rows each environment has in tables 3.1, 3.4 and 3.5, in the printed order.
ENV_METRICS: dict[str, tuple[str, ...]] = {
    "cn": ("return", "distance", "collisions"),
    "po_cn": ("return", "distance", "collisions"),
    "sync_cn": ("return", "sync_occupations", "not_sync_occupations"),
    "sequential_cn": ("return", "distance"),
    "swapping_cn": ("return", "distance"),
    "waterworld": ("return", "food", "poison"),
}
#: The rows of tables 3.2 and 3.3, for every number of agents.
SCALING_METRICS: tuple[str, ...] = ("return", "distance", "collisions")
N_AGENTS: tuple[int, ...] = (3, 4, 5, 6)

#: Table metric -> the metric name in `env.metrics` of this repository's environments, per env
#: (as of writing: envs/navigation and envs/waterworld).
ENV_METRIC_NAMES: dict[str, dict[str, str]] = {
    "cn": {"return": "return", "distance": "distance", "collisions": "collisions"},
    "po_cn": {"return": "return", "distance": "distance", "collisions": "collisions"},
    "sync_cn": {"return": "return", "sync_occupations": "sync_occupation", "not_sync_occupations": "not_sync_occupation"},
    "sequential_cn": {"return": "return", "distance": "distance_travelled"},
    "swapping_cn": {"return": "return", "distance": "distance_travelled"},
    "waterworld": {"return": "return", "food": "food", "poison": "poison"},
}


def _row(columns: tuple[str, ...], *cells: Cell) -> dict[str, Cell]:
    """One printed row of a table, its cells in the printed column order."""
    if len(cells) != len(columns):
        raise ValueError(f"a row of {len(columns)} columns got {len(cells)} cells")
    return dict(zip(columns, cells))


def _algos(*cells: Cell) -> dict[str, Cell]:
    return _row(ALGORITHMS, *cells)


def _variants(*cells: Cell) -> dict[str, Cell]:
    return _row(VARIANTS, *cells)


NA = None

# Table 3.1            MADDPG             MA-MADDPG          CommNet            MAAC               MD-MADDPG
TABLE_3_1: dict[str, dict[str, dict[str, Cell]]] = {
    "cn": {
        "return": _algos((-2.30, 0.11), (-2.29, 0.10), (-2.7, 0.26), (-4.72, 1.35), (-2.27, 0.10)),
        "distance": _algos((0.15, 0.051), (0.14, 0.05), (-0.35, 0.13), (1.36, 0.67), (0.13, 0.05)),
        "collisions": _algos((0.11, 0.76), (0.17, 0.90), (0.19, 1.06), (0.58, 1.42), (0.12, 0.82)),
    },
    "po_cn": {
        "return": _algos((-2.62, 0.34), (-2.67, 0.38), (-2.78, 0.43), (-3.17, 0.62), (-2.68, 0.46)),
        "distance": _algos((0.30, 0.17), (0.33, 0.19), (0.39, 0.21), (1.26, 2.53), (0.34, 0.22)),
        "collisions": _algos((0.55, 1.64), (0.14, 0.69), (0.37, 1.48), (0.58, 0.31), (0.26, 1.06)),
    },
    "sync_cn": {
        "return": _algos((75.83, 72.23), (192.92, 29.78), (188.02, 35.41), (161.35, 80.03), (92.90, 69.78)),
        "sync_occupations": _algos((26.71, 19.86), (53.96, 20.16), (3.62, 12.14), (139.56, 63.55), (31.6, 19.34)),
        "not_sync_occupations": _algos((21.36, 16.60), (41.75, 56.25), (46.35, 29.47), (44.84, 58.71), (17.58, 12.00)),
    },
    "sequential_cn": {
        "return": _algos((125.98, 33.4), (117.52, 35.62), (131.67, 19.48), (90.11, 21.33), (130.15, 35.19)),
        "distance": _algos((260.16, 14.41), (114.7, 45.71), (102.63, 34.96), (101.11, 40.71), (99.15, 50.59)),
    },
    "swapping_cn": {
        "return": _algos((125.60, 50.13), (86.99, 68.52), (109.55, 56.64), (75.71, 69.80), (129.63, 47.26)),
        "distance": _algos((76.70, 30.24), (132.77, 89.98), (123.54, 84.9), (152.7, 43.72), (53.21, 40.80)),
    },
    "waterworld": {
        "return": _algos((262.29, 141.07), (99.31, 118.31), (139.29, 121.42), NA, (503.96, 103.91)),
        "food": _algos((13.91, 7.30), (5.25, 6.07), (10.2, 7.1), NA, (26.25, 5.41)),
        "poison": _algos((8.61, 3.32), (5.34, 2.45), (8.01, 5.22), NA, (7.77, 2.95)),
    },
}

# Table 3.2: Cooperative Navigation with more agents.
TABLE_3_2: dict[int, dict[str, dict[str, Cell]]] = {
    3: {
        "return": _algos((-4.02, 0.32), (-4.03, 0.29), (-4.66, 0.35), (-7.38, 1.28), (-3.75, 0.21)),
        "distance": _algos((0.34, 0.1), (0.34, 0.09), (0.53, 0.11), (1.45, 0.43), (0.25, 0.07)),
        "collisions": _algos((1.24, 3.76), (1.18, 2.2), (5.94, 11.0), (2.95, 5.04), (1.15, 2.34)),
    },
    4: {
        "return": _algos((-6.86, 0.68), (-7.0, 0.77), (-7.47, 0.64), (-12.82, 1.87), (-6.12, 0.52)),
        "distance": _algos((0.7, 0.17), (0.73, 0.19), (0.81, 0.18), (2.19, 0.47), (0.51, 0.12)),
        "collisions": _algos((7.44, 14.82), (9.47, 19.14), (23.05, 31.04), (4.43, 6.01), (7.3, 17.53)),
    },
    5: {
        "return": _algos((-11.46, 1.35), (-11.94, 1.38), (-11.52, 1.1), (-16.92, 3.41), (-11.44, 1.48)),
        "distance": _algos((1.26, 0.27), (1.35, 0.29), (1.21, 0.22), (2.37, 0.68), (1.26, 0.29)),
        "collisions": _algos((13.88, 19.94), (16.94, 28.21), (42.52, 36.86), (5.24, 6.53), (13.73, 22.98)),
    },
    6: {
        "return": _algos((-18.23, 2.48), (-19.07, 2.06), (-18.21, 2.24), (-29.11, 5.46), (-18.08, 2.32)),
        "distance": _algos((2.0, 0.41), (2.13, 0.35), (1.93, 0.37), (3.83, 0.91), (1.96, 0.38)),
        "collisions": _algos((23.43, 26.02), (30.72, 33.47), (59.9, 30.03), (11.04, 10.11), (31.06, 35.49)),
    },
}

# Table 3.3: Partially Observable Cooperative Navigation with more agents.
TABLE_3_3: dict[int, dict[str, dict[str, Cell]]] = {
    3: {
        "return": _algos((-4.66, 0.76), (-4.96, 0.95), (-5.15, 0.86), (-6.73, 1.44), (-4.97, 0.94)),
        "distance": _algos((0.54, 0.25), (0.65, 0.31), (0.7, 0.29), (1.21, 0.47), (0.65, 0.31)),
        "collisions": _algos((2.35, 4.76), (1.54, 4.5), (4.18, 7.76), (9.61, 13.28), (2.35, 4.61)),
    },
    4: {
        "return": _algos((-8.11, 1.37), (-7.56, 1.17), (-9.05, 1.49), (-10.79, 2.07), (-8.17, 1.44)),
        "distance": _algos((1.02, 0.34), (0.88, 0.29), (1.19, 0.36), (1.68, 0.51), (1.04, 0.36)),
        "collisions": _algos((4.97, 7.56), (2.82, 5.47), (29.5, 28.71), (7.03, 7.18), (2.89, 5.24)),
    },
    5: {
        "return": _algos((-16.33, 3.06), (-16.56, 2.53), (-15.79, 2.61), (-16.59, 3.11), (-15.29, 3.07)),
        "distance": _algos((0.66, 0.18), (1.68, 0.5), (1.48, 0.51), (6.13, 7.44), (0.61, 0.18)),
        "collisions": _algos((7.86, 8.38), (15.64, 17.38), (67.01, 44.81), (2.31, 0.62), (3.38, 4.2)),
    },
    6: {
        "return": _algos((-18.69, 3.18), (-20.24, 2.62), (-17.11, 2.86), (-21.3, 4.61), (-39.83, 2.29)),
        "distance": _algos((2.09, 0.53), (2.31, 0.43), (1.72, 0.47), (2.53, 0.76), (5.63, 0.38)),
        "collisions": _algos((13.14, 13.21), (35.38, 19.84), (76.64, 48.27), (8.99, 8.63), (6.47, 6.1)),
    },
}

# Table 3.4             no context          no read            no write          MD-MADDPG
TABLE_3_4: dict[str, dict[str, dict[str, Cell]]] = {
    "cn": {
        "return": _variants((-2.28, 0.1), (-35.13, 2.07), (-9.04, 5.37), (-2.27, 0.10)),
        "distance": _variants((0.14, 0.05), (16.57, 1.04), (3.51, 2.68), (0.13, 0.05)),
        "collisions": _variants((0.08, 0.59), (0.2, 0.96), (1.52, 3.32), (0.12, 0.82)),
    },
    "po_cn": {
        "return": _variants((-2.68, 0.45), (-5.4, 0.75), (-5.93, 0.07), (-2.68, 0.46)),
        "distance": _variants((0.34, 0.22), (1.7, 0.38), (1.96, 0.03), (0.34, 0.22)),
        "collisions": _variants((0.32, 1.14), (0.56, 1.61), (0.58, 1.56), (0.26, 1.06)),
    },
    "sync_cn": {
        "return": _variants((189.8, 38.39), (-16.5, 2.69), (-16.0, 0.1), (92.90, 69.78)),
        "sync_occupations": _variants((51.61, 58.65), (0.1, 0.72), (0.2, 0.92), (31.6, 19.34)),
        "not_sync_occupations": _variants((103.36, 61.23), (21.22, 59.75), (2.68, 2.9), (17.58, 12.00)),
    },
    "sequential_cn": {
        "return": _variants((113.33, 48.11), (-13.59, 0.77), (-13.85, 0.12), (130.15, 35.19)),
        "distance": _variants((129.79, 83.56), (377.73, 35.6), (391.75, 5.87), (99.15, 50.59)),
    },
    "swapping_cn": {
        "return": _variants((75.76, 66.49), (-15.53, 0.37), (-12.54, 2.52), (129.63, 47.26)),
        "distance": _variants((158.39, 108.42), (579.23, 10.02), (416.8, 86.15), (53.21, 40.80)),
    },
    "waterworld": {
        "return": _variants((31.31, 77.31), (-1.5, 2.33), (21.95, None), (503.96, 103.91)),
        "food": _variants((1.8, 4.04), (0.21, 0.11), (1.18, 1.12), (26.25, 5.41)),
        "poison": _variants((5.22, 2.95), (3.4, 2.22), (3.98, 2.28), (7.77, 2.95)),
    },
}

# Table 3.5: MD-MADDPG with Gaussian noise N(0, 1) added to the memory at test time.
TABLE_3_5: dict[str, dict[str, Cell]] = {
    "cn": {"return": (-2.28, 0.1), "distance": (0.15, 0.051), "collisions": (0.11, 0.76)},
    "po_cn": {"return": (-2.68, 0.45), "distance": (0.34, 0.22), "collisions": (0.32, 1.14)},
    "sync_cn": {"return": (187.17, 41.84), "sync_occupations": (33.27, 39.07), "not_sync_occupations": (102.61, 41.43)},
    "sequential_cn": {"return": (124.72, 30.28), "distance": (111.27, 52.66)},
    "swapping_cn": {"return": (124.93, 44.48), "distance": (112.44, 83.88)},
    "waterworld": {"return": (24.07, 26.61), "food": (1.65, 1.33), "poison": (10.37, 3.91)},
}

#: Section 3.6.3: MANOVA over seeds of MD-MADDPG's reward (figures 3.5 and 3.6).
MANOVA_P_VALUES: dict[str, float] = {"swapping_cn": 0.1267, "sequential_cn": 0.8357}
#: Section 3.4.2 / figure 3.7 (Swapping CN): the memory size with the highest reward.
BEST_MEMORY_SIZE: int = 200
#: Section 3.5: the first three PCs "cumulatively explain over 80% of variance in all cases".
PCA_EXPLAINED_VARIANCE_AT_LEAST: float = 0.8
