"""The chapter 3 experiment commands at the smoke budget: every output is written, our
numbers stand next to the thesis's, and a finished cell is not trained again."""

import json

import jax
import pytest

from experiments import cells
from experiments.chapter3 import __main__ as chapter3
from experiments.chapter3 import budgets, communication
from tests import fake_cells


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("chapter3")
    for command in ("table-3-1", "table-3-5", "figures", "seeds", "memory"):
        chapter3.main(command, "smoke", envs=("swapping_cn",), algos=("md_maddpg",), results_dir=root)
    return root / "smoke"


@pytest.mark.slow  # trains every chapter 3 cell at the smoke budget
def test_the_tables_and_figures_are_written(results):
    names = {p.name for p in results.iterdir()}
    expected = {"table_3_1.md", "table_3_5.md", "figures.md", "seeds.md", "memory.md", "figure_3_7.png"}
    expected |= {"figure_3_3_swapping_cn.png", "figure_3_4_swapping_cn.png", "figure_3_5_swapping_cn.png"}
    assert expected <= names, expected - names
    table = (results / "table_3_1.md").read_text()
    assert "Budget `smoke`" in table and "Swapping CN" in table and "(129.63 ± 47.26)" in table  # the thesis's MD-MADDPG reward
    record = json.loads((results / "cells" / "swapping_cn-2-md_maddpg.json").read_text())
    ours = record["metrics"]["return"]
    assert f"{ours['mean']:.2f} ± {ours['std']:.2f} (129.63 ± 47.26)" in table
    best = record["best"]["metrics"]["return"]
    final_and_best = table.split("## Final and best models")[1]
    assert (
        f"| Swapping CN | MD-MADDPG | {ours['mean']:.2f} ± {ours['std']:.2f} | {best['mean']:.2f} ± {best['std']:.2f} |"
        in final_and_best
    )
    assert record["episodes_per_seed"] == budgets.get("smoke").test_episodes_per_seed
    figures = (results / "figures.md").read_text()
    assert "Variance explained" in figures and "| Swapping CN | 2 | " in figures  # the traced episode's rule, its count
    assert "MANOVA p" in (results / "seeds.md").read_text()


def test_the_last_phase_of_each_figure_environment():
    made = [budgets.get("smoke").config(env, "maddpg").make_env() for env in chapter3.FIGURE_ENVS]
    assert [communication.last_phase(env) for env in made] == [2, 2, 2, None]  # Sequential, Swapping, Sync CN, Waterworld


@pytest.mark.slow  # trains every chapter 3 cell at the smoke budget
def test_a_finished_cell_is_not_trained_again(results, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("trained again")

    monkeypatch.setattr(cells, "make_trainer", refuse)
    config = budgets.get("smoke").config("swapping_cn", "md_maddpg")
    record = cells.run_cell(results, "swapping_cn-2-md_maddpg", config)
    assert record["name"] == "swapping_cn-2-md_maddpg"


def test_seeds_train_a_part_of_each_chosen_cell(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained=set())
    monkeypatch.setattr(chapter3.Experiment, "references", lambda self, rows, header: "")  # no scripted episodes
    chapter3.main("table-3-1", "long", envs=("waterworld",), algos=("maddpg",), results_dir=tmp_path, seeds=(0, 1))
    assert calls == ["waterworld-2-maddpg seeds 0,1", "waterworld-2-maddpg seeds 0,1"]  # looked for twice
    assert "| Waterworld | Reward | — (" in (tmp_path / "long" / "table_3_1.md").read_text()  # not whole yet
    with pytest.raises(SystemExit, match="swapping_cn-2-md_maddpg-memory_8 is trained in parts \(--seeds\)"):
        chapter3.main("memory", "long", results_dir=tmp_path, seeds=(2,))
    with pytest.raises(SystemExit, match="--seeds: seeds 1, 0: a part of a cell trains consecutive seeds of its budget's 0, 1, 2"):
        chapter3.main("table-3-1", "long", results_dir=tmp_path, seeds=(1, 0))


def test_unknown_choices_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="unknown envs \\['nowhere'\\]"):
        chapter3.main("table-3-1", "smoke", envs=("nowhere",), results_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown budget"):
        budgets.get("huge")


@pytest.mark.slow  # trains every chapter 3 cell at the smoke budget
def test_the_scaling_table_has_a_row_and_a_reference_per_agent_count(tmp_path):
    chapter3.main("table-3-2", "smoke", algos=("maddpg",), agents=(3,), results_dir=tmp_path)
    table = (tmp_path / "smoke" / "table_3_2.md").read_text()
    record = json.loads((tmp_path / "smoke" / "cells" / "cn-3-maddpg.json").read_text())
    ours = record["metrics"]["return"]
    assert f"| 3 | Reward | {ours['mean']:.2f} ± {ours['std']:.2f} (-4.02 ± 0.32) |" in table  # the thesis's MADDPG, 3 agents
    references = table.split("| # agents | scripted policy | random policy |")[1].splitlines()
    assert references[2].startswith("| 3 | ") and len(references) == 3  # one row, for the one agent count run


def test_a_run_on_a_subset_trains_it_and_keeps_the_cells_trained_before(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"waterworld-2-maddpg", "cn-4-maac"})
    monkeypatch.setattr(chapter3.Experiment, "references", lambda self, rows, header: "")  # no scripted episodes
    chapter3.main("table-3-1", "smoke", envs=("cn",), algos=("commnet",), results_dir=tmp_path)
    chapter3.main("table-3-2", "smoke", algos=("commnet",), agents=(3,), results_dir=tmp_path)
    assert calls == ["cn-2-commnet", "cn-3-commnet"]  # the chosen cells, and no other
    table = (tmp_path / "smoke" / "table_3_1.md").read_text()
    assert "| Waterworld | Reward | 7.25 ± 0.00 (" in table and "| PO CN | Reward | — (" in table  # MADDPG's column first
    assert "| Waterworld | MADDPG | 7.25 ± 0.00 | 7.25 ± 0.00 | 7.25 |" in table  # final and best models
    assert "| CN | CommNet | 7.25 ± 0.00 | 7.25 ± 0.00 | 7.25 |" in table
    rows = {line.split(" | ")[0]: line for line in (tmp_path / "smoke" / "table_3_2.md").read_text().splitlines()}
    assert "7.25" in rows["| 3"] and "7.25" in rows["| 4"] and "7.25" not in rows["| 5"]  # CommNet at 3, MAAC at 4


