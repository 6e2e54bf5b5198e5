"""The chapter 5 benchmark, one command each:

    python -m experiments.chapter5 table-5-4 --budget reduced
    python -m experiments.chapter5 all --budget smoke --conditions drones_normal --algos ddpg maddpg

Commands: table-5-4 (the nine algorithms on the six drone conditions: reward and targets
reached, beside the thesis's), figure-5-2 (their learning curves, a panel per condition),
statistics (interquartile means with stratified bootstrap confidence intervals over seeds,
performance profiles, the probability of improvement between every pair, and which of the
thesis's rankings survive them), all. Each cell is one vmapped program over the budget's
seeds; the tables report the best model by training reward (chapter 4's protocol, section
4.4.1: chapter 5 says nothing else) and table 5.4 ends with the final models beside them.
Results go to experiments/results/chapter5/<budget>/; a cell already there is not trained
again (delete its files to redo it). With --only-trained the commands use the cells there
and train none.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import jax
import numpy as np
import tyro

import envs
from experiments import cells
from experiments.chapter4 import analysis as tables
from experiments.chapter4.__main__ import curve
from experiments.chapter5 import analysis, budgets, statistics
from experiments.chapter5 import thesis_numbers as thesis

ROOT = Path(__file__).resolve().parents[2] / "experiments" / "results" / "chapter5"
ALGORITHMS: tuple[str, ...] = thesis.THESIS_ALGORITHMS
CONDITIONS: tuple[str, ...] = tuple(thesis.CONDITION_LABELS)
REFERENCE_EPISODES = 1_000  # of the random and scripted policies, per condition: the normalisation
BOOTSTRAP_REPS = 2_000
PROFILE_POINTS = 61  # thresholds of the performance profiles, from the lowest score (or 0) to the highest (or 1)


@dataclasses.dataclass
class Experiment:
    budget: budgets.Budget
    root: Path = ROOT
    conditions: tuple[str, ...] = CONDITIONS
    algos: tuple[str, ...] = ALGORITHMS
    only_trained: bool = False  # tables, figures and statistics of the cells there, training none
    seeds: tuple[int, ...] | None = None  # train only these of each chosen cell's seeds (a part: cells.run_cell)

    @property
    def out(self) -> Path:
        return self.root / self.budget.name

    def cell(self, condition: str, algo: str) -> dict | None:
        """The record of `algo` on `condition` with the thesis's 4 drones: trained first when
        --conditions and --algos choose it (unless `only_trained`), None when it is not there."""
        config = self.budget.config(condition, budgets.N_DRONES, algo)
        name = f"{condition}-{budgets.N_DRONES}-{algo}"
        train = not self.only_trained and condition in self.conditions and algo in self.algos
        return cells.run_cell(self.out, name, config, same_config=True, train=train, seeds=self.seeds if train else None)

    def records(self) -> dict[str, dict[str, dict]]:
        """condition -> algorithm -> record of the cells every command shows: the chosen ones
        and every cell trained before, so that a run on a subset adds to the results rather
        than replacing them. Every condition is there, without cells where none is trained."""
        return cells.table_cells(CONDITIONS, ALGORITHMS, self.cell)

    def write(self, name: str, text: str) -> None:
        cells.write_result(self.out, name, text)

    def heading(self, title: str) -> str:
        b = self.budget
        sizes = ", ".join(f"{name} {value}" for name, value in b.sizes.items())
        episodes = b.episodes(CONDITIONS[0], budgets.N_DRONES)
        return (
            f"# {title}\n\nBudget `{b.name}`: {episodes:,} training episodes of 75 steps per condition (budgets.py says why),"
            f" {budgets.N_DRONES} drones, an evaluation every {b.episodes_per_period:,} episodes, seeds"
            f" {', '.join(map(str, b.seed_numbers()))}, minibatches of {b.batch_size}, {sizes}; {b.test_episodes} test"
            f" episodes per seed of the best model by training reward (greedy policies). {cells.machines(self.out)},"
            f" jax {jax.__version__}.\n\n"
        )

    # --- table 5.4 and figure 5.2 ----------------------------------------------------------------
    def table_5_4(self) -> None:
        records = self.records()
        text = self.heading("Table 5.4: the algorithms on the six drone conditions")
        text += "Each cell: ours, mean ± std over all test episodes of all seeds (the thesis's in brackets).\n\n"
        conditions = list(records)
        for block in (conditions[i : i + 2] for i in range(0, len(conditions), 2)):  # two per block, as printed
            columns = [
                ((c, m), f"{thesis.CONDITION_LABELS[c]}: {thesis.METRIC_LABELS[m]}") for c in block for m in thesis.METRICS
            ]
            mine = {a: {} for a in ALGORITHMS}
            theirs = {a: {} for a in ALGORITHMS}
            for c in block:
                for a in ALGORITHMS:
                    theirs[a].update({(c, m): cell for m, cell in thesis.TABLE_5_4[c][a].items()})
                    if a in records[c]:
                        summary = cells.cell_summary(records[c][a], "best")
                        mine[a].update({(c, m): summary[m] for m in thesis.METRICS})
            text += tables.comparison_table(columns, ALGORITHMS, mine, theirs, thesis.ALGORITHM_LABELS, "Algorithm") + "\n"
        lines = ["| Condition | Algorithm | best model | final model | cell time (s) |", "|---|---|---:|---:|---:|"]
        for c, row in records.items():
            for a, record in row.items():
                best = tables.format_cell(cells.cell_summary(record, "best")["return"])
                final = tables.format_cell(cells.cell_summary(record)["return"])
                names = f"{thesis.CONDITION_LABELS[c]} | {thesis.ALGORITHM_LABELS[a]}"
                lines.append(f"| {names} | {best} | {final} | {record['seconds']:.0f} |")
        text += (
            "## Best and final models\n\nReward of the best model by training reward (above) and of the final model,"
            " over the same test episodes; the cell's wall time (5 seeds in one program, compilation included).\n\n"
        )
        self.write("table_5_4.md", text + "\n".join(lines) + "\n")

    def figure_5_2(self) -> None:
        panels = {
            thesis.CONDITION_LABELS[c]: {thesis.ALGORITHM_LABELS[a]: curve(r) for a, r in row.items()}
            for c, row in self.records().items()
            if row
        }
        if not panels:
            return print("figure-5-2: no cell trained; skipped")
        tables.learning_curves(self.out / "figure_5_2.png", panels, f"Figure 5.2 ({self.budget.name})")
        text = self.heading("Figure 5.2: learning curves")
        text += (
            "`figure_5_2.png`: a panel per condition; each line the greedy policy's mean reward over the evaluation"
            " episodes of each period, the mean over seeds, with a band from the lowest to the highest seed, against the"
            " training episodes finished (warm-up included, mean over seeds).\n"
        )
        self.write("figure_5_2.md", text)

    # --- statistics ------------------------------------------------------------------------------
    def references(self, condition: str) -> dict[str, float]:
        """The random and scripted policies' mean reward on a condition (the normalisation)."""
        env = envs.make(condition, n_agents=budgets.N_DRONES)
        key = jax.random.PRNGKey(0)
        return {p: float(envs.evaluate(env, key, p, REFERENCE_EPISODES)["return"].mean()) for p in ("random", "scripted")}

    def statistics(self) -> None:
        records = {c: row for c, row in self.records().items() if row}  # the conditions with cells
        if not records:
            return print("statistics: no cell trained; skipped")
        boot = {"reps": BOOTSTRAP_REPS}
        refs = {c: self.references(c) for c in records}

        def seed_scores(record: dict, metric: str) -> np.ndarray:
            return np.asarray(record["best"]["metrics"][metric]["per_seed_mean"], dtype=float)

        text = self.heading("Chapter 5 statistics: interquartile means, bootstrap intervals, probability of improvement")
        text += (
            "A run is one seed; its score is its best model's mean over its test episodes. IQM: the mean of the middle"
            " 50% of runs (scipy's 25% trimmed mean); intervals: 95% percentile intervals of a stratified bootstrap over"
            f" runs ({BOOTSTRAP_REPS:,} resamples; statistics.py). Normalised reward: 0 for the uniformly random policy,"
            f" 1 for the scripted reference (each the mean of {REFERENCE_EPISODES:,} episodes).\n\n"
        )
        text += "| Condition | random | scripted |\n|---|---:|---:|\n"
        text += "".join(f"| {thesis.CONDITION_LABELS[c]} | {r['random']:.2f} | {r['scripted']:.2f} |\n" for c, r in refs.items())

        # Per condition: IQM of the reward and of the targets reached, with intervals.
        panels: dict[str, dict] = {}
        text += "\n## IQM per condition\n\n| Condition | Algorithm | reward IQM [95% CI] | # reached targets IQM [95% CI] |"
        text += " thesis reward |\n"
        text += "|---|---|---:|---:|---:|\n"
        for c, row in records.items():
            panel = {}
            for a, record in row.items():
                reward, targets = (
                    statistics.bootstrap_interval(statistics.iqm, seed_scores(record, m)[:, None], **boot) for m in thesis.METRICS
                )
                panel[thesis.ALGORITHM_LABELS[a]] = statistics.normalise(
                    np.asarray(reward), refs[c]["random"], refs[c]["scripted"]
                )
                text += (
                    f"| {thesis.CONDITION_LABELS[c]} | {thesis.ALGORITHM_LABELS[a]} | {format_interval(reward)}"
                    f" | {format_interval(targets)} | {tables.format_cell(thesis.TABLE_5_4[c][a]['return'])} |\n"
                )
            panels[thesis.CONDITION_LABELS[c]] = panel

        # Over the conditions: the algorithms trained on every one shown.
        complete = [a for a in ALGORITHMS if all(a in row for row in records.values())]
        normalised = {
            a: np.stack(
                [
                    statistics.normalise(seed_scores(records[c][a], "return"), refs[c]["random"], refs[c]["scripted"])
                    for c in records
                ],
                axis=1,
            )
            for a in complete
        }
        if normalised:
            text += f"\n## Over the {len(records)} conditions (normalised reward)\n\n"
            text += "| Algorithm | IQM | mean | median of the conditions' means | optimality gap |\n|---|---:|---:|---:|---:|\n"
            aggregate = {}
            for a, scores in normalised.items():
                estimates = [
                    statistics.bootstrap_interval(f, scores, **boot)
                    for f in (statistics.iqm, np.mean, statistics.median_of_means, statistics.optimality_gap)
                ]
                aggregate[thesis.ALGORITHM_LABELS[a]] = estimates[0]
                text += f"| {thesis.ALGORITHM_LABELS[a]} | " + " | ".join(format_interval(e) for e in estimates) + " |\n"
            panels["All conditions"] = aggregate
        analysis.interval_figure(
            self.out / "statistics_iqm.png",
            panels,
            f"IQM of the normalised reward, 95% CIs ({self.budget.name})",
            "normalised reward",
        )
        text += "\n`statistics_iqm.png`: the normalised reward's IQM with its interval, per condition and over them.\n"
        if len(normalised) >= 2:
            names = [thesis.ALGORITHM_LABELS[a] for a in normalised]
            every = np.concatenate([s.ravel() for s in normalised.values()])
            thresholds = np.linspace(min(0.0, every.min()), max(1.0, every.max()), PROFILE_POINTS)
            profiles = {thesis.ALGORITHM_LABELS[a]: statistics.profile_band(s, thresholds, **boot) for a, s in normalised.items()}
            overall = statistics.pairwise(normalised, **boot)
            matrix = np.array([[overall[a, b][0] if a != b else np.nan for b in normalised] for a in normalised])
            analysis.profile_and_improvement_figure(
                self.out / "statistics_profiles.png", thresholds, profiles, matrix, names, f"Chapter 5 ({self.budget.name})"
            )
            text += (
                "`statistics_profiles.png`: performance profiles over all runs of all conditions, with 95% bands, and the"
                " probability of improvement P(row > column) averaged over the conditions.\n"
            )
        text += self.thesis_claims(records, seed_scores, boot)
        self.write("statistics.md", text)

    def thesis_claims(self, records: dict, seed_scores, boot: dict) -> str:
        """Which of the thesis's rankings our runs support, by the probability of improvement."""
        text = (
            "\n## The thesis's rankings against the probability of improvement\n\n"
            "Per condition, P(X > Y) over seeds with its bootstrap interval for every pair of our algorithms: X is"
            " *better* than Y when the interval lies above 0.5, *worse* when below, *unresolved* otherwise. 'Tied with"
            " ours' lists the algorithms our best (by reward IQM) is not better than. 'Thesis's best of these': the best"
            " by table 5.4's mean reward among the algorithms run here. 'Thesis pairs' counts the pairs the"
            " thesis's table 5.4 orders by mean reward: how many our runs make better (the thesis's order), worse"
            " (reversed) or leave unresolved. 'DDPG worse than': the algorithms over which DDPG's P is below 0.5 with"
            " its interval (the thesis: DDPG fails only on Extreme conditions).\n\n"
            "| Condition | our best | tied with ours | thesis's best of these | section 5.5's best |"
            " thesis pairs: better / worse / unresolved | DDPG worse than |\n"
            "|---|---|---|---|---|---:|---|\n"
        )
        label = thesis.ALGORITHM_LABELS
        for c, row in records.items():
            if len(row) < 2:
                continue
            scores = {a: seed_scores(r, "return")[:, None] for a, r in row.items()}
            pairs = statistics.pairwise(scores, **boot)
            ours = max(row, key=lambda a: statistics.iqm(scores[a]))
            tied = [label[a] for a in row if a != ours and statistics.verdict(pairs[ours, a]) != "better"]
            their_mean = {a: thesis.TABLE_5_4[c][a]["return"][0] for a in row}
            ordered = [(a, b) for a in row for b in row if their_mean[a] > their_mean[b]]
            counts = [sum(statistics.verdict(pairs[p]) == v for p in ordered) for v in ("better", "worse", "unresolved")]
            ddpg = [label[b] for b in row if "ddpg" in row and b != "ddpg" and statistics.verdict(pairs["ddpg", b]) == "worse"]
            their_best = max(their_mean, key=their_mean.get)
            named = ", ".join(label[a] for a in thesis.BEST_NAMED[c])
            text += (
                f"| {thesis.CONDITION_LABELS[c]} | {label[ours]} | {', '.join(tied) or '—'} | {label[their_best]} | {named}"
                f" | {' / '.join(map(str, counts))} of {len(ordered)} | {', '.join(ddpg) or '—'} |\n"
            )
        return text


