"""Analysis and reporting for chapter 3: tables next to the thesis, the PCA of the
communication vectors (figures 3.3, 3.4), MANOVA over seeds (figures 3.5, 3.6) and the memory
size plot (figure 3.7).

numpy, matplotlib and statsmodels (the MANOVA), independent of the trainer: every function
takes arrays or nested dicts of ``(mean, std)`` and returns numbers, text or a PNG file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from statsmodels.multivariate.manova import MANOVA  # noqa: E402
from statsmodels.regression.linear_model import OLS  # noqa: E402

MISSING = "—"
NOT_AVAILABLE = "NA"


# --- Tables -------------------------------------------------------------------------------
def format_number(x: float, decimals: int = 2, keep_digits: bool = False) -> str:
    """``x`` with ``decimals`` decimals. With ``keep_digits``, as many more (up to 4) as its
    shortest repr has, so that a thesis value such as 0.051 keeps its printed digits."""
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if keep_digits:
        text = repr(x)
        needed = len(text.split(".")[1]) if "." in text and "e" not in text else 0
        decimals = max(decimals, min(needed, 4))
    return f"{x:.{decimals}f}"


def format_cell(cell: Any, decimals: int = 2, keep_digits: bool = False) -> str:
    """``(mean, std)`` as "mean ± std"; "mean" alone when std is None (or a bare number);
    "NA" for None."""
    if cell is None:
        return NOT_AVAILABLE
    if isinstance(cell, (int, float, np.number)):
        return format_number(cell, decimals, keep_digits)
    mean, std = cell
    if std is None:
        return format_number(mean, decimals, keep_digits)
    return f"{format_number(mean, decimals, keep_digits)} ± {format_number(std, decimals, keep_digits)}"


def _lookup(table: Mapping | None, *keys: Any) -> tuple[bool, Any]:
    """(found, value) of table[k0][k1]...; a None on the way counts as found (NA)."""
    node: Any = table
    for key in keys:
        if node is None:
            return True, None
        if not isinstance(node, Mapping) or key not in node:
            return False, None
        node = node[key]
    return True, node


def comparison_cell(ours: Any, thesis: Any, has_thesis: bool, decimals: int = 2) -> str:
    """One cell: "ours mean ± std (thesis mean ± std)", ours with ``decimals`` decimals, the
    thesis's with its printed digits (at least ``decimals``).

    Ours missing is "—"; a thesis NA is "NA", and a cell that is NA in the thesis and missing
    from our runs is just "NA". Without any thesis entry (``has_thesis`` False) the cell is ours
    alone.
    """
    ours_text = MISSING if ours is None else format_cell(ours, decimals)
    if not has_thesis:
        return ours_text
    if thesis is None and ours is None:
        return NOT_AVAILABLE
    return f"{ours_text} ({format_cell(thesis, decimals, keep_digits=True)})"


def markdown_table(
    results: Mapping | None,
    thesis: Mapping,
    algorithms: Sequence[Any] | None,
    metrics: Sequence[str] | Mapping[Any, Sequence[str]] | None = None,
    env_labels: Mapping[Any, str] | None = None,
    metric_labels: Mapping[str, str] | None = None,
    algorithm_labels: Mapping[Any, str] | None = None,
    row_header: str = "Environment",
    decimals: int = 2,
) -> str:
    """A markdown table of our results next to the thesis's, in the layout of tables 3.1-3.5.

    ``results[env][metric][algorithm]`` and ``thesis[env][metric][algorithm]`` are
    ``(mean, std)`` (``std`` may be None); any level of ``results`` may be missing. A thesis
    cell that is None is NA. ``env`` is any key: an environment name (tables 3.1, 3.4, 3.5) or a
    number of agents (tables 3.2, 3.3, with ``row_header="# agents"``).

    ``algorithms`` are the columns, in order. Pass None for a table with one column and no
    algorithm level (table 3.5: ``thesis[env][metric] = (mean, std)``); ``results`` then has
    the same shape and the column is headed by ``algorithm_labels[None]`` or "Value".

    ``metrics`` are the rows of every environment, in order: a sequence (rows an environment
    lacks in both ``thesis`` and ``results`` are skipped), a mapping env -> sequence, or None
    for the thesis's rows of each environment. Environments are taken in the order of
    ``env_labels`` when given, else of ``thesis``. Each cell reads
    "ours mean ± std (thesis mean ± std)", "—" where we have no number, "NA" where the thesis
    has none (see `comparison_cell`).
    """
    envs = list(env_labels) if env_labels is not None else list(thesis)
    env_labels = env_labels or {}
    metric_labels = metric_labels or {}
    algorithm_labels = algorithm_labels or {}
    columns: list[Any] = [None] if algorithms is None else list(algorithms)

    def label(labels: Mapping, key: Any, default: str) -> str:
        return str(labels.get(key, default))

    header = [row_header, "Metric"] + [label(algorithm_labels, a, "Value" if a is None else str(a)) for a in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * 2 + "---:|" * len(columns)]
    for env in envs:
        if metrics is None:
            rows = list(thesis.get(env, {}))
        elif isinstance(metrics, Mapping):
            rows = list(metrics.get(env, ()))
        else:
            rows = [m for m in metrics if _lookup(thesis, env, m)[0] or _lookup(results, env, m)[0]]
        for i, metric in enumerate(rows):
            cells = []
            for algo in columns:
                keys = (env, metric) if algo is None else (env, metric, algo)
                has_thesis, theirs = _lookup(thesis, *keys)
                _, ours = _lookup(results, *keys)
                cells.append(comparison_cell(ours, theirs, has_thesis, decimals))
            env_text = label(env_labels, env, str(env)) if i == 0 else ""
            lines.append("| " + " | ".join([env_text, label(metric_labels, metric, metric), *cells]) + " |")
    return "\n".join(lines) + "\n"


# --- PCA of the communication vectors (figures 3.3, 3.4) ------------------------------------
def principal_components(x: np.ndarray, k: int = 3, fit: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Linear PCA of one agent's write (m') or read (r) vectors over an episode.

    ``x`` is ``[T, D]``. The mean and the principal axes are those of ``fit`` (``[M, D]``, for
    instance every step of many episodes, as in section 3.5) or of ``x`` itself when ``fit`` is
    None: the rows of ``Vt`` in the SVD ``U S Vt`` of the centred data. Returns

    - ``components`` ``[T, k]``: the projection of ``x`` on the first ``k`` axes, each column
      min-max scaled to [0, 1] over the ``T`` steps (0 blue, 1 red in the figures). A column
      without variation (constant data, or ``k`` above the rank) is all zeros.
    - ``explained`` ``[k]``: the fraction of the fitted data's total variance along each axis,
      ``S_j^2 / sum(S^2)``; zeros where the data has no variance.

    Signs are fixed as in scikit-learn (the largest entry of each column of ``U`` is
    positive), so the result is deterministic. Singular values below
    ``max(M, D) * eps * ||data||`` count as zero, so float round-off on constant data gives
    zeros, never NaNs.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"x must be [T, D], got shape {x.shape}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    data = x if fit is None else np.asarray(fit, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != x.shape[1]:
        raise ValueError(f"fit must be [M, {x.shape[1]}], got shape {data.shape}")
    if data.shape[0] == 0 or x.shape[0] == 0:
        raise ValueError("x and fit need at least one row")
    mean = data.mean(axis=0)
    centred = data - mean
    u, s, vt = np.linalg.svd(centred, full_matrices=False)
    tol = max(data.shape) * np.finfo(np.float64).eps * max(np.linalg.norm(data), np.finfo(np.float64).tiny)
    keep = s > tol
    rank = int(keep.sum())
    # Deterministic signs: the largest |entry| of each column of U is positive.
    if rank:
        flip = np.sign(u[np.abs(u[:, :rank]).argmax(axis=0), np.arange(rank)])
        flip[flip == 0] = 1.0
        vt = vt.copy()
        vt[:rank] *= flip[:, None]
    used = min(k, rank)
    components = np.zeros((x.shape[0], k))
    explained = np.zeros(k)
    if used:
        variance = s[:rank] ** 2
        explained[:used] = variance[:used] / variance.sum()
        projected = (x - mean) @ vt[:used].T
        low, high = projected.min(axis=0), projected.max(axis=0)
        span = high - low
        # Relative to the size of the projection, so round-off on a flat column stays 0.
        flat = span <= 1e-12 * np.maximum(np.abs(projected).max(axis=0), 1e-300)
        scaled = (projected - low) / np.where(flat, 1.0, span)
        scaled[:, flat] = 0.0
        components[:, :used] = np.clip(scaled, 0.0, 1.0)
    return components, explained


@dataclasses.dataclass(frozen=True)
class EpisodeChoice:
    """The episode `choose_episode` picked, and how many candidates reach its phase."""

    episode: int  # index among the candidates
    phase: int  # the phase it reaches: the task's last, or (fallback) the highest any reaches
    count: int  # candidates reaching `phase`
    candidates: int
    last: int | None  # the task's last phase; None where it has none (Waterworld)

    @property
    def reaching_last(self) -> int | None:
        """Candidates reaching the last phase (0 in the fallback); None without a last phase."""
        if self.last is None:
            return None
        return self.count if self.phase >= self.last else 0

    def describe(self) -> str:
        """The rule and its outcome, for the figure's title and the results."""
        chosen, share = f"episode {self.episode + 1} of {self.candidates}:", f"{self.count} of {self.candidates} do"
        if self.reaching_last:
            return f"{chosen} the first to reach the last phase, {self.last} ({share})"
        none = "no last phase" if self.last is None else f"none reaches the last phase ({self.last})"
        return f"{chosen} {none}; the first to reach phase {self.phase}, the highest reached ({share})"


