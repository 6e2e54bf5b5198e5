"""The chapter 3 experiments, one command each:

    python -m experiments.chapter3 table-3-1 --budget reduced
    python -m experiments.chapter3 all --budget smoke

Commands: table-3-1 (five algorithms, six environments, two agents), table-3-2 and
table-3-3 (Cooperative Navigation and its partially observable version with 3 to 6
agents), table-3-4 (MD-MADDPG's ablations), table-3-5 (MD-MADDPG with its memory
corrupted at evaluation), figures (3.3 and 3.4: PCA of what the agents write and read),
seeds (figures 3.5 and 3.6: seed sensitivity, MANOVA), memory (figure 3.7: reward
against memory size), memory-probe (whether the memory carries information: the device
swapped between episodes or reset each step, and a decoder of the partner's position),
all. Every run is vmapped over the budget's seeds. Results go to
experiments/results/chapter3/<budget>/ next to the thesis's numbers; a cell already there
is not trained again (delete its files to redo it). --envs, --algos and --agents choose the
cells to train; tables 3.1-3.5 show those and every cell trained before, so that a run on a
subset adds to the results without dropping the rest. --seeds trains a cell too long for one
sitting (the long budget's Waterworld) in parts of its seeds, as chapter 4's does.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

import jax
import numpy as np
import tyro

import envs
from envs.core.wrappers import unwrapped
from experiments import cells
from experiments.chapter3 import analysis, budgets, communication, memory_probe
from experiments.chapter3 import thesis_numbers as thesis
from marljax import report
from marljax.sweep import config_seeds
from marljax.train import make_trainer

ROOT = Path(__file__).resolve().parents[2] / "experiments" / "results" / "chapter3"
ENVS = tuple(thesis.ENV_METRICS)
FIGURE_ENVS = ("sequential_cn", "swapping_cn", "sync_cn", "waterworld")
SEED_STUDY_FIGURES = {"swapping_cn": "3_5", "sequential_cn": "3_6"}  # env -> the thesis's figure of its seed study
PROBE_ENVS = ("sequential_cn", "swapping_cn", "sync_cn")  # memory-probe: the coordination tasks with a partner to locate
FIGURE_CANDIDATES = 30  # episodes traced for figures 3.3, 3.4; `analysis.choose_episode` picks one
SEED_STUDY_VARIABLES = "reward, distance travelled"  # the MANOVA's dependent variables, figures 3.5, 3.6
ABLATIONS = {"no_context": {"memory_context": False}, "no_read": {"memory_read": False}, "no_write": {"memory_write": False}}
CORRUPTION_STD = 1.0  # section 3.6.2: N(0, 1)


def ours(record: dict, env: str) -> dict:
    """A cell's results under the thesis's metric names."""
    summary = cells.cell_summary(record)
    return {metric: summary[name] for metric, name in thesis.ENV_METRIC_NAMES[env].items() if name in summary}


def by_metric(records: dict[str, dict], env: str) -> dict[str, dict]:
    """metric -> column -> (mean, std) of one row's records, as `analysis.markdown_table` reads them."""
    results: dict[str, dict] = {}
    for column, record in records.items():
        for metric, cell in ours(record, env).items():
            results.setdefault(metric, {})[column] = cell
    return results


def labels(shown: dict[str, dict]) -> dict[str, str]:
    """The rows' labels of a table whose rows are environments, in its order."""
    return {env: thesis.ENV_LABELS[env] for env in shown}


