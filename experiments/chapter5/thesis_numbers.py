"""The numbers chapter 5 of the thesis publishes, as data (shared/reference/thesis.txt).

Every cell is ``(mean, std)`` as printed, digit for digit. tests/test_chapter5_experiments.py
checks each against the text of the thesis when it is present.

Sources (line numbers of thesis.txt):

- ``TABLE_5_4[condition][algorithm][metric]``: table 5.4 (section 5.4, lines 1309-1341), nine
  algorithms on the six conditions, "Reward" (``return``) and "# Reached Targets"
  (``targets_reached``, the environment's metric of that name).
- ``SEEDS``: section 5.4 (line 1305): 1, 2001, 4001, 6001, 8001.
- ``BEST_NAMED``: the algorithms section 5.5 names as the best of each condition (lines
  1346-1351), for the verdicts of `statistics.thesis_claims`.

Cells that look wrong in the text (stored as printed): MD-MADDPG's reward standard deviation
on Low Battery and on Extreme Conditions is the same ``11.8`` (every other reward's is 58 to
133); its targets' ``0.60`` repeats too. The thesis never says how many episodes it trains
(budgets.py decides).
"""

from __future__ import annotations

Cell = tuple[float, float]

SEEDS: tuple[int, ...] = (1, 2001, 4001, 6001, 8001)
#: Table 5.4's rows, in its order; the registry's names.
THESIS_ALGORITHMS: tuple[str, ...] = (
    "ddpg", "maddpg", "maac", "tarmac", "when2com", "st_marl", "md_maddpg", "cdc", "intention_sharing",
)  # fmt: skip
ALGORITHM_LABELS: dict[str, str] = {
    "ddpg": "DDPG", "maddpg": "MADDPG", "maac": "MAAC", "tarmac": "TarMAC", "when2com": "When2Com",
    "st_marl": "ST-MARL", "md_maddpg": "MD-MADDPG", "cdc": "CDC", "intention_sharing": "IS",
}  # fmt: skip
#: Table 5.4's conditions, in its order, as the registry names them (envs/drones).
CONDITION_LABELS: dict[str, str] = {
    "drones_normal": "Normal conditions",
    "drones_partial": "Partial Observability",
    "drones_wind": "Strong Wind",
    "drones_low_battery": "Low Battery",
    "drones_moving": "Moving targets",
    "drones_extreme": "Extreme conditions",
}
METRICS: tuple[str, ...] = ("return", "targets_reached")
METRIC_LABELS: dict[str, str] = {"return": "Reward", "targets_reached": "# Reached Targets"}


def _rows(*cells: tuple[Cell, Cell]) -> dict[str, dict[str, Cell]]:
    """Table 5.4's rows of one condition, (reward, targets) in THESIS_ALGORITHMS' order."""
    return {algo: dict(zip(METRICS, pair)) for algo, pair in zip(THESIS_ALGORITHMS, cells, strict=True)}


TABLE_5_4: dict[str, dict[str, dict[str, Cell]]] = {
    "drones_normal": _rows(
        ((-117.46, 121.49), (1.35, 0.66)),
        ((-93.56, 65.78), (1.38, 0.56)),
        ((-87.65, 72.73), (2.9, 0.33)),
        ((-109.15, 76.1), (1.56, 0.44)),
        ((-112.68, 82.88), (1.51, 0.51)),
        ((-103.25, 81.52), (1.81, 0.88)),
        ((-110.30, 62.12), (1.78, 0.59)),
        ((-111.13, 68.12), (1.91, 0.39)),
        ((-94.39, 60.31), (1.29, 0.39)),
    ),
    "drones_partial": _rows(
        ((-156.19, 77.93), (0.72, 0.65)),
        ((-110.24, 79.41), (0.99, 0.58)),
        ((-100.86, 80.63), (1.88, 0.33)),
        ((-98.4, 80.53), (2.67, 0.6)),
        ((-99.56, 75.35), (2.51, 0.7)),
        ((-102.17, 132.85), (1.01, 0.77)),
        ((-101.88, 70.7), (1.56, 0.49)),
        ((-99.66, 76.1), (2.34, 0.55)),
        ((-101.15, 85.86), (1.35, 0.74)),
    ),
    "drones_wind": _rows(
        ((-121.83, 92.39), (1.42, 0.92)),
        ((-110.27, 92.50), (1.50, 0.86)),
        ((-105.63, 92.38), (2.51, 0.66)),
        ((-106.21, 90.7), (2.60, 0.81)),
        ((-122.16, 92.85), (1.19, 0.99)),
        ((-125.46, 100.58), (1.07, 0.71)),
        ((-122.41, 95.55), (1.08, 0.69)),
        ((-105.96, 95.92), (2.49, 0.74)),
        ((-121.59, 99.85), (1.4, 0.55)),
    ),
    "drones_low_battery": _rows(
        ((-123.21, 93.94), (1.11, 0.74)),
        ((-108.58, 106.41), (1.44, 0.77)),
        ((-104.53, 92.85), (1.70, 0.79)),
        ((-113.05, 103.39), (1.14, 0.75)),
        ((-108.2, 96.45), (1.63, 0.86)),
        ((-123.79, 103.62), (0.63, 0.72)),
        ((-122.88, 11.8), (1.73, 0.60)),
        ((-109.31, 70.7), (1.91, 0.63)),
        ((-120.65, 101.87), (1.13, 0.78)),
    ),
    "drones_moving": _rows(
        ((-143.66, 119.93), (1.30, 0.64)),
        ((-103.76, 74.88), (1.04, 0.71)),
        ((-96.08, 77.44), (2.21, 0.2)),
        ((-98.83, 76.28), (2.20, 0.73)),
        ((-110.09, 76.93), (1.16, 0.8)),
        ((-93.37, 85.53), (2.42, 0.83)),
        ((-120.64, 97.78), (1.45, 0.13)),
        ((-94.52, 58.66), (2.22, 0.59)),
        ((-94.32, 75.95), (2.51, 0.74)),
    ),
    "drones_extreme": _rows(
        ((-167.06, 110.03), (0.75, 0.78)),
        ((-134.7, 119.76), (1.1, 0.72)),
        ((-121.84, 110.5), (1.46, 0.9)),
        ((-125.23, 106.44), (1.4, 0.94)),
        ((-122.25, 115.74), (1.56, 0.9)),
        ((-141.67, 91.72), (1.1, 0.51)),
        ((-142.88, 11.8), (1.23, 0.60)),
        ((-129.11, 100.47), (1.41, 0.82)),
        ((-134.22, 132.99), (1.36, 0.61)),
    ),
}

#: Section 5.5's words on each condition's best algorithms.
BEST_NAMED: dict[str, tuple[str, ...]] = {
    "drones_normal": ("maac", "cdc", "maddpg", "intention_sharing"),
    "drones_partial": ("tarmac", "cdc", "when2com"),
    "drones_wind": ("maac", "cdc", "tarmac"),
    "drones_low_battery": ("maac", "maddpg", "when2com"),
    "drones_moving": ("st_marl", "intention_sharing"),
    "drones_extreme": ("maac", "when2com"),
}