def choose_episode(phases: np.ndarray, last: int | None) -> EpisodeChoice:
    """The episode figures 3.3 and 3.4 show, among candidates ``phases`` ``[E, T]``: the first
    that reaches the task's ``last`` phase, so that the phase bar shows every phase the
    memory is to be linked to. Where none does (or the task has no last phase, ``last``
    None), the first that reaches the highest phase any of them reaches."""
    reached = np.asarray(phases).max(axis=1)
    target = last if last is not None and np.any(reached >= last) else int(reached.max())
    hits = reached >= target
    return EpisodeChoice(int(np.argmax(hits)), int(target), int(hits.sum()), len(reached), last)


def _phase_colours(phases: np.ndarray) -> tuple[np.ndarray, ListedColormap, np.ndarray]:
    """Each distinct phase, in increasing order, a darker grey (light grey to black)."""
    values, index = np.unique(phases, return_inverse=True)
    greys = np.linspace(0.8, 0.0, len(values)) if len(values) > 1 else np.array([0.5])
    cmap = ListedColormap([(g, g, g) for g in greys])
    return values, cmap, index


def communication_figure(
    path: str | Path,
    vectors: np.ndarray,
    phases: np.ndarray,
    title: str,
    agent_names: Sequence[str] | None = None,
    k: int = 3,
) -> np.ndarray:
    """Figures 3.3 / 3.4: the first ``k`` principal components of each agent's write (or read)
    vectors over one episode, and the phase of the task under them.

    ``vectors`` ``[T, N, D]``: the vector of each agent at every step; ``phases`` ``[T]``
    integers. PCA is fitted per agent on that agent's ``T`` vectors (`principal_components`).
    One colour map per agent (rows the components, columns the steps, 'coolwarm': blue 0, red
    1), then a bar of the phases in shades of grey (light to black in increasing phase order).
    Writes a PNG to ``path`` and returns the explained-variance ratios ``[N, k]``.
    """
    vectors = np.asarray(vectors, dtype=np.float64)
    phases = np.asarray(phases)
    if vectors.ndim != 3:
        raise ValueError(f"vectors must be [T, N, D], got shape {vectors.shape}")
    steps, n_agents, _ = vectors.shape
    if phases.shape != (steps,):
        raise ValueError(f"phases must be [T] = [{steps}], got shape {phases.shape}")
    names = list(agent_names) if agent_names is not None else [f"agent {i + 1}" for i in range(n_agents)]
    if len(names) != n_agents:
        raise ValueError(f"{len(names)} agent names for {n_agents} agents")

    ratios = np.zeros((n_agents, k))
    figure, axes = plt.subplots(
        n_agents + 1,
        1,
        figsize=(8, 1.1 * k * n_agents / 3 + 1.6),
        sharex=True,
        gridspec_kw={"height_ratios": [k] * n_agents + [1]},
        squeeze=False,
        layout="constrained",
    )
    axes = axes[:, 0]
    extent = (-0.5, steps - 0.5)
    image = None
    for i in range(n_agents):
        components, ratios[i] = principal_components(vectors[:, i], k)
        ax = axes[i]
        image = ax.imshow(
            components.T,
            aspect="auto",
            cmap="coolwarm",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
            extent=(*extent, k - 0.5, -0.5),
        )
        ax.set_yticks(range(k), [f"PC{j + 1}" for j in range(k)])
        explained = ", ".join(f"{r:.2f}" for r in ratios[i])
        ax.set_title(f"{names[i]} (explained variance {explained}; total {ratios[i].sum():.2f})", fontsize=9)
    values, cmap, index = _phase_colours(phases)
    bar = axes[-1]
    bar.imshow(
        index[None, :],
        aspect="auto",
        cmap=cmap,
        vmin=-0.5,
        vmax=len(values) - 0.5,
        interpolation="nearest",
        extent=(*extent, 0.5, -0.5),
    )
    bar.set_yticks([0], ["phase"])
    bar.set_xlabel("time step")
    # The phase values at the middle of each run of equal phases.
    change = np.flatnonzero(np.diff(index)) + 1
    starts, ends = np.r_[0, change], np.r_[change, steps]
    for start, end in zip(starts, ends):
        grey = cmap.colors[index[start]][0]
        bar.text(
            (start + end - 1) / 2,
            0,
            str(values[index[start]]),
            ha="center",
            va="center",
            fontsize=7,
            color="white" if grey < 0.5 else "black",
        )
    figure.suptitle(title, fontsize=10)
    if image is not None:
        # Spanning the phase bar too, so that every panel keeps the same time axis.
        figure.colorbar(image, ax=list(axes), fraction=0.03, pad=0.02, label="scaled PC (0 blue, 1 red)")
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return ratios


