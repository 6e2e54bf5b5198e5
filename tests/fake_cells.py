"""A stand-in for `experiments.cells.run_cell` that trains nothing: the experiment commands'
tests use it to check which cells a command trains and which it shows, without a cell's
minutes of training."""

from __future__ import annotations

from experiments import cells

#: Every metric the chapters' tables read; a fake record holds each with the same value.
METRICS = ("return", "collisions", "distance", "time_to_solve", "success", "caught", "targets_reached", "food", "poison")
VALUE = 7.25  # "7.25 ± 0.00" in a table


def record(name: str) -> dict:
    summary = {metric: {"mean": VALUE, "std": 0.0, "per_seed_mean": [VALUE]} for metric in METRICS}
    curve = {"episodes": [1.0], "seed_episodes": [[1.0]], "eval_return": [[VALUE]], "train_return": [[VALUE]]}
    return {
        "name": name,
        "metrics": summary,
        "best": {"metrics": summary, "train_return": [VALUE]},
        "curve": curve,
        "seconds": 1.0,
    }


def replace_run_cell(monkeypatch, trained: set[str]) -> list[str]:
    """Replaces `cells.run_cell`: the cells named in `trained` are there, the others train
    (instantly, the name appended to the returned list) when asked to, else are missing. A
    part of a cell (`seeds`) trains as "<name> seeds <s1>,<s2>..." and leaves the cell missing."""
    calls: list[str] = []

    def run_cell(results_dir, name, config, log=print, same_config=False, train=True, seeds=None):
        if name in trained:
            return record(name)
        if train and seeds is not None:
            calls.append(f"{name} seeds {','.join(map(str, seeds))}")
            return None
        if train:
            calls.append(name)
            return record(name)
        return None

    monkeypatch.setattr(cells, "run_cell", run_cell)
    return calls
