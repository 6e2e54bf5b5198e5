"""The experiments' cells (experiments/cells.py): a cell stopped mid-way resumes from its
last checkpoint and ends as one trained straight through; a cell trained in parts of its
seeds ends as one trained at once; a diverged cell says how to start it again; a partly
trained cell of another config is refused before anything compiles."""

import json
import os

import jax
import numpy as np
import pytest

from experiments import cells
from experiments.chapter4 import budgets
from marljax.run import TrainingDiverged, config_to_json, run

SMOKE = budgets.get("smoke").config("formation_control", 4, "ddpg")  # two evaluation periods


@pytest.mark.slow  # three smoke trainings (about 2 minutes): make test-slow
def test_a_stopped_cell_resumes_from_its_last_checkpoint(tmp_path):
    work = tmp_path / "cells" / cells.TRAINING / "cell"
    run(SMOKE, work, stop_after=1, finish=False)  # a process stopped after the first period
    assert json.loads((work / "metrics.jsonl").read_text().splitlines()[0])["period"] == 1
    resumed = cells.run_cell(tmp_path, "cell", SMOKE)
    straight = cells.run_cell(tmp_path / "straight", "cell", SMOKE)
    assert resumed["curve"] == straight["curve"] and len(resumed["curve"]["eval_return"][0]) == 2
    assert resumed["metrics"] == straight["metrics"] and resumed["best"] == straight["best"]
    assert not work.exists() and (tmp_path / "cells" / "cell.best.msgpack").exists()  # checkpoints gone, actors kept
    conditions = resumed["run_conditions"]  # counted over both processes
    assert conditions["cores_used"] > 0 and conditions["load_average"] > 0 and set(conditions) == {"cores_used", "load_average", "niceness", "cores_allowed"}


def test_a_record_says_what_its_training_used():
    spent = {"seconds": 200.0, "cpu_seconds": 300.0, "load_averages": [1.5, 2.5]}
    usage = cells.run_usage(spent)
    assert usage["seconds"] == 200.0 and usage["cores_used"] == 1.5 and usage["load_average"] == 2.0
    assert isinstance(usage["niceness"], int) and usage["cores_allowed"] == len(os.sched_getaffinity(0))
    # A resumed cell whose first process did not count CPU time, with no period finished since:
    assert cells.run_usage({"seconds": 5.0, "load_averages": []})["cores_used"] is None
    assert cells.run_usage({"seconds": 5.0, "load_averages": []})["load_average"] is None


def test_parts_join_their_run_conditions():
    def part(seconds, cores_used, cores_allowed):
        conditions = {"cores_used": cores_used, "load_average": 2.0, "niceness": 0, "cores_allowed": cores_allowed}
        return {"seconds": seconds, "run_conditions": conditions}

    joined = cells._joined_conditions([part(100.0, 1.0, 1), part(300.0, 0.6, 1)])
    assert joined == {"cores_used": 0.7, "load_average": 2.0, "niceness": 0, "cores_allowed": 1}  # weighted by seconds
    older = part(100.0, 1.0, 2)
    del older["run_conditions"]["cores_allowed"]  # a part trained before the field
    assert cells._joined_conditions([older, part(300.0, 0.6, 1)])["cores_allowed"] is None
    assert cells._joined_conditions([part(100.0, 1.0, 2), part(300.0, 0.6, 1)])["cores_allowed"] is None


def test_a_diverged_cell_says_how_to_start_it_again(tmp_path, monkeypatch):
    def diverge(*args, **kwargs):
        raise TrainingDiverged("NaN or inf in losses or parameters during evaluation period 2 of 2")

    monkeypatch.setattr(cells, "run", diverge)
    work = tmp_path / "cells" / cells.TRAINING / "cell"
    with pytest.raises(
        TrainingDiverged, match=f"cell: NaN or inf .* period 2 of 2. To train the cell again from the start, delete {work}"
    ):
        cells.run_cell(tmp_path, "cell", SMOKE)


def test_a_partly_trained_cell_of_another_config_is_refused(tmp_path):
    work = tmp_path / "cells" / cells.TRAINING / "cell"
    work.mkdir(parents=True)
    (work / "config.json").write_text(json.dumps(config_to_json(SMOKE.replace(batch_size=8))))
    with pytest.raises(ValueError, match="holds a partly trained cell of another config; delete it to train this one"):
        cells.run_cell(tmp_path, "cell", SMOKE)