# --- MANOVA over seeds (figures 3.5, 3.6) ----------------------------------------------------
def manova(groups: Sequence[np.ndarray]) -> tuple[float, float, float, float, float]:
    """One-way MANOVA of ``g`` groups (one per seed): Wilks' lambda and Rao's F, by statsmodels'
    `MANOVA` (a multivariate regression on an intercept and ``g - 1`` group indicators, the
    hypothesis that the indicators' coefficients are all zero).

    ``groups[j]`` is ``[n_j, p]``: ``n_j`` observations of ``p`` dependent variables (a 1-D
    array is ``p = 1``). With ``N = sum n_j``, ``W`` the within-group and ``T = W + B`` the total
    sums of squares and cross products, Wilks' lambda is ``L = det(W) / det(T)`` (statsmodels:
    the product of ``1 - lambda_i`` over the eigenvalues of ``T^-1 B``, its ``E + H = T``). With
    ``q = g - 1`` hypothesis and ``e = N - g`` error degrees of freedom, Rao's approximation is

        s   = sqrt((p^2 q^2 - 4) / (p^2 + q^2 - 5))  if p^2 + q^2 - 5 > 0, else 1
        df1 = p q
        df2 = s (e - (p - q + 1) / 2) - (p q - 2) / 2
        F   = (1 - L^(1/s)) / L^(1/s) * df2 / df1,     p-value = P(F(df1, df2) > F),

    statsmodels' F for Wilks' lambda (its ``t``, ``r`` and ``u`` are ``s``, ``e - (p - q + 1) / 2``
    and ``(p q - 2) / 4``). It is exact when ``min(p, q) <= 2``: ``p = 1`` (s = 1, df2 = N - g:
    the one-way ANOVA F), ``p = 2`` (s = 2, df2 = 2 (N - g - 1)), ``g = 2`` (s = 1,
    df2 = N - p - 1: Hotelling's T^2) and ``g = 3`` (s = 2, df2 = 2 (N - p - 2)). Returns
    ``(L, F, df1, df2, p_value)``.

    With one variable (``p = 1``), which statsmodels' `MANOVA` refuses, the same regression's
    F test by statsmodels' `OLS` gives F, and ``L = W / T`` its residual over its total sum of
    squares.

    Needs ``g >= 2`` and ``N - g >= p`` so that ``W`` can be invertible; a singular ``W``
    (for instance a variable constant within every group) raises ValueError. These checks are
    ours: statsmodels takes the rank of ``T`` for ``p`` and returns a lambda of 0 for a
    variable constant within groups rather than say the data cannot be tested. Groups with
    equal means (every eigenvalue of ``T^-1 B`` below 1e-8, which statsmodels drops) raise
    ValueError too: statsmodels' statistics are undefined without an eigenvalue left.
    """
    arrays = [np.asarray(group, dtype=np.float64) for group in groups]
    arrays = [a[:, None] if a.ndim == 1 else a for a in arrays]
    if len(arrays) < 2:
        raise ValueError(f"MANOVA needs at least 2 groups, got {len(arrays)}")
    if any(a.ndim != 2 for a in arrays):
        raise ValueError("every group must be [n, p] (or [n] for p = 1)")
    p = arrays[0].shape[1]
    if p < 1 or any(a.shape[1] != p for a in arrays):
        raise ValueError(f"every group needs the same number of variables, got {[a.shape[1] for a in arrays]}")
    if any(a.shape[0] < 1 for a in arrays):
        raise ValueError("every group needs at least one observation")
    g = len(arrays)
    n = sum(a.shape[0] for a in arrays)
    if n - g < p:
        raise ValueError(f"MANOVA needs N - g >= p, got N = {n}, g = {g}, p = {p}")

    endog = np.concatenate(arrays)
    # W (the residuals' scatter) singular: a variable constant within every group (residuals
    # of round-off size), or variables collinear within groups (cond(W) = cond(residuals)^2).
    residuals = np.concatenate([a - a.mean(axis=0) for a in arrays])
    spread = np.linalg.svd(residuals, compute_uv=False)
    if spread[-1] <= max(1e-6 * spread[0], n * np.finfo(np.float64).eps * np.linalg.norm(endog)):
        raise ValueError("the within-group scatter matrix is singular (a variable constant within groups?)")

    membership = np.repeat(np.arange(g), [a.shape[0] for a in arrays])
    exog = np.column_stack([np.ones(n), membership[:, None] == np.arange(1, g)]).astype(np.float64)
    contrast = np.eye(g)[1:]  # every indicator's coefficient, not the intercept's
    if p == 1:
        # statsmodels' MANOVA wants two variables or more; with one, Wilks' test is the F test
        # of the same regression, and W and T are its residual and total sums of squares.
        fit = OLS(endog[:, 0], exog).fit()
        test = fit.f_test(contrast)
        return float(fit.ssr / fit.centered_tss), float(test.fvalue), float(test.df_num), float(test.df_denom), float(test.pvalue)
    try:
        result = MANOVA(endog, exog).mv_test([("groups", contrast)]).results["groups"]
    except ValueError as error:  # its statistics are undefined when it drops every eigenvalue
        raise ValueError("the groups' means are equal (every eigenvalue of T^-1 B is below statsmodels' 1e-8)") from error
    row = result["stat"].loc["Wilks' lambda"]
    return tuple(float(row[column]) for column in ("Value", "F Value", "Num DF", "Den DF", "Pr > F"))


