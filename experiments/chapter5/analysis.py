"""Chapter 5's figures of the statistics (statistics.py): interval estimates per condition,
performance profiles and the probability of improvement between every pair. matplotlib
only; every function takes arrays and writes a PNG."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.chapter4.analysis import save_panels  # noqa: E402
from experiments.chapter5.statistics import Interval  # noqa: E402


def interval_figure(path: str | Path, panels: Mapping[str, Mapping[str, Interval]], title: str, xlabel: str) -> Path:
    """One panel per condition (and the aggregate), one row per algorithm: a point estimate
    with its confidence interval. ``panels[panel][algorithm] = (estimate, low, high)``."""
    columns = min(4, len(panels))
    rows = -(-len(panels) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 0.35 * 9 * rows + 1.2), squeeze=False)
    for ax, (panel, intervals) in zip(axes.flat, panels.items()):
        names = list(intervals)
        y = np.arange(len(names))[::-1]
        estimate, low, high = (np.array([intervals[n][i] for n in names]) for i in range(3))
        ax.errorbar(estimate, y, xerr=[estimate - low, high - estimate], fmt="o", capsize=3)
        ax.set_yticks(y, names, fontsize=8)
        ax.set_title(panel, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.grid(alpha=0.3, axis="x")
    return save_panels(figure, axes, len(panels), path, title)


def profile_and_improvement_figure(
    path: str | Path,
    thresholds: np.ndarray,
    profiles: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    improvement: np.ndarray,
    names: list[str],
    title: str,
) -> Path:
    """Left: performance profiles (fraction of runs above each normalised score, with a
    bootstrap band). Right: P(row > column) aggregated over the conditions."""
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8))
    for name, (profile, low, high) in profiles.items():
        (line,) = left.plot(thresholds, profile, label=name)
        left.fill_between(thresholds, low, high, alpha=0.15, color=line.get_color())
    left.set_xlabel("normalised reward tau (random 0, scripted 1)")
    left.set_ylabel("fraction of runs with score > tau")
    left.grid(alpha=0.3)
    left.legend(fontsize=7)
    image = right.imshow(improvement, vmin=0, vmax=1, cmap="RdBu")
    right.set_xticks(range(len(names)), names, rotation=60, fontsize=8)
    right.set_yticks(range(len(names)), names, fontsize=8)
    for i in range(len(names)):
        for j in range(len(names)):
            if i != j:
                right.text(j, i, f"{improvement[i, j]:.2f}", ha="center", va="center", fontsize=6)
    right.set_title("P(row > column), averaged over the conditions", fontsize=9)
    figure.colorbar(image, ax=right, fraction=0.046)
    return save_panels(figure, np.array([left, right]), 2, path, title)
