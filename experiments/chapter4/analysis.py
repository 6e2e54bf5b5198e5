"""Analysis and reporting for chapter 4: tables of algorithms by setting next to the thesis,
learning curves (figures 4.4, 4.5, 4.10), degree centrality of CDC's graphs (table 4.4), the
graphs drawn on the trajectories (figures 4.6, 4.7) and the episode-averaged graph with its
eigenvector centrality (networkx) and heat map (figures 4.8, 4.9).

numpy, matplotlib and networkx, independent of the trainer: every function takes arrays or
nested dicts of ``(mean, std)`` and returns numbers, text or a PNG file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402

from experiments.chapter3.analysis import comparison_cell, format_cell  # noqa: E402, F401 (format_cell: for __main__)

LANDMARK, AGENT, LEADER = "black", "tab:blue", "tab:red"  # figures 4.6 and 4.7


# --- Tables -------------------------------------------------------------------------------
def comparison_table(
    columns: Sequence[tuple[Any, str]],
    rows: Sequence[Any],
    ours: Mapping[Any, Mapping[Any, Any]],
    thesis: Mapping[Any, Mapping[Any, Any]],
    row_labels: Mapping[Any, str],
    row_header: str,
) -> str:
    """A markdown table in the layout of tables 4.1, 4.3 and 4.5: a row per algorithm (or
    number of agents, or threshold), a column per key of `columns` (`(key, label)`).

    ``ours[row][column]`` is ``(mean, std)`` or missing ("—");
    ``thesis[row][column]`` the thesis's ``(mean, std)``, shown in brackets after ours.
    """
    lines = ["| " + " | ".join([row_header, *(label for _, label in columns)]) + " |", "|---|" + "---:|" * len(columns)]
    for row in rows:
        cells = []
        for column, _ in columns:
            mine = ours.get(row, {}).get(column)
            theirs = thesis.get(row, {}).get(column)
            cells.append(comparison_cell(mine, theirs, column in thesis.get(row, {})))
        lines.append("| " + " | ".join([str(row_labels.get(row, row)), *cells]) + " |")
    return "\n".join(lines) + "\n"


def ranking_table(seed_means: Mapping[str, Sequence[float]], thesis_means: Mapping[str, float]) -> str:
    """The algorithms of one setting by mean reward, highest first, with what five seeds can
    tell apart: A is above B *beyond the spread between seeds* when A's lowest seed mean is
    above B's highest; the others of the setting are tied with A (their seed means overlap).

    ``seed_means[label]`` holds each seed's mean reward over its test episodes (equal counts, so
    their mean is the table's); ``thesis_means[label]`` the thesis's mean reward for every
    algorithm it ran there, ours or not, which gives the thesis's rank ("k of n").
    """
    order = sorted(seed_means, key=lambda a: -float(np.mean(seed_means[a])))
    thesis_order = sorted(thesis_means, key=lambda a: -thesis_means[a])
    low = {a: min(seed_means[a]) for a in order}
    high = {a: max(seed_means[a]) for a in order}
    lines = [
        "| # | Algorithm | Reward | seed means (lowest, highest) | above beyond the seeds' spread | below beyond it | the thesis's # |",
        "|---:|---|---:|---:|---|---|---:|",
    ]
    for rank, a in enumerate(order, 1):
        above = ", ".join(b for b in order if high[b] < low[a]) or "—"
        below = ", ".join(b for b in order if low[b] > high[a]) or "—"
        theirs = f"{thesis_order.index(a) + 1} of {len(thesis_order)}" if a in thesis_means else "—"
        lines.append(
            f"| {rank} | {a} | {np.mean(seed_means[a]):.2f} | {low[a]:.2f}, {high[a]:.2f} | {above} | {below} | {theirs} |"
        )
    return "\n".join(lines) + "\n"


# --- Learning curves (figures 4.4, 4.5, 4.10) -------------------------------------------------
def learning_curves(
    path: str | Path,
    panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
    title: str,
    columns: int = 2,
) -> Path:
    """One panel per setting, one line per algorithm: the mean reward over seeds against
    training episodes, with a band from the lowest to the highest seed.
    ``panels[panel title][label] = (episodes [periods], returns [seeds, periods])``."""
    if not panels:
        raise ValueError("no panels to draw")
    rows = -(-len(panels) // columns)
    columns = min(columns, len(panels))
    figure, axes = plt.subplots(rows, columns, figsize=(5.5 * columns, 3.8 * rows), squeeze=False)
    # One colour per algorithm in every panel, also where a panel lacks some of the lines.
    labels = list(dict.fromkeys(label for curves in panels.values() for label in curves))
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {label: palette[i % len(palette)] for i, label in enumerate(labels)}
    for ax, (panel, curves) in zip(axes.flat, panels.items()):
        for label, (episodes, returns) in curves.items():
            returns = np.asarray(returns, dtype=float)
            ax.plot(episodes, returns.mean(axis=0), label=label, color=colours[label])
            ax.fill_between(episodes, returns.min(axis=0), returns.max(axis=0), alpha=0.2, color=colours[label])
        ax.set_title(panel, fontsize=10)
        ax.set_xlabel("training episodes")
        ax.set_ylabel("reward")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    return save_panels(figure, axes, len(panels), path, title)


def save_panels(figure: Any, axes: np.ndarray, n_panels: int, path: str | Path, title: str) -> Path:
    """Writes a figure of panels as a PNG, the grid's unused axes blanked."""
    for ax in axes.flat[n_panels:]:
        ax.axis("off")
    # The figure's title in a fixed 0.45 inch band above the panels, whatever the height:
    # placed after the layout, so tight_layout does not reserve room for it a second time.
    height = figure.get_figheight()
    figure.tight_layout(rect=(0, 0, 1, 1 - 0.45 / height))
    figure.suptitle(title, fontsize=11, y=1 - 0.12 / height, va="top")
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return Path(path)


