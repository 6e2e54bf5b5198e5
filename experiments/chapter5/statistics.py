"""What a modern benchmark reports beside mean ± std (Agarwal et al. 2021, "Deep RL at the
edge of the statistical precipice", the `rliable` library's methods): interquartile means
with stratified bootstrap confidence intervals over runs, performance profiles, and the
probability of improvement of one algorithm over another.

A run is one seed: its score is the seed's mean over its test episodes. Scores are `[runs,
tasks]` arrays, a task being one of the six conditions. Where tasks are aggregated the
scores are normalised per task, 0 for the random policy and 1 for the scripted reference
(`normalise`), so that no condition's scale dominates.

Written here rather than taken from `rliable`: it is published only as a source archive
(installing it runs a build backend the hash-locked set-up cannot pin) and pulls arch,
pandas and seaborn for what is below, some sixty lines of numpy. The methods are rliable's:
IQM is scipy's 25% trimmed mean over all runs of all tasks; the stratified bootstrap
resamples runs with replacement within each task, independently per algorithm; intervals
are the bootstrap's percentiles; the probability of improvement is the Mann-Whitney
statistic P(X > Y) + P(X = Y) / 2 averaged over tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from scipy.stats import trim_mean

Scores = np.ndarray  # [runs, tasks]
Interval = tuple[float, float, float]  # point estimate, lower, upper


def iqm(scores: Scores) -> float:
    """The interquartile mean: the mean of the middle 50% of all runs of all tasks."""
    return float(trim_mean(np.asarray(scores, dtype=float).ravel(), proportiontocut=0.25))


def median_of_means(scores: Scores) -> float:
    """The median over tasks of each task's mean over runs (rliable's aggregate median)."""
    return float(np.median(np.asarray(scores, dtype=float).mean(axis=0)))


def optimality_gap(scores: Scores, target: float = 1.0) -> float:
    """How far the runs fall short of `target` on average (1: the scripted reference)."""
    return float(np.mean(np.maximum(target - np.asarray(scores, dtype=float), 0.0)))


def normalise(scores: Scores, random: np.ndarray, reference: np.ndarray) -> Scores:
    """Scores per task on the scale random policy = 0, scripted reference = 1."""
    return (np.asarray(scores, dtype=float) - random) / (np.asarray(reference) - np.asarray(random))


def stratified_resample(rng: np.random.Generator, scores: Scores) -> Scores:
    """One bootstrap sample: each task's runs drawn with replacement from its own."""
    runs, tasks = scores.shape
    return scores[rng.integers(0, runs, size=(runs, tasks)), np.arange(tasks)]


def bootstrap_interval(
    statistic: Callable[..., float], *scores: Scores, reps: int = 2_000, confidence: float = 0.95, seed: int = 0
) -> Interval:
    """`statistic` of the scores with the percentile interval of its stratified bootstrap
    (each array of `scores` resampled independently: one per algorithm)."""
    rng = np.random.default_rng(seed)
    arrays = [np.asarray(s, dtype=float) for s in scores]
    samples = [statistic(*(stratified_resample(rng, s) for s in arrays)) for _ in range(reps)]
    low, high = np.quantile(samples, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(statistic(*arrays)), float(low), float(high)


def probability_of_improvement(x: Scores, y: Scores) -> float:
    """P(X > Y) over runs of each task, ties counting half, averaged over the tasks."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    per_task = [(np.sign(x[:, t, None] - y[None, :, t]).mean() + 1) / 2 for t in range(x.shape[1])]
    return float(np.mean(per_task))


def performance_profile(scores: Scores, thresholds: np.ndarray) -> np.ndarray:
    """The fraction of all runs of all tasks whose score exceeds each threshold."""
    flat = np.asarray(scores, dtype=float).ravel()
    return (flat[None, :] > np.asarray(thresholds)[:, None]).mean(axis=1)


def profile_band(scores: Scores, thresholds: np.ndarray, reps: int = 2_000, confidence: float = 0.95, seed: int = 0):
    """A performance profile with the pointwise percentile band of its stratified bootstrap."""
    rng = np.random.default_rng(seed)
    scores = np.asarray(scores, dtype=float)
    samples = np.stack([performance_profile(stratified_resample(rng, scores), thresholds) for _ in range(reps)])
    low, high = np.quantile(samples, [(1 - confidence) / 2, (1 + confidence) / 2], axis=0)
    return performance_profile(scores, thresholds), low, high


def verdict(interval: Interval) -> str:
    """Whether a probability of improvement's interval puts X above Y, below it, or neither."""
    _, low, high = interval
    return "better" if low > 0.5 else "worse" if high < 0.5 else "unresolved"


def pairwise(
    scores: Mapping[str, Scores], reps: int = 2_000, confidence: float = 0.95, seed: int = 0
) -> dict[tuple[str, str], Interval]:
    """P(X > Y) with its interval for every ordered pair of different algorithms: the
    stratified bootstrap of `bootstrap_interval`, every resample of every algorithm drawn
    once and every pair's statistic computed on all resamples at once."""
    rng = np.random.default_rng(seed)
    arrays = {a: np.asarray(s, dtype=float) for a, s in scores.items()}
    samples = {a: np.stack([stratified_resample(rng, s) for _ in range(reps)]) for a, s in arrays.items()}  # [R, runs, T]
    bounds = [(1 - confidence) / 2, (1 + confidence) / 2]
    out = {}
    for a in arrays:
        for b in arrays:
            if a != b:
                wins = (np.sign(samples[a][:, :, None, :] - samples[b][:, None, :, :]).mean(axis=(1, 2)) + 1) / 2
                low, high = np.quantile(wins.mean(axis=-1), bounds)  # the mean over tasks of each resample
                out[a, b] = (probability_of_improvement(arrays[a], arrays[b]), float(low), float(high))
    return out
