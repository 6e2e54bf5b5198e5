"""The chapter 4 experiment commands at the smoke budget: every output is written, our
numbers stand next to the thesis's, a finished cell is not trained again, bad choices are
refused with what is allowed, and the thesis's numbers are transcribed as printed.

CDC's variants (figure 4.10, table 4.5) would train a cell each, so the default suite runs
those commands with CDC itself only and checks the variants' settings apart.
"""

import json

import numpy as np
import pytest

from experiments import cells
from experiments.chapter4 import __main__ as chapter4
from experiments.chapter4 import analysis, budgets
from experiments.chapter4 import thesis_numbers as thesis
from marljax import algorithms
from marljax.config import derive
from marljax.sweep import config_seeds
from tests import fake_cells
from tests.thesis_text import parse_cell, printed_rows, thesis_lines

PNG = b"\x89PNG\r\n\x1a\n"
SETTING = ("formation_control", 4)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every command on Formation Control N = 4 with DDPG and CDC: two cells in all, which table
    4.3 (tested with 3 and 4 agents) and table 4.4 use in place of Pack Control and N = 10."""
    root = tmp_path_factory.mktemp("chapter4")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(chapter4, "ABLATIONS", {"": chapter4.ABLATIONS[""]})
        patch.setattr(chapter4, "THRESHOLDS", {thesis.DEFAULT_THRESHOLD: {}})
        patch.setattr(chapter4, "DEGREE_SETTINGS", (SETTING,))
        patch.setattr(thesis, "TABLE_4_3_TRAINED", SETTING)
        for command in chapter4.COMMANDS:
            chapter4.main(
                command, "smoke", envs=(SETTING[0],), algos=("ddpg", "cdc"), agents=(4,), test_agents=(3, 4), results_dir=root
            )
    return root / "smoke"


def best(record, metric):
    cell = record["best"]["metrics"][metric]
    return f"{cell['mean']:.2f} ± {cell['std']:.2f}"


@pytest.mark.slow  # the smoke cells of every command (about 2 minutes): make test-slow
def test_every_command_writes_its_results(results):
    names = {p.name for p in results.iterdir()}
    expected = {"table_4_1.md", "figures_4_4_4_5.md", "table_4_3.md", "table_4_4.md", "figures_4_6_4_7.md"}
    expected |= {"figures_4_8_4_9.md", "figure_4_10.md", "table_4_5.md", "heat_kernel_weights.md"}
    expected |= {"figure_4_5.png", "figure_4_7.png", "figure_4_9.png", "figure_4_10.png"}
    assert expected <= names, expected - names
    assert all((results / name).read_bytes().startswith(PNG) for name in expected if name.endswith(".png"))
    assert json.loads((results / "cells" / "index.json").read_text()) == ["formation_control-4-cdc", "formation_control-4-ddpg"]


@pytest.mark.slow  # the smoke cells of every command (about 2 minutes): make test-slow
def test_table_4_1_reports_the_best_model_beside_the_thesis(results):
    record = json.loads((results / "cells" / "formation_control-4-ddpg.json").read_text())
    assert record["seeds"] == [1, 2001] and record["episodes_per_seed"] == budgets.get("smoke").test_episodes
    assert len(record["best"]["train_return"]) == 2 and (results / "cells" / "formation_control-4-ddpg.best.msgpack").exists()
    table = (results / "table_4_1.md").read_text()
    assert "Budget `smoke`" in table and "## Formation Control" in table
    assert "| DDPG | — (-33.45 ± 10.58) |" in table.split("## Line Control")[1]  # every setting, untrained ones "—"
    assert f"| DDPG | {best(record, 'return')} (-39.43 ± 12.37) | {best(record, 'time_to_solve')} (50.00 ± 0.00) |" in table
    assert "| MADDPG | — (-19.86 ± 6.04) |" in table  # built, not asked for
    assert "| IS | — (-18.72 ± 3.43) |" in table
    final = record["metrics"]["return"]
    assert f"| Formation Control N = 4 | DDPG | {best(record, 'return')} | {final['mean']:.2f} ± {final['std']:.2f} |" in table
    ranking = table.split("## Rankings by reward")[1].split("## Best and final models")[0]
    assert ranking.count("### ") == 1 and "| DDPG |" in ranking and "| CDC |" in ranking  # the trained setting's two


@pytest.mark.slow  # the smoke cells of every command (about 2 minutes): make test-slow
def test_table_4_3_runs_the_trained_actors_with_other_teams(results):
    table = (results / "table_4_3.md").read_text()
    ddpg = json.loads((results / "cells" / "formation_control-4-ddpg.json").read_text())
    cdc = json.loads((results / "cells" / "formation_control-4-cdc.json").read_text())
    # With the trained team the evaluation is the cell's own (the same keys, the same episodes).
    assert f"| 4 | {best(ddpg, 'distance')} (3.52 ± 1.67) | {best(cdc, 'distance')} (1.09 ± 0.10) |" in table
    assert "| 3 | " in table and "| 5 | " not in table


@pytest.mark.slow  # the smoke cells of every command (about 2 minutes): make test-slow
def test_the_communication_analyses_read_cdc_s_heat_kernel(results):
    degrees = (results / "table_4_4.md").read_text()
    assert "| Formation Control N = 4 | " in degrees and "exceeds 1/N" in degrees
    graphs = (results / "figures_4_6_4_7.md").read_text()
    assert "Formation Control N = 4: t = 0, " in graphs
    averaged = (results / "figures_4_8_4_9.md").read_text()
    assert "| Formation Control N = 4 | " in averaged
    assert "CDC (heat kernel, LSTM critic)" in (results / "figure_4_10.md").read_text()
    assert "| CDC s = 0.05 | " in (results / "table_4_5.md").read_text()
    weights = (results / "heat_kernel_weights.md").read_text()
    assert "| Formation Control N = 4, seed 1 | " in weights and "| N(0, 4), p_k = 1 k | " in weights


@pytest.mark.slow  # the smoke cells of every command (about 2 minutes): make test-slow
def test_a_finished_cell_is_not_trained_again(results, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("trained again")

    monkeypatch.setattr(cells, "make_trainer", refuse)
    (results / "table_4_1.md").unlink()
    chapter4.main("table-4-1", "smoke", envs=(SETTING[0],), algos=("ddpg", "cdc"), agents=(4,), results_dir=results.parent)
    assert (results / "table_4_1.md").exists()
    other = budgets.get("smoke").config(*SETTING, "ddpg", batch_size=32)  # a record of another config is not reused
    with pytest.raises(ValueError, match="was trained with another config \\(differs in: batch_size\\); delete"):
        cells.run_cell(results, "formation_control-4-ddpg", other, same_config=True)


def test_only_trained_tabulates_the_cells_there_and_trains_none(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("trained")

    monkeypatch.setattr(cells, "make_trainer", refuse)
    chapter4.main("table-4-1", "smoke", envs=(SETTING[0],), agents=(4,), results_dir=tmp_path, only_trained=True)
    table = (tmp_path / "smoke" / "table_4_1.md").read_text()
    assert "| MADDPG | — (-19.86 ± 6.04) |" in table  # no cell: ours "—", the thesis's beside it
    chapter4.main("table-4-5", "smoke", envs=(SETTING[0],), agents=(4,), results_dir=tmp_path, only_trained=True)
    assert "| CDC s = 0.01 | — (-4.48 ± 1.62) |" in (tmp_path / "smoke" / "table_4_5.md").read_text()
    with pytest.raises(SystemExit, match="formation_control-4-cdc is not trained in .*the other commands need theirs"):
        chapter4.main("figures-4-6-4-7", "smoke", envs=(SETTING[0],), agents=(4,), results_dir=tmp_path, only_trained=True)


def test_figure_4_10_with_only_trained_shows_the_variants_trained(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"formation_control-4-cdc", "formation_control-4-cdc-softmax"})
    (tmp_path / "smoke").mkdir()  # where the cells would be
    chapter4.main("figure-4-10", "smoke", results_dir=tmp_path, only_trained=True)
    text = (tmp_path / "smoke" / "figure_4_10.md").read_text()
    assert calls == [] and (tmp_path / "smoke" / "figure_4_10.png").read_bytes().startswith(PNG)
    assert "| CDC, softmax attention | 7.25 ± 0.00 |" in text and "| MADDPG + LSTM critic | — |" in text


def test_a_run_on_a_subset_trains_it_and_keeps_the_cells_trained_before(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"pack_control-4-tarmac"})
    chapter4.main("table-4-1", "smoke", envs=(SETTING[0],), agents=(4,), algos=("ddpg",), results_dir=tmp_path)
    assert calls == ["formation_control-4-ddpg"]  # the chosen cell, and no other
    table = (tmp_path / "smoke" / "table_4_1.md").read_text()
    pack = table.split("## Dynamic Pack Control")[1].split("##")[0]
    assert "| TarMAC | 7.25 ± 0.00 (" in pack and "| DDPG | — (" in pack
    assert "| Dynamic Pack Control N = 4 | TarMAC | 7.25 ± 0.00 | 7.25 ± 0.00 | 7.25 |" in table


def test_seeds_train_a_part_of_each_chosen_cell(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained=set())
    chapter4.main("table-4-1", "smoke", envs=(SETTING[0],), agents=(4,), algos=("cdc",), results_dir=tmp_path, seeds=(2001,))
    assert calls == ["formation_control-4-cdc seeds 2001", "formation_control-4-cdc seeds 2001"]  # looked for twice
    assert "| CDC | — (" in (tmp_path / "smoke" / "table_4_1.md").read_text()  # not whole yet
    with pytest.raises(SystemExit, match="pack_control-4-\\w+ is trained in parts \\(--seeds\\): its record is assembled"):
        chapter4.main("table-4-3", "smoke", results_dir=tmp_path, seeds=(2001,))
    with pytest.raises(SystemExit, match="--seeds: seeds 2001, 1: a part of a cell trains consecutive seeds of its budget's 1"):
        chapter4.main("table-4-1", "smoke", results_dir=tmp_path, seeds=(2001, 1))


def test_table_4_5_trains_the_thresholds_chosen_and_shows_every_one_trained(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"formation_control-4-cdc", "formation_control-4-cdc-s_0.01"})
    chapter4.main("table-4-5", "smoke", thresholds=(0.1,), results_dir=tmp_path)
    assert calls == ["formation_control-4-cdc-s_0.1"]  # two processes can train two thresholds side by side
    table = (tmp_path / "smoke" / "table_4_5.md").read_text()
    assert "| CDC s = 0.01 | 7.25 ± 0.00 (" in table and "| CDC s = 0.05 | 7.25 ± 0.00 (" in table
    assert "| CDC s = 0.1 | 7.25 ± 0.00 (" in table and "| CDC s = 0.075 | — (" in table
    with pytest.raises(SystemExit, match="unknown thresholds \\[0.2\\]; allowed: 0.01, 0.025, 0.05, 0.075, 0.1"):
        chapter4.main("table-4-5", "smoke", thresholds=(0.2,), results_dir=tmp_path)


def test_cdc_s_commands_without_cdc_are_skipped(tmp_path, capsys):
    for command in ("table-4-4", "figures-4-6-4-7", "figures-4-8-4-9", "figure-4-10", "table-4-5"):
        chapter4.main(command, "smoke", algos=("ddpg",), results_dir=tmp_path)
        assert f"{command}: cdc is not among --algos; skipped" in capsys.readouterr().out
    assert json.loads((tmp_path / "smoke" / "cells" / "index.json").read_text()) == []  # nothing trained


def test_unknown_choices_are_refused_with_what_is_allowed(tmp_path):
    allowed = "navigation_control, formation_control, line_control, pack_control"
    with pytest.raises(SystemExit, match=f"unknown envs \\['nowhere'\\]; allowed: {allowed}"):
        chapter4.main("table-4-1", "smoke", envs=("nowhere",), results_dir=tmp_path)
    allowed = ", ".join(chapter4.ALGORITHMS)  # table 4.1's nine, in its order
    assert allowed == "ddpg, maddpg, commnet, maac, st_marl, when2com, tarmac, intention_sharing, cdc"
    with pytest.raises(SystemExit, match=f"unknown algos \\['qmix'\\]; allowed: {allowed}"):
        chapter4.main("table-4-1", "smoke", algos=("qmix",), results_dir=tmp_path)
    with pytest.raises(SystemExit, match="unknown agents \\[5\\]; allowed: 3, 4, 8, 10"):  # table 4.1's team sizes
        chapter4.main("table-4-1", "smoke", agents=(5,), results_dir=tmp_path)
    with pytest.raises(SystemExit, match="unknown test_agents \\[12\\]; allowed: 3, 4, 5, 6, 7, 8"):
        chapter4.main("table-4-3", "smoke", test_agents=(12,), results_dir=tmp_path)
    with pytest.raises(SystemExit, match="--envs chose nothing; allowed: navigation_control, "):
        chapter4.main("table-4-1", "smoke", envs=(), results_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown budget 'huge'"):
        budgets.get("huge")
    with pytest.raises(ValueError, match="formation_control has no preset with 5 agents; table 4.1 runs 4 \\(basic\\), 10"):
        budgets.get("reduced").config("formation_control", 5, "maddpg")


def test_the_budgets_follow_section_4_3_2(tmp_path):
    b = budgets.get("thesis")
    heading = chapter4.Experiment(b, tmp_path).heading("Table")
    assert "Budget `thesis`: the thesis's training episodes (section 4.3.2), an evaluation every 1,000 episodes" in heading
    formation, navigation, scalable = (b.config(*s, "maddpg") for s in (SETTING, ("navigation_control", 3), ("pack_control", 8)))
    assert (formation.total_steps, formation.learning_starts, formation.eval_every) == (50_000 * 50, 50_000, 50_000)
    assert derive(formation).n_periods == 49 and navigation.total_steps == 100_000 * 25 and scalable.total_steps == 30_000 * 50
    assert (formation.batch_size, formation.buffer_size, formation.final_eval_episodes) == (1024, 10**6, 100)
    assert formation.actor_hidden == formation.critic_hidden == (64, 64)
    assert config_seeds(formation) == list(thesis.SEEDS) == b.seed_numbers()
    reduced = budgets.get("reduced").config(*SETTING, "maddpg")
    assert reduced.total_steps * 10 == formation.total_steps and reduced.buffer_size == reduced.total_steps
    for budget in budgets.BUDGETS.values():  # every cell's schedule is valid
        for setting in thesis.SETTINGS:
            derive(budget.config(*setting, "maddpg"))


def test_cdc_s_variants_are_valid_settings():
    config = budgets.get("smoke").config(*SETTING, "cdc")
    for _, changes in [*chapter4.ABLATIONS.values(), *((None, c) for c in chapter4.THRESHOLDS.values())]:
        derive(config.replace(**changes))
    assert config.cdc.heat_threshold == thesis.DEFAULT_THRESHOLD


def test_the_ranking_tells_apart_only_what_the_seeds_do():
    seed_means = {"A": [-1.0, -2.0], "B": [-2.5, -1.5], "C": [-3.0, -2.2]}  # A tied with B, above C; B tied with C
    table = analysis.ranking_table(seed_means, {"A": -9.0, "C": -1.0, "D": -5.0})
    rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in table.splitlines()[2:]]
    assert [row[1] for row in rows] == ["A", "B", "C"]  # by mean: -1.5, -2.0, -2.6
    assert rows[0][2:] == ["-1.50", "-2.00, -1.00", "C", "—", "3 of 3"]
    assert rows[1][4:] == ["—", "—", "—"]  # tied with both; not among the thesis's
    assert rows[2][4:] == ["—", "A", "1 of 3"]


def test_ddpg_roles_keep_the_leaders_and_cycle_the_members():
    assert chapter4.ddpg_roles(4, 8, 2).tolist() == [0, 1, 2, 3, 2, 3, 2, 3]
    assert chapter4.ddpg_roles(4, 3, 2).tolist() == [0, 1, 2]
    assert chapter4.ddpg_roles(4, 6, 0).tolist() == [0, 1, 2, 3, 0, 1]


def test_degrees_count_the_weights_above_uniform_at_the_first_and_last_step():
    heat = np.full((2, 3, 3, 3), 1 / 3)  # [E, T, N, N]: uniform, no connection
    heat[0, 0] = [[0.1, 0.8, 0.1], [0.5, 0.0, 0.5], [0.2, 0.2, 0.6]]
    heat[1, 1] = [[0.9, 0.05, 0.05], [0.4, 0.2, 0.4], [0.6, 0.4, 0.0]]
    degree = analysis.degrees(heat, 1 / 3)
    running = np.array([[True, True, True], [True, True, False]])  # the second episode ends after step 1
    first, last = analysis.first_and_last(degree, running)
    assert first.tolist() == [[1, 2, 0], [0, 0, 0]] and last.tolist() == [[0, 0, 0], [0, 2, 2]]


def test_weight_statistics_of_a_hand_built_graph():
    heat = np.array([[[0.9, 0.2, 0.1], [0.2, 0.9, 0.1], [0.1, 0.1, 0.9]]])  # [G, N, N]
    edges = np.array([[[1.0, 0.6, 0.2], [0.6, 1.0, 0.4], [0.2, 0.4, 1.0]]])
    stats = analysis.weight_statistics(heat, edges)
    assert stats["self"] == pytest.approx(0.9)
    assert stats["others_share"] == pytest.approx((0.3 / 1.2 + 0.3 / 1.2 + 0.2 / 1.1) / 3)
    assert stats["weight_variation"] == pytest.approx((1 / 3 + 1 / 3 + 0) / 3)  # rows' (0.2, 0.1), (0.2, 0.1), (0.1, 0.1)
    assert stats["edge_variation"] == pytest.approx((0.5 + 0.2 + 1 / 3) / 3)  # (0.6, 0.2), (0.6, 0.4), (0.2, 0.4)
    assert stats["edge_p50"] == pytest.approx(0.4) and stats["weight_p50"] == pytest.approx(0.1)


def test_the_thesis_numbers_have_their_shapes_and_repeat_where_the_runs_are_the_same():
    assert list(thesis.TABLE_4_1) == list(thesis.SETTINGS) and len(thesis.SETTINGS) == 8
    for (env, _), rows in thesis.TABLE_4_1.items():
        assert list(rows) == list(thesis.THESIS_ALGORITHMS)
        assert all(tuple(cell) == thesis.ENV_METRICS[env] for cell in rows.values())
    assert all(a in algorithms.ALGORITHMS for a in chapter4.ALGORITHMS) and list(thesis.TABLE_4_3) == [3, 4, 5, 6, 7, 8]
    for algo in ("ddpg", "cdc"):
        assert thesis.TABLE_4_3[4][algo] == thesis.TABLE_4_1["pack_control", 4][algo]["distance"]
    default, cdc = thesis.TABLE_4_5[thesis.DEFAULT_THRESHOLD], thesis.TABLE_4_1[thesis.THRESHOLD_SETTING]["cdc"]
    assert {m: default[m] for m in ("return", "time_to_solve")} == {m: cdc[m] for m in ("return", "time_to_solve")}
    assert default["success"] == (0.99, 0.1) and cdc["success"] == (0.99, 0.12)  # printed so: one std differs
    assert all(set(row) == {"first", "last"} for row in thesis.TABLE_4_4.values()) and len(thesis.TABLE_4_4) == 4


def test_transcription_matches_the_thesis_text():
    lines = thesis_lines()
    by_label = {label: algo for algo, label in thesis.ALGORITHM_LABELS.items()}
    rows = [fields for fields in printed_rows(lines, "Table 4.1:") if fields[0] in by_label]
    settings = iter(zip(thesis.SETTINGS[::2], thesis.SETTINGS[1::2]))
    checked = 0
    for start in range(0, len(rows), len(by_label)):  # nine rows per environment, in the thesis's order
        basic, scalable = next(settings)
        for fields in rows[start : start + len(by_label)]:
            stored = thesis.TABLE_4_1[basic][by_label[fields[0]]], thesis.TABLE_4_1[scalable][by_label[fields[0]]]
            assert [parse_cell(c) for c in fields[1:]] == [*stored[0].values(), *stored[1].values()], fields[0]
            checked += 6
    for fields in printed_rows(lines, "Table 4.3:"):
        assert [parse_cell(c) for c in fields[1:]] == [thesis.TABLE_4_3[int(fields[0])][a] for a in ("ddpg", "cdc")]
        checked += 2
    environments = {f"{thesis.ENV_LABELS[env]} $N = {n}$": (env, n) for env, n in thesis.SETTINGS}
    for fields in printed_rows(lines, "Table 4.4:")[1:]:  # below the second header row
        assert [parse_cell(c) for c in fields[1:]] == list(thesis.TABLE_4_4[environments[fields[0]]].values())
        checked += 2
    for fields in printed_rows(lines, "Table 4.5:")[1:]:
        s = float(fields[0].split("=")[1].strip(" $"))
        assert [parse_cell(c) for c in fields[1:]] == list(thesis.TABLE_4_5[s].values())
        checked += 3
    assert checked == 9 * 6 * 4 + 6 * 2 + 4 * 2 + 5 * 3


@pytest.mark.slow  # four more smoke cells: Pack Control's leaders, its scalable team, table 4.3's six teams
def test_pack_control_s_tables_and_figures(tmp_path):
    for command in ("table-4-1", "table-4-3", "table-4-4", "figures-4-6-4-7", "figures-4-8-4-9"):
        chapter4.main(command, "smoke", envs=("pack_control",), algos=("ddpg", "cdc"), results_dir=tmp_path)
    out = tmp_path / "smoke"
    table = (out / "table_4_3.md").read_text()
    assert all(f"| {n} | " in table for n in range(3, 9)) and "(6.49 ± 2.17)" in table
    assert "| Dynamic Pack Control N = 8 | " in (out / "table_4_4.md").read_text()
    assert "Dynamic Pack Control N = 4: t = 0, " in (out / "figures_4_6_4_7.md").read_text()
    assert (out / "figure_4_9.png").read_bytes().startswith(PNG)