# --- Degree centrality (table 4.4) ------------------------------------------------------------
def degrees(weights: np.ndarray, threshold: float) -> np.ndarray:
    """Each agent's degree in the graph of ``weights`` ``[..., N, N]``: how many other agents
    v have H_uv above ``threshold`` in its row (its message's weight on v)."""
    weights = np.asarray(weights)
    n = weights.shape[-1]
    off_diagonal = ~np.eye(n, dtype=bool)
    return np.sum((weights > threshold) & off_diagonal, axis=-1)


def weight_statistics(weights: np.ndarray, edges: np.ndarray) -> dict[str, float]:
    """How CDC's message weights H* (eq. 4.6) follow the graph's edge weights S (eq. 4.2), over
    graphs ``weights``, ``edges`` ``[G, N, N]``: the self-weight's mean; the other agents'
    edges' and weights' 5th, 50th and 95th percentiles; the other agents' share of the
    weights (sum over v != u of H*_uv over the row's sum); and, within a row, how much the
    other agents' weights vary against how much their edges do (the coefficient of
    variation, std / mean, averaged over rows: 0 when every other agent weighs the same)."""
    weights, edges = np.asarray(weights, np.float64), np.asarray(edges, np.float64)
    n = weights.shape[-1]
    others = ~np.eye(n, dtype=bool)
    w_others = weights[:, others].reshape(-1, n, n - 1)
    s_others = edges[:, others].reshape(-1, n, n - 1)

    def variation(x):
        return float(np.mean(x.std(axis=-1) / np.maximum(x.mean(axis=-1), 1e-12)))

    stats = {"self": float(weights[:, ~others].mean()), "others_share": float(np.mean(w_others.sum(-1) / weights.sum(-1)))}
    for name, x in (("edge", s_others), ("weight", w_others)):
        stats |= dict(zip((f"{name}_p5", f"{name}_p50", f"{name}_p95"), np.percentile(x, [5, 50, 95]).tolist()))
        stats[f"{name}_variation"] = variation(x)
    return stats


