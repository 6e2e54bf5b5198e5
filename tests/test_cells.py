"""The experiments' cells (experiments/cells.py): a cell stopped mid-way resumes from its
last checkpoint and ends as one trained straight through; a diverged cell says how to start
it again; a partly trained cell of another config is refused before anything compiles."""

import json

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
    assert conditions["cores_used"] > 0 and conditions["load_average"] > 0 and set(conditions) == {"cores_used", "load_average", "niceness"}


def test_a_record_says_what_its_training_used():
    spent = {"seconds": 200.0, "cpu_seconds": 300.0, "load_averages": [1.5, 2.5]}
    usage = cells.run_usage(spent)
    assert usage["seconds"] == 200.0 and usage["cores_used"] == 1.5 and usage["load_average"] == 2.0
    assert isinstance(usage["niceness"], int)
    # A resumed cell whose first process did not count CPU time, with no period finished since:
    assert cells.run_usage({"seconds": 5.0, "load_averages": []})["cores_used"] is None
    assert cells.run_usage({"seconds": 5.0, "load_averages": []})["load_average"] is None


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