# --- Plots of seeds and memory sizes (figures 3.5-3.7) ---------------------------------------
def seed_boxplot(
    path: str | Path,
    returns_per_seed: Sequence[np.ndarray] | Mapping[Any, np.ndarray],
    p_value: float | None,
    title: str,
    manova_variables: str = "reward",
) -> Path:
    """Figures 3.5 / 3.6: one box of evaluation rewards per seed (x the seed, y the reward),
    the MANOVA p-value in the title, with the variables it was computed over
    (``manova_variables``): they may be more than the reward plotted, and the title says so.
    ``returns_per_seed`` is a sequence of 1-D arrays (seeds labelled 0, 1, ...) or a mapping
    seed -> array. Writes a PNG and returns its path."""
    if isinstance(returns_per_seed, Mapping):
        labels = [str(seed) for seed in returns_per_seed]
        data = [np.asarray(v, dtype=float).ravel() for v in returns_per_seed.values()]
    else:
        data = [np.asarray(v, dtype=float).ravel() for v in returns_per_seed]
        labels = [str(i) for i in range(len(data))]
    if not data:
        raise ValueError("no seeds to plot")
    figure, ax = plt.subplots(figsize=(max(5.0, 0.6 * len(data) + 2), 4.5))
    ax.boxplot(data)
    ax.set_xticks(range(1, len(data) + 1), labels)
    ax.set_xlabel("seed")
    ax.set_ylabel("reward")
    if p_value is not None:
        title += f"\nMANOVA over ({manova_variables}): p = {p_value:.4g}\n(the boxes show the reward only)"
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return Path(path)


def memory_size_plot(path: str | Path, sizes: Sequence[int], means: Sequence[float], stds: Sequence[float], title: str) -> Path:
    """Figure 3.7: reward against the size of the memory, mean with ±std error bars.
    Writes a PNG and returns its path."""
    sizes_a, means_a, stds_a = (np.asarray(v, dtype=float) for v in (sizes, means, stds))
    if not (sizes_a.shape == means_a.shape == stds_a.shape) or sizes_a.ndim != 1 or sizes_a.size == 0:
        raise ValueError(f"sizes, means, stds must be 1-D of one length, got {sizes_a.shape}, {means_a.shape}, {stds_a.shape}")
    order = np.argsort(sizes_a)
    figure, ax = plt.subplots(figsize=(6, 4))
    ax.errorbar(sizes_a[order], means_a[order], yerr=stds_a[order], marker="o", capsize=4)
    ax.set_xticks(sizes_a[order], [f"{s:g}" for s in sizes_a[order]])
    ax.set_xlabel("memory size")
    ax.set_ylabel("reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return Path(path)
