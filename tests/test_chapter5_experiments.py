"""The chapter 5 benchmark: the statistics against hand computations and scipy's bootstrap,
the thesis's table 5.4 as printed, the budgets as section 5.4 and budgets.py say, refusals,
tables from the cells there; and (make test-slow) every command at the smoke budget."""

import dataclasses
import json

import numpy as np
import pytest
from scipy import stats as scipy_stats

from experiments import cells
from experiments.chapter5 import __main__ as chapter5
from experiments.chapter5 import budgets, statistics
from experiments.chapter5 import thesis_numbers as thesis
from marljax import algorithms
from marljax.config import derive
from marljax.sweep import config_seeds
from tests import fake_cells
from tests.thesis_text import parse_cell, printed_rows, thesis_lines

PNG = b"\x89PNG\r\n\x1a\n"


# --- statistics -------------------------------------------------------------------------------
def test_iqm_is_the_mean_of_the_middle_half_over_every_run_of_every_task():
    scores = np.array([[8.0, 1.0], [2.0, 7.0], [3.0, 6.0], [100.0, -100.0]])  # 8 runs in all
    assert statistics.iqm(scores) == pytest.approx(np.mean([2, 3, 6, 7]))  # the two lowest and highest cut
    assert statistics.iqm(np.arange(5.0)[:, None]) == pytest.approx(2.0)  # 5 runs: one cut at each end


def test_probability_of_improvement_counts_pairs_and_ties_and_averages_tasks():
    x = np.array([[1.0, 5.0], [3.0, 5.0]])
    y = np.array([[2.0, 5.0], [2.0, 4.0]])
    # Task 0: of (1, 3) against (2, 2), 2 of 4 pairs are wins -> 0.5. Task 1: (5, 5) against (5, 4):
    # two ties (half each) and two wins -> 0.75.
    assert statistics.probability_of_improvement(x, y) == pytest.approx((0.5 + 0.75) / 2)
    assert statistics.probability_of_improvement(y, x) == pytest.approx(1 - (0.5 + 0.75) / 2)


def test_the_stratified_bootstrap_resamples_within_each_task():
    rng = np.random.default_rng(0)
    scores = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])
    for _ in range(20):
        sample = statistics.stratified_resample(rng, scores)
        assert sample.shape == scores.shape
        assert set(sample[:, 0]) <= {0.0, 1.0, 2.0} and set(sample[:, 1]) <= {10.0, 11.0, 12.0}


def test_the_bootstrap_interval_of_one_task_agrees_with_scipy_s():
    runs = np.random.default_rng(1).normal(size=40)
    ours = statistics.bootstrap_interval(statistics.iqm, runs[:, None], reps=4_000)
    theirs = scipy_stats.bootstrap(
        (runs,), lambda r: scipy_stats.trim_mean(r, 0.25), n_resamples=4_000, method="percentile", random_state=0
    ).confidence_interval
    assert ours[0] == pytest.approx(scipy_stats.trim_mean(runs, 0.25))
    assert ours[1] == pytest.approx(theirs.low, abs=0.05) and ours[2] == pytest.approx(theirs.high, abs=0.05)
    assert ours[1] < ours[0] < ours[2]


def test_verdicts_of_clear_and_unclear_differences():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(5, 1))
    clear = statistics.pairwise({"a": base + 10, "b": base}, reps=500)
    assert statistics.verdict(clear["a", "b"]) == "better" and statistics.verdict(clear["b", "a"]) == "worse"
    same = statistics.pairwise({"a": base, "b": base + rng.normal(scale=1e-3, size=(5, 1))}, reps=500)
    assert statistics.verdict(same["a", "b"]) == "unresolved"


def test_the_batched_pairwise_bootstrap_agrees_with_the_generic_one():
    x = np.random.default_rng(3).normal(size=(5, 6))
    batched = statistics.pairwise({"x": x + 0.3, "y": x}, reps=3_000)["x", "y"]
    generic = statistics.bootstrap_interval(statistics.probability_of_improvement, x + 0.3, x, reps=3_000)
    assert batched[0] == generic[0] and np.allclose(batched[1:], generic[1:], atol=0.03)


def test_profiles_normalisation_and_optimality_gap():
    scores = np.array([[0.0, 0.5], [1.0, 2.0]])
    assert statistics.performance_profile(scores, np.array([-1.0, 0.25, 0.75, 1.5])).tolist() == [1.0, 0.75, 0.5, 0.25]
    assert statistics.optimality_gap(scores) == pytest.approx((1 + 0.5 + 0 + 0) / 4)
    assert statistics.median_of_means(np.array([[0.0, 1.0, 5.0], [2.0, 3.0, 7.0]])) == pytest.approx(2.0)  # of 1, 2, 6
    normalised = statistics.normalise(np.array([[-300.0, -100.0]]), np.array([-400.0, -200.0]), np.array([-100.0, -100.0]))
    assert normalised.tolist() == [[pytest.approx(1 / 3), pytest.approx(1.0)]]
    profile, low, high = statistics.profile_band(scores, np.array([0.25]), reps=200)
    assert low[0] <= profile[0] <= high[0]