@dataclasses.dataclass
class Experiment:
    budget: budgets.Budget
    root: Path = ROOT
    envs: tuple[str, ...] = ENVS
    algos: tuple[str, ...] = thesis.ALGORITHMS
    agents: tuple[int, ...] = thesis.N_AGENTS
    part_seeds: tuple[int, ...] | None = None  # --seeds: train only this part of each chosen cell's seeds

    @property
    def out(self) -> Path:
        return self.root / self.budget.name

    def cell(self, env: str, algo: str, n_agents: int = 2, tag: str = "", train: bool = True, **changes) -> dict | None:
        """The cell's record, trained first unless it is there (without `train`: None then).
        With --seeds, a cell not trained yet trains that part of its seeds and is None until
        its parts cover them all (experiments/cells.py)."""
        name = f"{env}-{n_agents}-{algo}" + (f"-{tag}" if tag else "")
        config = self.budget.config(env, algo, n_agents, **changes)
        return cells.run_cell(self.out, name, config, train=train, seeds=self.part_seeds if train else None)

    def analysed_cells(self, envs: Sequence[str], cell: Callable[[str, bool], dict | None] | None = None) -> dict[str, dict]:
        """env -> record of the MD-MADDPG cells an analysis of `envs` reads (figures, seeds,
        memory-probe): the chosen environments' (trained first) and every other one trained
        before at the budget, so that a run on a subset adds to the analysis's file rather than
        replacing it. `cell(env, train)` finds a cell other than table 3.1's."""
        cell = cell or (lambda env, train: self.cell(env, "md_maddpg", train=train))
        found = {env: cell(env, env in self.envs) for env in envs}
        return {env: record for env, record in found.items() if record is not None}

    def table_3_1_cells(self) -> dict[str, dict[str, dict]]:
        """env -> algorithm -> record of table 3.1 (two agents; MAAC on Waterworld is NA)."""
        algos = {env: [a for a in thesis.ALGORITHMS if thesis.TABLE_3_1[env]["return"][a] is not None] for env in ENVS}
        return cells.table_cells(
            ENVS,
            thesis.ALGORITHMS,
            lambda env, algo: self.cell(env, algo, train=env in self.envs and algo in self.algos) if algo in algos[env] else None,
        )

    def write(self, name: str, text: str) -> None:
        cells.write_result(self.out, name, text)

    def heading(self, title: str) -> str:
        b = self.budget
        sizes = ", ".join(f"{name} {value}" for name, value in b.sizes.items()) or "the thesis's (section 3.4.2)"
        return (
            f"# {title}\n\nBudget `{b.name}`: {b.episodes:,} training episodes of 100 steps (Waterworld"
            f" {b.waterworld_episodes:,} of {b.waterworld_episode_length:,}), {b.seeds} seeds, minibatches of"
            f" {b.batch_size}, network sizes: {sizes}; evaluation over {b.seeds * b.test_episodes_per_seed:,} episodes in"
            f" all ({b.test_episodes_per_seed:,} per seed, greedy policies). {cells.machines(self.out)}, jax"
            f" {jax.__version__}. Each cell: ours mean ± std (thesis mean ± std).\n\n"
        )

    # --- tables ------------------------------------------------------------------------------
    def table_3_1(self) -> None:
        shown = self.table_3_1_cells()
        results = {env: by_metric(records, env) for env, records in shown.items()}
        table = analysis.markdown_table(
            results, thesis.TABLE_3_1, thesis.ALGORITHMS, None, labels(shown), thesis.METRIC_LABELS, thesis.ALGORITHM_LABELS
        )
        text = self.heading("Table 3.1: five algorithms on six environments, two agents") + table
        references = self.references({thesis.ENV_LABELS[env]: (env, 2) for env, row in shown.items() if row}, "Environment")
        self.write("table_3_1.md", text + "\n" + references + "\n" + self.final_and_best(shown))

    def final_and_best(self, shown: dict[str, dict[str, dict]]) -> str:
        """Table 3.1's reward of the final model (chapter 3's protocol) beside the best model's
        by training reward (chapter 4's, section 4.4.1), over the same test episodes."""
        lines = [
            "| Environment | Algorithm | final model | best model | training reward of the best |",
            "|---|---|---:|---:|---:|",
        ]
        for env, records in shown.items():
            for algo, record in records.items():
                final = analysis.format_cell(cells.cell_summary(record)["return"])
                if "best" in record:
                    best = analysis.format_cell(cells.cell_summary(record, "best")["return"])
                    train = [r for r in record["best"]["train_return"] if r is not None]
                    train_text = f"{np.mean(train):.2f}" if train else "—"
                else:
                    best, train_text = "— (trained before it was kept)", "—"
                lines.append(f"| {thesis.ENV_LABELS[env]} | {thesis.ALGORITHM_LABELS[algo]} | {final} | {best} | {train_text} |")
        intro = (
            "## Final and best models\n\nThe final model's reward (the table above, chapter 3's protocol) beside the"
            " best model's by training reward (the actors of the evaluation period whose exploration episodes had the"
            " highest mean return; chapter 4's protocol, section 4.4.1), over the same test episodes.\n\n"
        )
        return intro + "\n".join(lines) + "\n"

    def references(self, rows: dict[str, tuple[str, int]], row_header: str) -> str:
        """The scripted and random policies' rewards on the same environments: the scale of
        each row. `rows` maps a row's label to its (environment, number of agents)."""
        lines = [f"| {row_header} | scripted policy | random policy |", "|---|---:|---:|"]
        for label, (env, n_agents) in rows.items():
            made = self.budget.config(env, "maddpg", n_agents).make_env()
            rewards = []
            for policy in ("scripted", "random"):
                returns = envs.evaluate(made, jax.random.key(0), policy, self.budget.final_episodes)["return"]
                rewards.append(f"{returns.mean():.2f} ± {returns.std():.2f}")
            lines.append(f"| {label} | {rewards[0]} | {rewards[1]} |")
        intro = "Reference rewards over the same number of episodes (the reward scales are this project's, not the thesis's):"
        return intro + "\n\n" + "\n".join(lines) + "\n"

    def scaling(self, number: str, env: str, published: dict) -> None:
        shown = cells.table_cells(
            thesis.N_AGENTS,
            thesis.ALGORITHMS,
            lambda n, algo: self.cell(env, algo, n, train=n in self.agents and algo in self.algos),
        )
        results = {n: by_metric(records, env) for n, records in shown.items()}
        table = analysis.markdown_table(
            results,
            published,
            thesis.ALGORITHMS,
            thesis.SCALING_METRICS,
            {n: str(n) for n in shown},
            thesis.METRIC_LABELS,
            thesis.ALGORITHM_LABELS,
            row_header="# agents",
        )
        title = f"Table 3.{number}: {thesis.ENV_LABELS[env]} with 3 to 6 agents"
        references = self.references({str(n): (env, n) for n, row in shown.items() if row}, "# agents")
        self.write(f"table_3_{number}.md", self.heading(title) + table + "\n" + references)

    def table_3_2(self) -> None:
        self.scaling("2", "cn", thesis.TABLE_3_2)

    def table_3_3(self) -> None:
        self.scaling("3", "po_cn", thesis.TABLE_3_3)

    def table_3_4(self) -> None:
        changes = {"md_maddpg": {}} | ABLATIONS  # variant -> MD-MADDPG's settings
        shown = cells.table_cells(
            ENVS,
            thesis.VARIANTS,
            lambda env, variant: self.cell(
                env, "md_maddpg", tag="" if variant == "md_maddpg" else variant, train=env in self.envs, **changes[variant]
            ),
        )
        results = {env: by_metric(records, env) for env, records in shown.items()}
        table = analysis.markdown_table(
            results, thesis.TABLE_3_4, thesis.VARIANTS, None, labels(shown), thesis.METRIC_LABELS, thesis.VARIANT_LABELS
        )
        self.write("table_3_4.md", self.heading("Table 3.4: MD-MADDPG without context, read or write") + table)

    def table_3_5(self) -> None:
        corrupted, clean = {}, {}
        shown = cells.table_cells(ENVS, ("md_maddpg",), lambda env, algo: self.cell(env, algo, train=env in self.envs))
        for env, record in ((env, row["md_maddpg"]) for env, row in shown.items() if row):
            config, actors = cells.load_actors(self.out, record)
            per_episode = cells.evaluate(config, actors, CORRUPTION_STD)
            summary = cells.cell_summary({"metrics": report.summarise(make_trainer(config).env, per_episode)})
            corrupted[env] = {m: summary[name] for m, name in thesis.ENV_METRIC_NAMES[env].items() if name in summary}
            clean[env] = ours(record, env)
        rows = labels(shown)
        column = {None: "MD-MADDPG, noise"}
        table = analysis.markdown_table(corrupted, thesis.TABLE_3_5, None, None, rows, thesis.METRIC_LABELS, column)
        column = {None: "MD-MADDPG, no noise"}
        clean_table = analysis.markdown_table(clean, thesis.TABLE_3_5, None, None, rows, thesis.METRIC_LABELS, column)
        note = (
            f"Gaussian noise of standard deviation {CORRUPTION_STD} added to the memory before every agent's access, at"
            " evaluation only, on the MD-MADDPG policies of table 3.1.\n\n"
        )
        text = self.heading("Table 3.5: MD-MADDPG with its memory corrupted at evaluation") + note + table
        text += "\nThe same policies without noise (in brackets, the thesis's noisy numbers again):\n\n" + clean_table
        self.write("table_3_5.md", text)

    # --- figures -----------------------------------------------------------------------------
    def figures(self) -> None:
        lines = ["| Environment | Vector | Agent | Variance explained by PC1-3 |", "|---|---|---|---:|"]
        choices = ["| Environment | Last phase | Episodes reaching it | Traced episode |", "|---|---|---:|---|"]
        for env, record in self.analysed_cells(FIGURE_ENVS).items():
            config, actors = cells.load_actors(self.out, record)
            trainer = make_trainer(config)
            actor = jax.tree.map(lambda x: x[0], actors)  # the first seed's policy
            episodes = communication.trace(trainer, actor, jax.random.key(2024), FIGURE_CANDIDATES)
            last = communication.last_phase(trainer.env)
            choice = analysis.choose_episode(episodes["phase"], last)
            reaching = f"{choice.reaching_last} of {choice.candidates}"
            last_text, reaching = ("none", "—") if last is None else (str(last), reaching)
            choices.append(f"| {thesis.ENV_LABELS[env]} | {last_text} | {reaching} | {choice.describe()} |")
            episode = jax.tree.map(lambda x, i=choice.episode: x[i], episodes)
            for vector, figure in (("write", "3_3"), ("read", "3_4")):
                symbol = "m′" if vector == "write" else "r_i"
                title = f"{thesis.ENV_LABELS[env]}: principal components of {symbol} ({self.budget.name})\n{choice.describe()}"
                path = self.out / f"figure_{figure}_{env}.png"
                ratios = analysis.communication_figure(path, episode[vector], episode["phase"], title)
                for agent, ratio in enumerate(ratios):
                    lines.append(f"| {thesis.ENV_LABELS[env]} | {vector} | {agent + 1} | {float(np.sum(ratio)):.1%} |")
        text = self.heading("Figures 3.3 and 3.4: what MD-MADDPG's agents write and read")
        text += (
            f"The first seed's greedy policy plays {FIGURE_CANDIDATES} episodes; each figure shows the first of them that"
            " reaches the task's last phase, or, where none does, the first that reaches the highest phase any of them"
            " reaches (`analysis.choose_episode`): figure_3_3_<env>.png (writes m′), figure_3_4_<env>.png (reads r_i).\n\n"
        )
        text += "\n".join(choices) + "\n\n"
        text += (
            f"The thesis reports that three components explain over {thesis.PCA_EXPLAINED_VARIANCE_AT_LEAST:.0%} of the"
            " variance in all cases.\n\n"
        )
        self.write("figures.md", text + "\n".join(lines) + "\n")

    def seeds(self) -> None:
        lines = ["| Environment | MANOVA p (ours) | MANOVA p (thesis) |", "|---|---:|---:|"]
        study = dataclasses.replace(self.budget, seeds=self.budget.seed_study)

        def seed_study_cell(env: str, train: bool) -> dict | None:
            if study.seeds == self.budget.seeds:  # table 3.1's run has the seeds already
                return self.cell(env, "md_maddpg", train=train)
            return cells.run_cell(self.out, f"{env}-2-md_maddpg-seeds", study.config(env, "md_maddpg"), train=train)

        for env, record in self.analysed_cells(SEED_STUDY_FIGURES, seed_study_cell).items():
            figure = SEED_STUDY_FIGURES[env]
            groups = [
                np.stack([r, d], axis=1)
                for r, d in zip(record["per_episode_return"], record["per_episode"]["distance_travelled"])
            ]
            _, _, _, _, p_value = analysis.manova(groups)
            analysis.seed_boxplot(
                self.out / f"figure_{figure}_{env}.png",
                {seed: np.asarray(r) for seed, r in zip(record["seeds"], record["per_episode_return"])},
                p_value,
                f"MD-MADDPG, {thesis.ENV_LABELS[env]} ({self.budget.name})",
                SEED_STUDY_VARIABLES,
            )
            lines.append(f"| {thesis.ENV_LABELS[env]} | {p_value:.4g} | {thesis.MANOVA_P_VALUES[env]} |")
        text = self.heading("Figures 3.5 and 3.6: seed sensitivity of MD-MADDPG")
        text += f"{study.seeds} seeds; MANOVA (Wilks' lambda) over the per-episode ({SEED_STUDY_VARIABLES}) of each seed;"
        text += " the figures' boxes show the reward only.\n\n"
        self.write("seeds.md", text + "\n".join(lines) + "\n")

    def memory(self) -> None:
        sizes, means, stds = [], [], []
        for size in self.budget.memory_sizes:
            default = self.budget.config("swapping_cn", "md_maddpg").md_maddpg.memory_size
            tag = "" if size == default else f"memory_{size}"  # the default size is table 3.1's run
            record = self.cell("swapping_cn", "md_maddpg", tag=tag, memory_size=size)
            if record is None:
                raise SystemExit(
                    f"error: swapping_cn-2-md_maddpg{'-' + tag if tag else ''} is trained in parts (--seeds): its"
                    " record is assembled once the parts cover the budget's seeds, and figure 3.7 needs it"
                )
            sizes.append(size)
            means.append(record["metrics"]["return"]["mean"])
            stds.append(record["metrics"]["return"]["std"])
        analysis.memory_size_plot(
            self.out / "figure_3_7.png",
            sizes,
            means,
            stds,
            f"MD-MADDPG on Swapping CN ({self.budget.name}):\nreward against memory size",
        )
        rows = "\n".join(f"| {s} | {m:.2f} ± {d:.2f} |" for s, m, d in zip(sizes, means, stds))
        text = self.heading("Figure 3.7: reward against memory size, Swapping CN")
        text += f"The thesis finds {thesis.BEST_MEMORY_SIZE} best with its networks.\n\n"
        text += f"| Memory size | Reward |\n|---:|---:|\n{rows}\n"
        self.write("memory.md", text)

    def memory_probe(self) -> None:
        """Whether the memory carries information (memory_probe.py): the return with the device
        swapped for another episode's or reset each step, and the partner's position decoded
        with and without the read, per seed of table 3.1's MD-MADDPG cells."""
        probed = self.analysed_cells(PROBE_ENVS)
        if not probed:
            return print(f"memory-probe: no MD-MADDPG cell of {', '.join(PROBE_ENVS)} chosen by --envs or trained; skipped")
        lines = [
            "| Environment | seed | return | swapped - none | reset - none | partner R², obs | obs + read |"
            " partner unseen: obs | obs + read | unseen steps |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        n_episodes = max(2, self.budget.final_episodes // self.budget.seeds)
        for env, record in probed.items():
            config, actors = cells.load_actors(self.out, record)
            trainer = make_trainer(config)
            vision = float(getattr(unwrapped(trainer.env).resolve(None), "vision_radius", float("inf")))
            for s, seed in enumerate(record["seeds"]):
                actor = jax.tree.map(lambda x, s=s: x[s], actors)
                key = jax.random.key(seed)  # the same episodes (resets) under every intervention: paired differences
                played = {i: memory_probe.play_intervened(trainer, actor, key, n_episodes, i) for i in memory_probe.INTERVENTIONS}
                base = played["none"]["return"]
                diffs = [paired(played[i]["return"] - base) for i in ("swapped", "reset")]
                probe = memory_probe.partner_probe(played["none"], vision)
                r2 = [f"{probe[k]:.3f}" for k in ("all/obs", "all/obs_read", "unseen/obs", "unseen/obs_read")]
                lines.append(
                    f"| {thesis.ENV_LABELS[env]} | {seed} | {base.mean():.2f} ± {base.std():.2f} | {diffs[0]} | {diffs[1]}"
                    f" | {' | '.join(r2)} | {probe['unseen_fraction']:.1%} |"
                )
        text = self.heading("Does MD-MADDPG's memory carry information? (sections 3.5, 3.6)")
        text += (
            f"Each seed's greedy policy plays {n_episodes} episodes three times from the same resets: as trained, with the"
            " device swapped for another episode's at the same step, and with it reset to the episode's start at every step"
            " (memory_probe.py). The differences are paired, mean ± standard error over episodes. Partner R²: a ridge"
            " decoder of the partner's relative position, fitted on half the episodes and scored on the other half, from"
            " the reader's observation alone and with its read r_i; 'unseen' restricts both to the steps where the partner"
            " is beyond the reader's vision radius (nan where fewer than 50 such steps; the tasks with full observation"
            " have none).\n\n"
        )
        self.write("memory_probe.md", text + "\n".join(lines) + "\n")


def paired(differences: np.ndarray) -> str:
    """Mean ± standard error of paired per-episode differences."""
    return f"{differences.mean():+.2f} ± {differences.std(ddof=1) / np.sqrt(len(differences)):.2f}"


COMMANDS = {
    "table-3-1": Experiment.table_3_1,
    "table-3-2": Experiment.table_3_2,
    "table-3-3": Experiment.table_3_3,
    "table-3-4": Experiment.table_3_4,
    "table-3-5": Experiment.table_3_5,
    "figures": Experiment.figures,
    "seeds": Experiment.seeds,
    "memory": Experiment.memory,
    "memory-probe": Experiment.memory_probe,
}


Command = Literal[
    "table-3-1", "table-3-2", "table-3-3", "table-3-4", "table-3-5", "figures", "seeds", "memory", "memory-probe", "all"
]


def main(
    command: tyro.conf.Positional[Command],
    budget: Literal["smoke", "reduced", "long", "thesis"] = "smoke",
    envs: tuple[str, ...] = ENVS,
    algos: tuple[str, ...] = thesis.ALGORITHMS,
    agents: tuple[int, ...] = thesis.N_AGENTS,
    results_dir: Path = ROOT,
    seeds: tuple[int, ...] = (),
) -> None:
    """Runs one chapter 3 experiment (or all) at a budget, training the cells of the chosen
    environments, algorithms and (tables 3.2, 3.3) numbers of agents; tables 3.1-3.5 also
    show every cell trained before. --seeds trains a cell too long for one sitting in parts:
    only these of each chosen cell's seeds (consecutive seeds of the budget's, e.g. --seeds 0
    1, then --seeds 2); its record is assembled, and shown, once the parts cover every seed
    (the seed study's cells of figures 3.5 and 3.6, with seeds of their own, train whole)."""
    cells.refuse_unknown({"envs": (envs, ENVS), "algos": (algos, thesis.ALGORITHMS), "agents": (agents, thesis.N_AGENTS)})
    chosen = budgets.get(budget)
    part = cells.seeds_option(seeds, config_seeds(chosen.config(ENVS[0], "maddpg")))
    experiment = Experiment(chosen, results_dir, envs, algos, agents, part)
    cells.run_commands(COMMANDS, command, experiment)


if __name__ == "__main__":
    tyro.cli(main)