def test_the_long_budget_is_the_thesis_s_episodes_with_the_reduced_networks():
    long, reduced, thesis_budget = (budgets.get(name) for name in ("long", "reduced", "thesis"))
    for env, episodes, length in (("sequential_cn", 60_000, 100), ("waterworld", 20_000, 1_000)):
        config = long.config(env, "md_maddpg")
        assert config.total_steps == pytest.approx(episodes * length, rel=0.002) and config.seeds == 3 == thesis_budget.seeds
        small = reduced.config(env, "md_maddpg")
        sizes = ("actor_hidden", "critic_hidden", "md_maddpg", "batch_size", "buffer_size")
        assert all(getattr(config, name) == getattr(small, name) for name in sizes)
    # 1,000 test episodes shared between 3 seeds in whole episodes: the heading says 999.
    assert long.config("cn", "maddpg").final_eval_episodes == long.test_episodes_per_seed == 333
    assert "evaluation over 999 episodes in all (333 per seed" in chapter3.Experiment(long, envs=("cn",)).heading("T")


def test_the_final_and_best_table_says_which_records_predate_the_best_model():
    experiment = chapter3.Experiment(budgets.get("reduced"), envs=("cn",), algos=("maddpg",))
    text = experiment.final_and_best(experiment.table_3_1_cells())  # the committed records: nothing trained
    record = json.loads((chapter3.ROOT / "reduced" / "cells" / "cn-2-maddpg.json").read_text())
    final = record["metrics"]["return"]
    assert f"| CN | MADDPG | {final['mean']:.2f} ± {final['std']:.2f} | — (trained before it was kept) | — |" in text


def test_the_committed_records_still_read_without_the_best_model():
    """Chapter 3's reduced records were written before the best model was kept: their final
    model's results and actors read as before, and asking for the best says why it is not there."""
    out = chapter3.ROOT / "reduced"
    record = json.loads((out / "cells" / "cn-2-maddpg.json").read_text())
    assert "best" not in record and set(chapter3.ours(record, "cn")) == {"return", "distance", "collisions"}
    config, actors = cells.load_actors(out, record)
    assert config.seed_stride == 1 and jax.tree.leaves(actors)[0].shape[0] == config.seeds
    with pytest.raises(ValueError, match="no best model"):
        cells.cell_summary(record, "best")
    with pytest.raises(ValueError, match="no best model's actors"):
        cells.load_actors(out, record, "best")


def test_a_results_heading_names_the_machines_that_trained_its_cells(tmp_path):
    """A table rewritten from cells trained elsewhere names their machines, not the writer's;
    records from before the field say so."""
    (tmp_path / "cells").mkdir()
    assert cells.machines(tmp_path).startswith("Machine: not in the cells' records (this file written on ")
    for name, machine in (("a", "CPU A"), ("b", "CPU B"), ("c", "CPU A"), ("d", None)):
        record = {"name": name} | ({"machine": machine} if machine else {})
        (tmp_path / "cells" / f"{name}.json").write_text(json.dumps(record))
    (tmp_path / "cells" / "index.json").write_text(json.dumps(["a", "b", "c", "d"]))
    assert cells.machines(tmp_path) == "Machines: CPU A; CPU B (1 older records name none)"


def test_the_analyses_read_the_chosen_cells_and_those_trained_before(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"sync_cn-2-md_maddpg", "swapping_cn-2-md_maddpg-seeds"})
    experiment = chapter3.Experiment(budgets.get("smoke"), tmp_path, envs=("sequential_cn",))
    assert list(experiment.analysed_cells(chapter3.FIGURE_ENVS)) == ["sequential_cn", "sync_cn"]  # figures' order
    assert calls == ["sequential_cn-2-md_maddpg"]  # the chosen cell trains, waterworld's and swapping's do not

    def seed_study_cell(env, train):
        return cells.run_cell(tmp_path, f"{env}-2-md_maddpg-seeds", None, train=train)

    assert list(experiment.analysed_cells(chapter3.SEED_STUDY_FIGURES, seed_study_cell)) == ["swapping_cn", "sequential_cn"]