# --- the thesis's numbers, the budgets, the command line ----------------------------------------
def test_transcription_matches_the_thesis_text():
    by_label = {label: algo for algo, label in thesis.ALGORITHM_LABELS.items()}
    rows = [fields for fields in printed_rows(thesis_lines(), "Table 5.4:") if fields[0] in by_label]
    conditions = list(thesis.CONDITION_LABELS)
    assert len(rows) == 3 * len(by_label)
    for block in range(3):  # two conditions per printed block, nine rows each
        pair = conditions[2 * block : 2 * block + 2]
        for fields in rows[block * 9 : block * 9 + 9]:
            algo = by_label[fields[0]]
            stored = [thesis.TABLE_5_4[c][algo][m] for c in pair for m in thesis.METRICS]
            assert [parse_cell(c) for c in fields[1:]] == stored, fields[0]
    assert all(list(rows) == list(thesis.THESIS_ALGORITHMS) for rows in thesis.TABLE_5_4.values())
    assert all(set(named) <= set(thesis.THESIS_ALGORITHMS) for named in thesis.BEST_NAMED.values())


def widths_of(config) -> list[tuple[int, ...]]:
    """Every layer width and vector size of `config`'s algorithm (its own settings included)."""
    found = [config.actor_hidden, config.critic_hidden]
    group = getattr(config, config.algo, None)
    for field in dataclasses.fields(group) if group is not None else ():
        value = getattr(group, field.name)
        if field.name.endswith(("_hidden", "_size")):
            found.append(tuple(value) if isinstance(value, tuple) else (value,))
    return found


def test_the_budgets_follow_section_5_4():
    b = budgets.get("thesis")
    config = b.config("drones_extreme", budgets.N_DRONES, "cdc")
    assert (config.total_steps, config.learning_starts, config.eval_every) == (30_000 * 75, 1_000 * 75, 1_000 * 75)
    assert derive(config).n_periods == 29 and config.n_agents == 4
    assert config.actor_hidden == config.critic_hidden == (64, 64)
    for algo in chapter5.ALGORITHMS:  # section 5.4's 64-unit layers: no module of any algorithm wider
        widths = [w for value in widths_of(b.config("drones_normal", 4, algo)) for w in value]
        assert max(widths) == 64, (algo, widths)
    assert (config.lr_actor, config.lr_critic, config.tau, config.update_every) == (1e-4, 1e-3, 0.01, 100)
    assert config_seeds(config) == list(thesis.SEEDS)
    assert budgets.get("reduced").config("drones_normal", 4, "ddpg").total_steps == 3_000 * 75
    assert set(chapter5.ALGORITHMS) <= set(algorithms.ALGORITHMS) and len(chapter5.ALGORITHMS) == 9
    with pytest.raises(ValueError, match="unknown budget 'huge'; available: smoke, reduced, thesis"):
        budgets.get("huge")


def test_unknown_choices_are_refused_with_what_is_allowed(tmp_path):
    allowed = ", ".join(thesis.CONDITION_LABELS)
    with pytest.raises(SystemExit, match=f"unknown conditions \\['drones_storm'\\]; allowed: {allowed}"):
        chapter5.main("table-5-4", "smoke", conditions=("drones_storm",), results_dir=tmp_path)
    with pytest.raises(SystemExit, match="unknown algos \\['commnet'\\]; allowed: ddpg, maddpg, maac, tarmac"):
        chapter5.main("table-5-4", "smoke", algos=("commnet",), results_dir=tmp_path)


def test_only_trained_tabulates_the_cells_there_and_trains_none(tmp_path, monkeypatch, capsys):
    def refuse(*args, **kwargs):
        raise AssertionError("trained")

    monkeypatch.setattr(cells, "make_trainer", refuse)
    for command in ("table-5-4", "figure-5-2", "statistics"):
        chapter5.main(command, "smoke", results_dir=tmp_path, only_trained=True)
    table = (tmp_path / "smoke" / "table_5_4.md").read_text()
    assert "| MAAC | — (-87.65 ± 72.73) | — (2.90 ± 0.33) | — (-100.86 ± 80.63) | — (1.88 ± 0.33) |" in table
    out = capsys.readouterr().out
    assert "figure-5-2: no cell trained; skipped" in out and "statistics: no cell trained; skipped" in out