def test_a_table_shows_a_cell_another_process_finished_while_this_one_trained():
    # Row "a" is trained by another process, which finishes it while this one trains row "b".
    finished = set()

    def cell(row, column):
        if row == "b":
            finished.add("a")  # the other process's record lands during this training
            return {"name": "b"}
        return {"name": "a"} if "a" in finished else None

    assert cells.table_cells(["a", "b"], ["x"], cell) == {"a": {"x": {"name": "a"}}, "b": {"x": {"name": "b"}}}
    assert cells.table_cells(["c"], ["x"], lambda row, column: None) == {"c": {}}


@pytest.mark.slow  # three smoke trainings (about 2 minutes): make test-slow
def test_a_cell_trained_in_parts_is_the_cell_trained_at_once(tmp_path):
    whole = cells.run_cell(tmp_path / "whole", "cell", SMOKE)
    assert cells.run_cell(tmp_path, "cell", SMOKE, seeds=[2001]) is None  # one of the two seeds: no record yet
    assert (tmp_path / "cells" / cells.PARTS / "cell.seeds-2001.json").exists()
    with pytest.raises(ValueError, match=r"is being trained in parts \(seeds 2001 are in .*\); train the others with --seeds 1$"):
        cells.run_cell(tmp_path, "cell", SMOKE)
    joined = cells.run_cell(tmp_path, "cell", SMOKE, seeds=[1])
    assert joined["seeds"] == whole["seeds"] == [1, 2001] and [p["seeds"] for p in joined["parts"]] == [[1], [2001]]
    assert not list((tmp_path / "cells" / cells.PARTS).iterdir())  # the parts' files, assembled, are gone
    for model in ("final", "best"):  # each seed trains on its own key: the same numbers, to rounding
        ours, theirs = cells.model_record(joined, model), cells.model_record(whole, model)
        np.testing.assert_allclose(ours["per_episode_return"], theirs["per_episode_return"], rtol=1e-4, atol=1e-4)
        for metric, cell in theirs["metrics"].items():
            np.testing.assert_allclose(ours["metrics"][metric]["mean"], cell["mean"], rtol=1e-4, atol=1e-4)
            np.testing.assert_allclose(ours["metrics"][metric]["std"], cell["std"], rtol=1e-4, atol=1e-4)
        _, actors = cells.load_actors(tmp_path, joined, model)
        _, straight = cells.load_actors(tmp_path / "whole", whole, model)
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-4), actors, straight)
    np.testing.assert_allclose(joined["curve"]["eval_return"], whole["curve"]["eval_return"], rtol=1e-4, atol=1e-4)
    assert joined["seconds"] == sum(p["seconds"] for p in joined["parts"])
    assert cells.run_cell(tmp_path, "cell", SMOKE, seeds=[1]) == joined  # assembled: the record, trained no more


def test_a_part_of_a_cell_trains_consecutive_seeds_of_its_budget():
    five = budgets.get("thesis").config("formation_control", 4, "ddpg")
    part = cells.part_config(five, [4001, 6001, 8001])
    assert cells.config_seeds(part) == [4001, 6001, 8001] and part.replace(seed=five.seed, seeds=five.seeds) == five
    for wrong in ([1, 4001], [6001, 4001], [3], []):
        with pytest.raises(ValueError, match="part of a cell trains consecutive seeds of its budget's 1, 2001, 4001, 6001, 8001"):
            cells.part_config(five, wrong)


def test_parts_pool_their_metrics_as_one_evaluation_would():
    values = np.random.default_rng(0).normal(size=(5, 7))  # 5 seeds, 7 episodes each

    def evaluation(rows):
        summary = {"label": "Reward", "mean": rows.mean(), "std": rows.std(), "per_seed_mean": rows.mean(axis=1).tolist()}
        return {"metrics": {"return": summary}, "per_episode_return": rows.tolist(), "per_episode": {"x": rows.tolist()}}

    joined = cells._joined_evaluation([evaluation(values[:3]), evaluation(values[3:])], [3, 2])
    assert joined["metrics"]["return"]["mean"] == pytest.approx(values.mean())
    assert joined["metrics"]["return"]["std"] == pytest.approx(values.std())
    assert joined["metrics"]["return"]["per_seed_mean"] == pytest.approx(values.mean(axis=1).tolist())
    assert joined["per_episode"]["x"] == values.tolist() == joined["per_episode_return"]