def first_and_last(values: np.ndarray, running: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``values`` ``[E, T, ...]`` at each episode's first step and at its last step (the last
    one still running: Formation and Line end early on success)."""
    last = np.asarray(running).sum(axis=1) - 1
    return values[:, 0], values[np.arange(len(values)), last]


# --- The graphs (figures 4.6-4.9) -------------------------------------------------------------
def symmetric(weights: np.ndarray) -> np.ndarray:
    """(H + H^T) / 2 without the diagonal: one weight per pair of agents."""
    weights = np.asarray(weights, dtype=float)
    pairs = (weights + np.swapaxes(weights, -1, -2)) / 2
    return pairs * ~np.eye(weights.shape[-1], dtype=bool)


def graph_on_trajectories(
    ax: Any,
    agents: np.ndarray,
    landmarks: np.ndarray,
    weights: np.ndarray,
    step: int,
    leaders: int,
    scale: float,
    extent: float = 1.2,
) -> None:
    """One panel of figures 4.6 and 4.7: every agent's path up to ``step`` (``agents``
    ``[T, N, 2]``, the positions the agents observed at each step), the agents at ``step``
    (blue, the first ``leaders`` red), the landmarks there (black, ``[T, L, 2]``), and a line
    between every pair whose width is proportional to its heat-kernel weight
    (``weights`` ``[T, N, N]``; ``scale`` the largest weight of the episode), in the square
    [-extent, extent]^2."""
    pairs = symmetric(weights[step])
    n = agents.shape[1]
    for u in range(n):
        for v in range(u + 1, n):
            width = 4.0 * pairs[u, v] / scale if scale > 0 else 0.0
            if width > 0.04:
                ax.plot(*agents[step, [u, v]].T, color="0.35", linewidth=width, alpha=0.8, zorder=1)
    for u in range(n):
        colour = LEADER if u < leaders else AGENT
        ax.plot(*agents[: step + 1, u].T, color=colour, linewidth=0.6, alpha=0.35, zorder=0)
        ax.scatter(*agents[step, u], s=40, color=colour, zorder=3, edgecolors="white", linewidths=0.5)
    ax.scatter(landmarks[step, :, 0], landmarks[step, :, 1], s=40, color=LANDMARK, marker="o", zorder=2)
    ax.set_title(f"t = {step}", fontsize=9)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def graph_figure(path: str | Path, rows: Mapping[str, dict], title: str) -> Path:
    """Figures 4.6 and 4.7: a row per setting, a panel per chosen step. ``rows[label]`` has
    ``agents`` ``[T, N, 2]``, ``landmarks`` ``[T, L, 2]``, ``weights`` ``[T, N, N]``,
    ``steps`` (the chosen ones) and ``leaders``."""
    columns = max(len(row["steps"]) for row in rows.values())
    figure, axes = plt.subplots(len(rows), columns, figsize=(2.6 * columns, 2.8 * len(rows)), squeeze=False)
    for axes_row, (label, row) in zip(axes, rows.items()):
        scale = float(np.max(symmetric(row["weights"]))) if row["weights"].size else 0.0
        extent = max(1.0, float(np.abs(row["agents"]).max()), float(np.abs(row["landmarks"]).max())) + 0.1  # the arena
        for ax, step in zip(axes_row, row["steps"]):
            graph_on_trajectories(ax, row["agents"], row["landmarks"], row["weights"], int(step), row["leaders"], scale, extent)
        axes_row[0].set_ylabel(label, fontsize=9)
        for ax in axes_row[len(row["steps"]) :]:
            ax.axis("off")
    return save_panels(figure, axes, axes.size, path, title)


def eigenvector_centrality(weights: np.ndarray) -> np.ndarray:
    """networkx's eigenvector centrality of the undirected graph with the pairs' weights
    (`symmetric`), per node; zeros for a graph without edges."""
    pairs = symmetric(weights)
    graph = nx.from_numpy_array(pairs)
    if graph.number_of_edges() == 0:
        return np.zeros(len(pairs))
    centrality = nx.eigenvector_centrality_numpy(graph, weight="weight")
    return np.array([centrality[node] for node in range(len(pairs))])


def averaged_graph_figure(path: str | Path, rows: Mapping[str, np.ndarray], title: str) -> dict[str, np.ndarray]:
    """Figures 4.8 and 4.9: for each setting, the episode-averaged heat kernel ``[N, N]`` as a
    graph in a circular layout (node size proportional to eigenvector centrality, edge width to
    the weight, nodes labelled by agent) and as a heat map. Returns each row's centralities."""
    figure, axes = plt.subplots(len(rows), 2, figsize=(9, 4.2 * len(rows)), squeeze=False)
    centralities = {}
    for (graph_ax, heat_ax), (label, weights) in zip(axes, rows.items()):
        weights = np.asarray(weights, dtype=float)
        centrality = centralities[label] = eigenvector_centrality(weights)
        pairs = symmetric(weights)
        graph = nx.from_numpy_array(pairs)
        layout = nx.circular_layout(graph)
        top = float(pairs.max()) or 1.0
        widths = [4.0 * graph.edges[e]["weight"] / top for e in graph.edges]
        sizes = 200 + 1800 * centrality / (centrality.max() or 1.0)
        nx.draw_networkx_edges(graph, layout, ax=graph_ax, width=widths, edge_color="0.4", alpha=0.7)
        nx.draw_networkx_nodes(graph, layout, ax=graph_ax, node_size=sizes, node_color=centrality, cmap="coolwarm")
        nx.draw_networkx_labels(graph, layout, ax=graph_ax, font_size=8)
        graph_ax.set_title(f"{label}: eigenvector centrality", fontsize=9)
        graph_ax.axis("off")
        image = heat_ax.imshow(weights, cmap="Reds")
        heat_ax.set_title(f"{label}: averaged H", fontsize=9)
        heat_ax.set_xticks(range(len(weights)))
        heat_ax.set_yticks(range(len(weights)))
        figure.colorbar(image, ax=heat_ax, fraction=0.046)
    save_panels(figure, axes, axes.size, path, title)
    return centralities
