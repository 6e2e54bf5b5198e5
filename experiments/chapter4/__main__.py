"""The chapter 4 experiments, one command each:

    python -m experiments.chapter4 table-4-1 --budget reduced
    python -m experiments.chapter4 all --budget smoke

Commands: table-4-1 (the algorithms on the eight settings: Navigation Control N = 3 and 10,
Formation and Line Control N = 4 and 10, Dynamic Pack Control N = 4 and 8), figures-4-4-4-5
(their learning curves), table-4-3 (DDPG and CDC trained on Pack Control N = 4, tested with 3
to 8 agents), table-4-4 (degree centrality of CDC's graphs at the first and last step),
figures-4-6-4-7 (CDC's graphs over an episode, drawn on the trajectories), figures-4-8-4-9
(the episode-averaged graph, eigenvector centrality and heat map), figure-4-10 (CDC's
ablations on Formation Control N = 4), table-4-5 (CDC's heat-kernel threshold s),
heat-kernel-weights (how far CDC's message weights follow its learned edges), all.
Every cell is one vmapped program over the budget's seeds, and the tables report the best
model by training reward (section 4.4.1). Results go to experiments/results/chapter4/<budget>/
beside the thesis's numbers; a cell already there is not trained again (delete its files
to redo it). --envs, --agents and --algos choose the cells to train: the tables and figures
of table 4.1 and of CDC's analyses show those and every cell trained before, so that a run
on a subset adds to the results without dropping the rest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from envs.core.wrappers import unwrapped
from experiments import cells
from experiments.chapter4 import analysis, budgets
from experiments.chapter4 import thesis_numbers as thesis
from experiments.communication import play_messages
from marljax.algorithms import heat_kernel
from marljax.sweep import evaluate_seeds, evaluation_keys
from marljax.train import make_trainer

ROOT = Path(__file__).resolve().parents[2] / "experiments" / "results" / "chapter4"

#: Ours, in table 4.1's order: the nine of the table, each registered in `marljax.algorithms`.
ALGORITHMS: tuple[str, ...] = thesis.THESIS_ALGORITHMS
ENVS: tuple[str, ...] = tuple(thesis.ENV_LABELS)
TEST_AGENTS: tuple[int, ...] = tuple(thesis.TABLE_4_3)  # table 4.3's 3 to 8
THRESHOLD_VALUES: tuple[float, ...] = tuple(thesis.TABLE_4_5)  # table 4.5's five values of s
AGENTS: tuple[int, ...] = tuple(sorted({n for _, n in thesis.SETTINGS}))  # table 4.1's team sizes
FIGURES: dict[str, tuple[tuple[str, int], ...]] = {  # the settings of each figure's panels, in its order
    "4_4": (("navigation_control", 3), ("navigation_control", 10), ("line_control", 4), ("line_control", 10)),
    "4_5": (("formation_control", 4), ("formation_control", 10), ("pack_control", 4), ("pack_control", 8)),
}
GRAPH_FIGURES: dict[str, tuple[tuple[str, int], ...]] = {"4_6": FIGURES["4_4"], "4_7": FIGURES["4_5"]}
AVERAGED_FIGURES: dict[str, tuple[tuple[str, int], ...]] = {"4_8": FIGURES["4_4"], "4_9": FIGURES["4_5"]}
DEGREE_SETTINGS: tuple[tuple[str, int], ...] = tuple(thesis.TABLE_4_4)  # N = 10, Pack N = 8
GRAPH_STEPS = 4  # time steps drawn per setting in figures 4.6 and 4.7, first to last
#: Figure 4.10: CDC's variants on Formation Control N = 4, tag -> (label, CDC settings); "" is
#: CDC itself (the cell of table 4.1). Section 4.6.1: softmax in place of the heat kernel; the
#: global average and the two nearest neighbours' average, each with the LSTM and an MLP critic;
#: MADDPG's actor (its own observation) with the LSTM critic.
ABLATIONS: dict[str, tuple[str, dict]] = {
    "": ("CDC (heat kernel, LSTM critic)", {}),
    "softmax": ("CDC, softmax attention", {"aggregation": "softmax"}),
    "mean_lstm": ("global average, LSTM critic", {"aggregation": "mean"}),
    "mean_mlp": ("global average, MLP critic", {"aggregation": "mean", "cdc_critic": "mlp"}),
    "nearest_lstm": ("nearest neighbours, LSTM critic", {"aggregation": "nearest"}),
    "nearest_mlp": ("nearest neighbours, MLP critic", {"aggregation": "nearest", "cdc_critic": "mlp"}),
    "maddpg_lstm": ("MADDPG + LSTM critic", {"aggregation": "none"}),
}
#: heat-kernel-weights' random graphs: symmetric edge logits drawn N(mean, std), so that the
#: edges range from nearly equal (std 0.5) to spread over most of (0, 1) (std 4), and from weak
#: (mean -4) to strong (mean 3); each at the cell's grid and at Algorithm 2's integer times.
RANDOM_LOGITS: tuple[tuple[float, float], ...] = ((0.0, 0.5), (0.0, 2.0), (0.0, 4.0), (-4.0, 2.0), (3.0, 2.0))
RANDOM_GRAPHS = 2_000
INTEGER_GRID_STEP = 1.0
#: Table 4.5: threshold -> CDC's settings; the thesis's 0.05 is CDC's default (table 4.1's cell).
THRESHOLDS: dict[float, dict] = {s: {} if s == thesis.DEFAULT_THRESHOLD else {"heat_threshold": s} for s in thesis.TABLE_4_5}


def label(setting: tuple[str, int]) -> str:
    env, n_agents = setting
    return f"{thesis.ENV_LABELS[env]} N = {n_agents}"


def ours(record: dict, metrics: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """The best model's (mean, std) of `metrics` in a cell's record (section 4.4.1's protocol)."""
    summary = cells.cell_summary(record, "best")
    return {metric: summary[metric] for metric in metrics}


def ddpg_roles(n_trained: int, n_agents: int, n_leaders: int) -> np.ndarray:
    """Which trained agent's parameters each of `n_agents` agents runs (table 4.3's DDPG).

    Independent DDPG's actors are one network per agent, each acting on its own observation,
    which at Pack Control has the same layout at any N. With another N, agent i takes the
    parameters of a trained agent of its role: the leaders those of the trained leaders, the
    members those of the trained members in turn (member k the (k mod M)-th of the M trained)."""
    leaders = np.arange(min(n_leaders, n_agents))
    members = n_leaders + np.arange(n_agents - len(leaders)) % (n_trained - n_leaders)
    return np.concatenate([leaders, members])


@dataclasses.dataclass
class Experiment:
    budget: budgets.Budget
    root: Path = ROOT
    envs: tuple[str, ...] = ENVS
    algos: tuple[str, ...] = ALGORITHMS
    agents: tuple[int, ...] = AGENTS
    test_agents: tuple[int, ...] = TEST_AGENTS
    only_trained: bool = False  # tables and figures of the cells there, training none
    thresholds: tuple[float, ...] = THRESHOLD_VALUES  # table 4.5's cells to train
    seeds: tuple[int, ...] | None = None  # train only these of each chosen cell's seeds (a part: cells.run_cell)

    @property
    def out(self) -> Path:
        return self.root / self.budget.name

    def selected(self, settings: tuple[tuple[str, int], ...] = thesis.SETTINGS) -> list[tuple[str, int]]:
        return [(env, n) for env, n in settings if env in self.envs and n in self.agents]

    def chosen(self, setting: tuple[str, int], algo: str) -> bool:
        """Whether --envs, --agents and --algos choose `algo` on `setting`."""
        return setting in self.selected((setting,)) and algo in self.algos

    def cell(
        self, setting: tuple[str, int], algo: str, tag: str = "", optional: bool = False, train: bool = True, **changes
    ) -> dict | None:
        """The record of `algo` on `setting`, trained unless it is there. A command that shows
        every trained cell (`optional`: table 4.1 and its learning curves) trains the chosen
        ones only and gets None for a missing cell it does not train; a command that needs the
        cell trains it, or with `only_trained` refuses. Without `train`, a missing cell is not
        trained whatever the options (table 4.5's thresholds not among --thresholds)."""
        env, n_agents = setting
        name = f"{env}-{n_agents}-{algo}" + (f"-{tag}" if tag else "")
        config = self.budget.config(env, n_agents, algo, **changes)
        train = train and not self.only_trained and (self.chosen(setting, algo) or not optional)
        seeds = self.seeds if train else None
        record = cells.run_cell(self.out, name, config, same_config=True, train=train, seeds=seeds)
        if record is None and seeds is not None:
            if optional:
                return None
            raise SystemExit(
                f"error: {name} is trained in parts (--seeds): its record is assembled"
                " once the parts cover the budget's seeds, and this command needs it"
            )
        if record is None and not optional:
            raise SystemExit(
                f"error: {name} is not trained in {self.out}; --only-trained leaves missing cells out of table-4-1,"
                " figures-4-4-4-5, figure-4-10 and table-4-5 only: the other commands need theirs"
            )
        return record

    def shown(self, settings: tuple[tuple[str, int], ...] = thesis.SETTINGS) -> dict[tuple[str, int], dict[str, dict]]:
        """setting -> algorithm -> record, for table 4.1 and its learning curves: the chosen
        cells (trained first, unless `only_trained`) and every cell trained before, so that a
        run on a subset adds to the results rather than replacing them."""
        return cells.table_cells(settings, ALGORITHMS, lambda setting, algo: self.cell(setting, algo, optional=True))

    def cdc_settings(self, settings: tuple[tuple[str, int], ...] = thesis.SETTINGS) -> list[tuple[str, int]]:
        """The settings of a CDC analysis: the chosen ones and those whose CDC cell is trained."""
        return [s for s in settings if self.selected((s,)) or self.cell(s, "cdc", optional=True) is not None]

    def write(self, name: str, text: str) -> None:
        cells.write_result(self.out, name, text)

    def heading(self, title: str) -> str:
        b = self.budget
        sizes = ", ".join(f"{name} {value}" for name, value in b.sizes.items())
        if b.smoke_episodes is not None:
            episodes = f"{b.smoke_episodes} training episodes per setting"
        elif b.episode_fraction == 1:
            episodes = "the thesis's training episodes (section 4.3.2)"
        else:
            episodes = f"{b.episode_fraction:g} of the thesis's training episodes (section 4.3.2)"
        return (
            f"# {title}\n\nBudget `{b.name}`: {episodes}, an evaluation every {b.episodes_per_period:,} episodes,"
            f" seeds {', '.join(map(str, b.seed_numbers()))}, minibatches of {b.batch_size}, {sizes};"
            f" {b.test_episodes} test episodes per seed of the best model by training reward (greedy policies)."
            f" {cells.machines(self.out)}, jax {jax.__version__}. Each cell: ours mean ± std over all test episodes"
            " of all seeds (the thesis's in brackets).\n\n"
        )

    def skipped(self, command: str, why: str) -> None:
        print(f"{command}: {why}; skipped")

    def without_cdc(self, command: str, settings: list[tuple[str, int]]) -> bool:
        """Whether a command of CDC's has nothing to run: CDC not asked for, or none of its settings."""
        if "cdc" not in self.algos:
            self.skipped(command, "cdc is not among --algos")
        elif not settings:
            self.skipped(command, "no setting selected")
        return "cdc" not in self.algos or not settings

    # --- table 4.1 and figures 4.4, 4.5 -----------------------------------------------------------
    def table_4_1(self) -> None:
        if not self.selected():
            return self.skipped("table-4-1", "no setting selected")
        shown = self.shown()
        text = self.heading("Table 4.1: the algorithms on the eight settings")
        for env in (e for e in ENVS if any(s[0] == e for s in shown)):
            mine: dict[str, dict] = {}
            theirs: dict[str, dict] = {}
            columns = []
            for setting in (s for s in shown if s[0] == env):
                columns += [((setting, m), f"N = {setting[1]}: {thesis.METRIC_LABELS[m]}") for m in thesis.ENV_METRICS[env]]
                for algo in ALGORITHMS:
                    theirs.setdefault(algo, {}).update({(setting, m): c for m, c in thesis.TABLE_4_1[setting][algo].items()})
                    if algo in shown[setting]:  # else not trained: "—"
                        summary = ours(shown[setting][algo], thesis.ENV_METRICS[env])
                        mine.setdefault(algo, {}).update({(setting, m): c for m, c in summary.items()})
            text += f"## {thesis.ENV_LABELS[env]}\n\n"
            text += analysis.comparison_table(columns, ALGORITHMS, mine, theirs, thesis.ALGORITHM_LABELS, "Algorithm")
            if env == "navigation_control":
                text += (
                    "\nOur reward and collisions are the environment's (envs/navigation/navigation_control.py):"
                    " the thesis's reward is ours - 25 (openai's count of each agent's collision with itself) and its"
                    " # collisions twice ours (a colliding pair counted once per agent).\n"
                )
            text += "\n"
        text += self.rankings(shown)
        text += self.final_models(shown)
        self.write("table_4_1.md", text)

    def rankings(self, shown: dict[tuple[str, int], dict[str, dict]]) -> str:
        """Each setting's algorithms by the best models' reward, with the pairs that five seeds
        tell apart and the thesis's rank beside ours (`analysis.ranking_table`)."""
        names = thesis.ALGORITHM_LABELS
        text = (
            "## Rankings by reward\n\n"
            "The best models of each setting by mean reward. A is above B beyond the spread between seeds"
            " when A's lowest seed mean is above B's highest; the others are tied with it. The thesis's rank"
            " is among the nine it ran there.\n\n"
        )
        for setting, records in shown.items():
            if not records:
                continue
            seed_means = {
                names[a]: cells.model_record(r, "best")["metrics"]["return"]["per_seed_mean"] for a, r in records.items()
            }
            theirs = {names[a]: row["return"][0] for a, row in thesis.TABLE_4_1[setting].items()}
            text += f"### {label(setting)}\n\n" + analysis.ranking_table(seed_means, theirs) + "\n"
        return text

    def final_models(self, shown: dict[tuple[str, int], dict[str, dict]]) -> str:
        """The final models' reward beside the best ones' (chapter 3's protocol against chapter 4's)."""
        lines = ["| Setting | Algorithm | best model | final model | training reward of the best |", "|---|---|---:|---:|---:|"]
        for setting, records in shown.items():
            for algo, record in records.items():
                best = analysis.format_cell(cells.cell_summary(record, "best")["return"])
                final = analysis.format_cell(cells.cell_summary(record)["return"])
                train = [r for r in record["best"]["train_return"] if r is not None]
                train_text = f"{np.mean(train):.2f}" if train else "—"
                lines.append(f"| {label(setting)} | {thesis.ALGORITHM_LABELS[algo]} | {best} | {final} | {train_text} |")
        intro = (
            "Reward of the best model by training reward (the table above) and of the final model (chapter 3's"
            " protocol), over the same test episodes; the last column is the best period's mean return of its"
            " exploration episodes, averaged over seeds.\n\n"
        )
        return "## Best and final models\n\n" + intro + "\n".join(lines) + "\n"

    def figures_4_4_4_5(self) -> None:
        text = self.heading("Figures 4.4 and 4.5: learning curves")
        for figure, settings in FIGURES.items():
            panels = {
                label(setting): {thesis.ALGORITHM_LABELS[algo]: curve(record) for algo, record in records.items()}
                for setting, records in self.shown(settings).items()
                if records
            }
            if panels:
                path = self.out / f"figure_{figure}.png"
                analysis.learning_curves(path, panels, f"Figure {figure.replace('_', '.')} ({self.budget.name})")
                text += f"- `{path.name}`: {', '.join(panels)}\n"
        text += (
            "\nEach line: the greedy policy's mean reward over the evaluation episodes of each period, the mean over"
            " seeds, with a band from the lowest to the highest seed, against the training episodes finished"
            " (warm-up included, mean over seeds).\n"
        )
        self.write("figures_4_4_4_5.md", text)

    # --- table 4.3 -------------------------------------------------------------------------------
    def table_4_3(self) -> None:
        trained = thesis.TABLE_4_3_TRAINED
        tested = [n for n in TEST_AGENTS if n in self.test_agents]
        if trained[0] not in self.envs or not tested:
            return self.skipped("table-4-3", f"needs {trained[0]} and a tested N in {TEST_AGENTS}")
        mine: dict[int, dict[str, Any]] = {n: {} for n in tested}
        for algo in ("ddpg", "cdc"):
            if algo not in self.algos:
                continue
            config, actors = cells.load_actors(self.out, self.cell(trained, algo), "best")
            for n in tested:
                per_episode = self.other_team(config, actors, n)
                distance = np.asarray(per_episode["distance"], dtype=float)
                mine[n][algo] = (float(distance.mean()), float(distance.std()))
        columns = [(algo, thesis.ALGORITHM_LABELS[algo]) for algo in ("ddpg", "cdc")]
        text = self.heading(f"Table 4.3: trained with {trained[1]} agents on {thesis.ENV_LABELS[trained[0]]}, tested with 3 to 8")
        text += analysis.comparison_table(columns, tested, mine, thesis.TABLE_4_3, {}, "# agents")
        text += (
            "\nThe metric is the farthest agent's distance to the landmark (the environment's `distance`), over the"
            " test episodes of every seed's best model. CDC's actors are independent of N and run as trained."
            " DDPG's are one network per agent: with N agents, agent i runs the trained agent of its role"
            " (`ddpg_roles`: the two leaders the trained leaders, member k the trained member k mod 2).\n"
        )
        self.write("table_4_3.md", text)

    def other_team(self, config: Any, actors: Any, n_agents: int) -> dict:
        """Per-episode metrics of trained actors (every seed) run with `n_agents` agents."""
        if n_agents == config.n_agents:
            return evaluate_seeds(make_trainer(config), actors)
        trainer = make_trainer(config)
        if trainer.algorithm.agent_count_free(config, config.settings()):
            return evaluate_seeds(trainer, actors, env=config.replace(n_agents=n_agents).make_env())
        if not trainer.networks.actor_per_agent:
            raise ValueError(f"{config.algo}'s shared actors read agent ids: they cannot run {n_agents} agents")
        roles = ddpg_roles(config.n_agents, n_agents, getattr(unwrapped(trainer.env), "n_leaders", 0))
        other = make_trainer(config.replace(n_agents=n_agents))
        return evaluate_seeds(other, jax.tree.map(lambda x: x[:, roles], actors))

    # --- CDC's communication (table 4.4, figures 4.6-4.9) ----------------------------------------------
    def cdc_episodes(self, setting: tuple[str, int], n_episodes: int, seeds: int | None = None) -> list[dict]:
        """CDC's best model's test episodes on `setting` through `networks.messages`, one dict
        per seed (`play_messages`, from the keys of the seed's test episodes)."""
        config, actors = cells.load_actors(self.out, self.cell(setting, "cdc"), "best")
        trainer = make_trainer(config)
        keys = evaluation_keys(config.seed, config.seeds, config.seed_stride)
        return [
            play_messages(trainer, jax.tree.map(lambda x, s=s: x[s], actors), keys[s], n_episodes)
            for s in range(config.seeds if seeds is None else seeds)
        ]

    def table_4_4(self) -> None:
        settings = self.cdc_settings(DEGREE_SETTINGS)
        if self.without_cdc("table-4-4", settings):
            return
        mine: dict[tuple[str, int], dict[str, Any]] = {}
        for setting in settings:
            firsts, lasts = [], []
            for episodes in self.cdc_episodes(setting, self.budget.test_episodes):
                degree = analysis.degrees(episodes["messages"]["heat_kernel"], 1.0 / setting[1])  # [E, T, N]
                first, last = analysis.first_and_last(degree, episodes["running"])
                firsts.append(first)
                lasts.append(last)
            mine[setting] = {
                moment: (float(np.mean(values)), float(np.std(values)))
                for moment, values in (("first", np.concatenate(firsts)), ("last", np.concatenate(lasts)))
            }
        columns = [("first", "Beginning of episode"), ("last", "End of episode")]
        text = self.heading("Table 4.4: degree centrality of CDC's graphs")
        text += analysis.comparison_table(
            columns, settings, mine, thesis.TABLE_4_4, {s: label(s) for s in settings}, "Environment"
        )
        text += (
            "\nAn agent's degree is the number of other agents v whose weight H*_uv in its message (eq. 4.6) exceeds"
            " 1/N, the weight of a uniform average; mean ± std over every agent of every test episode of every seed"
            " (the best model), at the episode's first step and at its last (Formation and Line end on success).\n"
        )
        self.write("table_4_4.md", text)

    def graph_rows(self, settings: tuple[tuple[str, int], ...]) -> dict[str, dict]:
        """One test episode of the first seed's best CDC model per setting: positions, weights."""
        rows = {}
        for setting in self.cdc_settings(settings):
            episode = self.cdc_episodes(setting, 1, seeds=1)[0]
            length = int(episode["running"][0].sum())
            # The positions the agents observed at each step: the reset's, then each step's result.
            agents = np.concatenate([episode["initial_state"].agent_pos[0][None], episode["state"].agent_pos[0]])[:length]
            landmarks = np.concatenate([episode["initial_state"].landmark_pos[0][None], episode["state"].landmark_pos[0]])
            rows[label(setting)] = {
                "agents": agents,
                "landmarks": landmarks[:length],
                "weights": episode["messages"]["heat_kernel"][0, :length],
                "steps": np.unique(np.linspace(0, length - 1, GRAPH_STEPS).round().astype(int)),
                "leaders": getattr(unwrapped(self.budget.config(*setting, "cdc").make_env()), "n_leaders", 0),
            }
        return rows

    def figures_4_6_4_7(self) -> None:
        if self.without_cdc("figures-4-6-4-7", self.selected()):
            return
        text = self.heading("Figures 4.6 and 4.7: CDC's graphs over an episode")
        for figure, settings in GRAPH_FIGURES.items():
            rows = self.graph_rows(settings)
            if rows:
                path = self.out / f"figure_{figure}.png"
                title = f"Figure {figure.replace('_', '.')}: CDC's H over an episode ({self.budget.name})"
                analysis.graph_figure(path, rows, title)
                steps = "; ".join(f"{name}: t = {', '.join(map(str, row['steps']))}" for name, row in rows.items())
                text += f"- `{path.name}`: {steps}\n"
        text += (
            "\nThe first seed's best model plays its first test episode; each panel shows the positions at step t, the"
            " paths so far, landmarks black, agents blue, leaders red, and a line between two agents of width"
            " proportional to (H*_uv + H*_vu) / 2 (the largest of the episode the widest; below 1% of it not drawn).\n"
        )
        self.write("figures_4_6_4_7.md", text)

    def figures_4_8_4_9(self) -> None:
        if self.without_cdc("figures-4-8-4-9", self.selected()):
            return
        text = self.heading("Figures 4.8 and 4.9: CDC's episode-averaged graphs")
        for figure, settings in AVERAGED_FIGURES.items():
            rows = {name: row["weights"].mean(axis=0) for name, row in self.graph_rows(settings).items()}
            if rows:
                path = self.out / f"figure_{figure}.png"
                title = f"Figure {figure.replace('_', '.')}: CDC's averaged H ({self.budget.name})"
                centralities = analysis.averaged_graph_figure(path, rows, title)
                text += f"- `{path.name}`\n\n| Setting | eigenvector centrality of agents 0, 1, ... |\n|---|---|\n"
                for name, centrality in centralities.items():
                    text += f"| {name} | {', '.join(f'{c:.3f}' for c in centrality)} |\n"
                text += "\n"
        text += (
            "H = the mean of H*^t over the steps of the episode of figures 4.6 and 4.7 (section 4.5); node size and"
            " colour: networkx's eigenvector centrality of the graph of the pairs' weights (H_uv + H_vu) / 2. In Pack"
            " Control agents 0 and 1 are the leaders.\n"
        )
        self.write("figures_4_8_4_9.md", text)

    # --- how the heat kernel weighs the messages ----------------------------------------------
    def heat_kernel_weights(self) -> None:
        """How far CDC's message weights H* (eq. 4.5-4.6) follow its edge weights S (eq. 4.2): in
        the test episodes of table 4.1's CDC cells, and on random graphs at the cell's grid and at
        Algorithm 2's integer times (cdc.py's docstring, "the grid")."""
        settings = self.cdc_settings()
        if self.without_cdc("heat-kernel-weights", settings):
            return
        header = (
            "| {} | self H*_uu | others' share of m_u | S_uv, others (5%, 50%, 95%) | H*_uv, others (5%, 50%, 95%) |"
            " variation within a row: S | H* |\n|---|---:|---:|---:|---:|---:|---:|\n"
        )

        def row(first: str, stats: dict) -> str:
            spread = lambda name: ", ".join(f"{stats[f'{name}_p{q}']:.3f}" for q in (5, 50, 95))  # noqa: E731
            return (
                f"| {first} | {stats['self']:.3f} | {stats['others_share']:.3f} | {spread('edge')} | {spread('weight')} |"
                f" {stats['edge_variation']:.2f} | {stats['weight_variation']:.2f} |\n"
            )

        text = self.heading("How CDC's heat kernel weighs the messages")
        text += "Every step of the best model's test episodes, per seed:\n\n" + header.format("Setting, seed")
        for setting in settings:
            for seed, episodes in zip(self.budget.seed_numbers(), self.cdc_episodes(setting, self.budget.test_episodes)):
                steps = episodes["running"]
                stats = analysis.weight_statistics(
                    episodes["messages"]["heat_kernel"][steps], episodes["messages"]["edge_weights"][steps]
                )
                text += row(f"{label(setting)}, seed {seed}", stats)
        cdc = self.budget.config(*thesis.THRESHOLD_SETTING, "cdc").cdc
        n = thesis.THRESHOLD_SETTING[1]
        text += (
            f"\nRandom graphs, N = {n}, {RANDOM_GRAPHS:,} each: symmetric edge logits N(mean, std), s = sigmoid, at the"
            f" cells' grid (p_k = {cdc.grid_step:g} k) and at Algorithm 2's integer times (p_k = k), {cdc.grid_points}"
            f" points, threshold {cdc.heat_threshold:g}:\n\n" + header.format("logits, grid")
        )
        rng = np.random.default_rng(0)
        for mean, std in RANDOM_LOGITS:
            upper = np.triu(rng.normal(mean, std, (RANDOM_GRAPHS, n, n)))  # mirrored: s_uv = s_vu
            edges = 1.0 / (1.0 + np.exp(-(upper + np.swapaxes(np.triu(upper, 1), -1, -2))))
            for step in (cdc.grid_step, INTEGER_GRID_STEP):
                weights = heat_kernel.stable_heat_kernel(
                    jnp.asarray(edges, jnp.float32), step, cdc.grid_points, cdc.heat_threshold, cdc.heat_kernel_method
                )
                text += row(f"N({mean:g}, {std:g}), p_k = {step:g} k", analysis.weight_statistics(np.asarray(weights), edges))
        text += (
            "\nH*_uv is the weight of v's message c_uv in u's m_u (eq. 4.6), S_uv the edge the pair networks learn (eq."
            " 4.2). The variation within a row is the coefficient of variation (std / mean) of the other agents' values"
            " in an agent's row, averaged over rows: how selectively an agent weighs the others (0: all alike).\n"
        )
        self.write("heat_kernel_weights.md", text)

    # --- figure 4.10 and table 4.5 ------------------------------------------------------------
    def cdc_variants(
        self, variants: dict[Any, tuple[str, dict]], tag: Callable[[Any], str], chosen: Callable[[Any], bool] = lambda key: True
    ) -> dict[Any, dict]:
        """The records of CDC's variants on table 4.5's setting (Formation Control N = 4), the
        `chosen` ones trained first; with `only_trained`, or for a variant not chosen, those
        trained (the others left out)."""
        found = {
            key: self.cell(
                thesis.THRESHOLD_SETTING,
                "cdc",
                tag(key),
                optional=self.only_trained or not chosen(key),
                train=chosen(key),
                **changes,
            )
            for key, (_, changes) in variants.items()
        }
        return {key: record for key, record in found.items() if record is not None}

    def figure_4_10(self) -> None:
        if self.without_cdc("figure-4-10", self.selected((thesis.THRESHOLD_SETTING,))):
            return
        records = self.cdc_variants(ABLATIONS, lambda key: key)
        if not records:
            return self.skipped("figure-4-10", "no variant trained")
        text = self.heading(f"Figure 4.10: CDC's variants on {label(thesis.THRESHOLD_SETTING)}")
        panels = {label(thesis.THRESHOLD_SETTING): {ABLATIONS[key][0]: curve(r) for key, r in records.items()}}
        analysis.learning_curves(self.out / "figure_4_10.png", panels, f"Figure 4.10 ({self.budget.name})", columns=1)
        metrics = thesis.ENV_METRICS[thesis.THRESHOLD_SETTING[0]]
        columns = [(m, thesis.METRIC_LABELS[m]) for m in metrics]
        mine = {ABLATIONS[key][0]: ours(r, metrics) for key, r in records.items()}
        text += "`figure_4_10.png`: learning curves as figures 4.4, 4.5. The best models' test episodes:\n\n"
        variants = [name for name, _ in ABLATIONS.values()]  # every one: "—" where not trained (--only-trained)
        text += analysis.comparison_table(columns, variants, mine, {}, {}, "Variant")
        self.write("figure_4_10.md", text)

    def table_4_5(self) -> None:
        if self.without_cdc("table-4-5", self.selected((thesis.THRESHOLD_SETTING,))):
            return
        variants = {s: ("", changes) for s, changes in THRESHOLDS.items()}
        records = self.cdc_variants(variants, lambda s: f"s_{s:g}" if THRESHOLDS[s] else "", lambda s: s in self.thresholds)
        metrics = thesis.ENV_METRICS[thesis.THRESHOLD_SETTING[0]]
        columns = [(m, thesis.METRIC_LABELS[m]) for m in metrics]
        mine = {s: ours(r, metrics) for s, r in records.items()}
        text = self.heading(f"Table 4.5: CDC's heat-kernel threshold s on {label(thesis.THRESHOLD_SETTING)}")
        rows = {s: f"CDC s = {s:g}" for s in THRESHOLDS}
        text += analysis.comparison_table(columns, list(THRESHOLDS), mine, thesis.TABLE_4_5, rows, "Method")
        self.write("table_4_5.md", text)


def curve(record: dict) -> tuple[np.ndarray, np.ndarray]:
    """A cell's learning curve: (training episodes finished, mean over seeds; greedy reward [seeds, periods])."""
    episodes = np.asarray(record["curve"].get("seed_episodes", [record["curve"]["episodes"]]), dtype=float).mean(axis=0)
    return episodes, np.asarray(record["curve"]["eval_return"], dtype=float)


COMMANDS = {
    "table-4-1": Experiment.table_4_1,
    "figures-4-4-4-5": Experiment.figures_4_4_4_5,
    "table-4-3": Experiment.table_4_3,
    "table-4-4": Experiment.table_4_4,
    "figures-4-6-4-7": Experiment.figures_4_6_4_7,
    "figures-4-8-4-9": Experiment.figures_4_8_4_9,
    "figure-4-10": Experiment.figure_4_10,
    "table-4-5": Experiment.table_4_5,
    "heat-kernel-weights": Experiment.heat_kernel_weights,
}

Command = Literal[
    "table-4-1",
    "figures-4-4-4-5",
    "table-4-3",
    "table-4-4",
    "figures-4-6-4-7",
    "figures-4-8-4-9",
    "figure-4-10",
    "table-4-5",
    "heat-kernel-weights",
    "all",
]


def main(
    command: tyro.conf.Positional[Command],
    budget: Literal["smoke", "reduced", "thesis"] = "smoke",
    envs: tuple[str, ...] = ENVS,
    algos: tuple[str, ...] = ALGORITHMS,
    agents: tuple[int, ...] = AGENTS,
    test_agents: tuple[int, ...] = TEST_AGENTS,
    thresholds: tuple[float, ...] = THRESHOLD_VALUES,
    results_dir: Path = ROOT,
    only_trained: bool = False,
    seeds: tuple[int, ...] = (),
) -> None:
    """Runs one chapter 4 experiment (or all) at a budget, training the cells of the chosen
    environments, algorithms and numbers of agents (table 4.1's settings by team size);
    table 4.1, its learning curves and CDC's analyses also show every cell trained before.
    --test-agents: the teams table 4.3 tests Pack Control's N = 4 actors with; --thresholds:
    the values of s whose cells table 4.5 trains (it shows every one trained). With
    --only-trained, table 4.1, its learning curves, figure 4.10 and table 4.5 show the cells
    already trained and train none (the others "—"). --seeds trains a cell too long for one
    sitting in parts: only these of each chosen cell's seeds (consecutive seeds of the
    budget's, e.g. --seeds 1 2001 4001, then --seeds 6001 8001); its record is assembled, and
    shown, once the parts cover every seed."""
    cells.refuse_unknown(
        {
            "envs": (envs, ENVS),
            "algos": (algos, ALGORITHMS),
            "agents": (agents, AGENTS),
            "test_agents": (test_agents, TEST_AGENTS),
            "thresholds": (thresholds, THRESHOLD_VALUES),
        }
    )
    part = cells.seeds_option(seeds, budgets.get(budget).seed_numbers())
    experiment = Experiment(
        budgets.get(budget), results_dir, envs, algos, agents, test_agents, only_trained, thresholds, part
    )
    cells.run_commands(COMMANDS, command, experiment)


if __name__ == "__main__":
    tyro.cli(main)