def test_a_run_on_a_subset_trains_it_and_keeps_the_cells_trained_before(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained={"drones_extreme-4-when2com"})
    chapter5.main("table-5-4", "smoke", conditions=("drones_normal",), algos=("ddpg",), results_dir=tmp_path)
    assert calls == ["drones_normal-4-ddpg"]  # the chosen cell, and no other
    table = (tmp_path / "smoke" / "table_5_4.md").read_text()
    assert "| When2Com | — (-112.68 ± 82.88) | — (1.51 ± 0.51) | " in table  # every condition, untrained ones "—"
    assert "| DDPG | 7.25 ± 0.00 (" in table and table.count("7.25 ± 0.00 (") == 4  # each cell's reward and targets
    assert "| Extreme conditions | When2Com | 7.25 ± 0.00 | 7.25 ± 0.00 | 1 |" in table


def test_seeds_train_a_part_of_each_chosen_cell(tmp_path, monkeypatch):
    calls = fake_cells.replace_run_cell(monkeypatch, trained=set())
    chapter5.main("table-5-4", "smoke", conditions=("drones_wind",), algos=("cdc",), results_dir=tmp_path, seeds=(1,))
    assert calls == ["drones_wind-4-cdc seeds 1", "drones_wind-4-cdc seeds 1"]  # looked for twice, missing until whole
    with pytest.raises(SystemExit, match="seeds 4001: a part of a cell trains consecutive seeds of its budget's 1, 2001 "):
        chapter5.main("table-5-4", "smoke", results_dir=tmp_path, seeds=(4001,))


# --- every command at the smoke budget (make test-slow) -------------------------------------------
@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("chapter5")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(chapter5, "BOOTSTRAP_REPS", 200)
        patch.setattr(chapter5, "REFERENCE_EPISODES", 50)
        chapter5.main("all", "smoke", conditions=("drones_normal", "drones_extreme"), algos=("ddpg", "maddpg"), results_dir=root)
    return root / "smoke"


@pytest.mark.slow  # four smoke cells (about a minute)
def test_every_command_writes_its_results_from_the_records(results):
    names = {p.name for p in results.iterdir()}
    expected = {
        "table_5_4.md",
        "figure_5_2.md",
        "figure_5_2.png",
        "statistics.md",
        "statistics_iqm.png",
        "statistics_profiles.png",
    }
    assert expected <= names, expected - names
    assert all((results / n).read_bytes().startswith(PNG) for n in expected if n.endswith(".png"))
    index = json.loads((results / "cells" / "index.json").read_text())
    assert index == sorted(f"{c}-4-{a}" for c in ("drones_normal", "drones_extreme") for a in ("ddpg", "maddpg"))
    record = json.loads((results / "cells" / "drones_extreme-4-maddpg.json").read_text())
    reward = record["best"]["metrics"]["return"]
    table = (results / "table_5_4.md").read_text()
    assert f"{reward['mean']:.2f} ± {reward['std']:.2f} (-134.70 ± 119.76)" in table
    seeds = np.asarray(reward["per_seed_mean"])
    text = (results / "statistics.md").read_text()
    iqm = statistics.iqm(seeds[:, None])  # two seeds: the trimmed mean of two is their mean
    assert f"| Extreme conditions | MADDPG | {iqm:.2f} [" in text
    assert "| Extreme conditions | " in text.split("## The thesis's rankings")[1]


def test_the_thesis_s_rankings_are_checked_pair_by_pair():
    def record(level, spread=1.0):
        return {"best": {"metrics": {"return": {"per_seed_mean": list(level + spread * np.arange(-2.0, 3.0))}}}}

    def seed_scores(rec, metric):
        return np.asarray(rec["best"]["metrics"][metric]["per_seed_mean"])

    experiment = chapter5.Experiment(budgets.get("smoke"))
    # The thesis orders Normal conditions MAAC > MADDPG > DDPG; ours agree, each clear of the next.
    clear = {"drones_normal": {"ddpg": record(-200), "maddpg": record(-100), "maac": record(-50)}}
    row = experiment.thesis_claims(clear, seed_scores, {"reps": 300}).splitlines()[-1]
    assert row == "| Normal conditions | MAAC | — | MAAC | MAAC, CDC, MADDPG, IS | 3 / 0 / 0 of 3 | MADDPG, MAAC |"
    # Reversed and overlapping: MAAC below DDPG, MADDPG indistinguishable from DDPG.
    mixed = {"drones_normal": {"ddpg": record(-100, 30), "maddpg": record(-101, 30), "maac": record(-300)}}
    row = experiment.thesis_claims(mixed, seed_scores, {"reps": 300}).splitlines()[-1]
    assert row == "| Normal conditions | DDPG | MADDPG | MAAC | MAAC, CDC, MADDPG, IS | 0 / 2 / 1 of 3 | — |"