def format_interval(interval) -> str:
    estimate, low, high = interval
    return f"{estimate:.2f} [{low:.2f}, {high:.2f}]"


COMMANDS = {"table-5-4": Experiment.table_5_4, "figure-5-2": Experiment.figure_5_2, "statistics": Experiment.statistics}
Command = Literal["table-5-4", "figure-5-2", "statistics", "all"]


def main(
    command: tyro.conf.Positional[Command],
    budget: Literal["smoke", "reduced", "thesis"] = "smoke",
    conditions: tuple[str, ...] = CONDITIONS,
    algos: tuple[str, ...] = ALGORITHMS,
    results_dir: Path = ROOT,
    only_trained: bool = False,
    seeds: tuple[int, ...] = (),
) -> None:
    """Runs one chapter 5 command (or all) at a budget, training the cells of the chosen
    conditions and algorithms; every command shows those and every cell trained before.
    With --only-trained, from the cells already trained. --seeds trains a cell too long for
    one sitting in parts: only these of each chosen cell's seeds (consecutive seeds of the
    budget's); its record is assembled, and shown, once the parts cover every seed."""
    cells.refuse_unknown({"conditions": (conditions, CONDITIONS), "algos": (algos, ALGORITHMS)})
    part = cells.seeds_option(seeds, budgets.get(budget).seed_numbers())
    experiment = Experiment(budgets.get(budget), results_dir, conditions, algos, only_trained, part)
    cells.run_commands(COMMANDS, command, experiment)


if __name__ == "__main__":
    tyro.cli(main)
