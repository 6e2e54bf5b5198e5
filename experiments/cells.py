"""The cells of the thesis's tables, shared by every chapter: train an algorithm on an
environment over the budget's seeds (one vmapped program), evaluate the greedy policies of
the final model and of the best model by training reward, and keep the results.

A cell's results live in `<results>/cells/<name>.json` (the config, the evaluation of every
metric per seed and pooled for the final model and, under "best", for the best model, the
learning curves, the wall time and the conditions it was measured under),
`<name>.actor.msgpack` (the final actors of every seed) and `<name>.best.msgpack` (the best
model's actors: those of the evaluation period whose exploration episodes had the highest
mean return, `TrainState.best_actor`; thesis section 4.4.1). Chapter 3's tables read the
final model, chapter 4's the best. Each file is written to a temporary one and renamed, the
record last, and a cell whose record exists is not run again. A cell trains as a run of
`marljax.run` in `<results>/cells/.training/<name>/`, with a checkpoint after every
evaluation period: a cell stopped mid-way (a kill, the end of a session) resumes from its
last checkpoint when its command runs again, and ends as it would have uninterrupted; the
folder is deleted once the record is written. Records written before the best model was kept
(chapter 3's committed ones) have no "best" and no best actors; the final model's fields
read as before.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import jax
import numpy as np
from flax import serialization

from marljax import report
from marljax.config import TrainConfig
from marljax.run import TrainingDiverged, config_from_json, config_to_json, load_config, run
from marljax.sweep import config_keys, config_seeds, evaluate_seeds
from marljax.train import make_trainer

Model = Literal["final", "best"]
ACTOR_FILES: dict[str, str] = {"final": "actor", "best": "best"}  # <name>.<this>.msgpack
TRAINING = ".training"  # cells/.training/<name>/: the run folder of a cell while it trains
CURVES = ("episodes", "eval_return", "train_return")  # the per-period metrics a record keeps


def write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    report.write_atomically(path, data)


def evaluate(config: TrainConfig, actors: Any, message_noise: float = 0.0, env: Any = None) -> dict:
    """Per-episode metrics `[seeds, episodes]` of every seed's greedy policy (in `env` if given)."""
    return evaluate_seeds(make_trainer(config), actors, message_noise=message_noise, env=env)


def evaluation_record(env: Any, per_episode: dict) -> dict:
    """The pooled summary and the per-episode values of an evaluation, as a record keeps them."""
    return {
        "metrics": report.summarise(env, per_episode),
        "per_episode_return": np.asarray(per_episode["return"]).tolist(),
        "per_episode": {metric: np.asarray(per_episode[metric]).tolist() for metric in env.table_metrics},
    }


def run_cell(
    results_dir: Path, name: str, config: TrainConfig, log=print, same_config: bool = False, train: bool = True
) -> dict | None:
    """The cell's record, training it first unless its record exists (without `train`: None
    in its place). With `same_config`, a record trained with another config is refused, naming
    what differs, rather than reused (chapter 3's committed records predate fields whose
    defaults have changed since)."""
    record_path = results_dir / "cells" / f"{name}.json"
    if not record_path.exists() and not train:
        return None
    if record_path.exists():
        record = json.loads(record_path.read_text())
        if same_config:
            trained = config_from_json(record["config"])
            differ = [f.name for f in dataclasses.fields(TrainConfig) if getattr(trained, f.name) != getattr(config, f.name)]
            if differ:
                raise ValueError(
                    f"{record_path} was trained with another config (differs in: {', '.join(differ)});"
                    f" delete {results_dir / 'cells' / name}.* to train it again"
                )
        return record
    trainer = make_trainer(config)
    seeds = config_seeds(config)
    log(f"{name}: training {config.algo} on {config.env} ({config.n_agents} agents), seeds {seeds}")
    work = results_dir / "cells" / TRAINING / name
    states, metrics, usage = train_cell(work, name, config, log)
    seconds = usage.pop("seconds")
    final = evaluation_record(trainer.env, evaluate_seeds(trainer, states.actor))
    best = evaluation_record(trainer.env, evaluate_seeds(trainer, states.best_actor))
    best_return = np.asarray(states.best_return, dtype=float)
    best["train_return"] = [float(r) if np.isfinite(r) else None for r in best_return]  # None: no period finished an episode
    record = {
        "name": name,
        "config": config_to_json(config),
        "seeds": seeds,
        "episodes_per_seed": config.final_eval_episodes,
        **final,
        "best": best,
        "curve": {
            "episodes": np.asarray(metrics["episodes"])[0].tolist(),  # the first seed's (chapter 3's records)
            "seed_episodes": np.asarray(metrics["episodes"]).tolist(),  # every seed's: episodes may end early
            "eval_return": np.asarray(metrics["eval_return"]).tolist(),
            "train_return": np.asarray(metrics["train_return"]).tolist(),
        },
        "seconds": seconds,  # compilation included
        "frames_per_second": config.total_steps * config.seeds / seconds,
        "machine": report.machine(),
        "run_conditions": usage,  # what else the machine was doing: the wall time depends on it
    }
    for model, actors in (("final", states.actor), ("best", states.best_actor)):
        path = results_dir / "cells" / f"{name}.{ACTOR_FILES[model]}.msgpack"
        write_atomically(path, serialization.to_bytes(jax.device_get(actors)))
    write_atomically(record_path, (json.dumps(record, indent=1) + "\n").encode())
    shutil.rmtree(work)  # its checkpoints: the record and the actors hold what is kept
    summary = final["metrics"]["return"], best["metrics"]["return"]
    log(
        f"{name}: reward {summary[0]['mean']:.2f} ± {summary[0]['std']:.2f} (final model),"
        f" {summary[1]['mean']:.2f} ± {summary[1]['std']:.2f} (best by training reward) in {seconds:.0f} s"
    )
    return record


def train_cell(work: Path, name: str, config: TrainConfig, log=print) -> tuple[Any, dict[str, np.ndarray], dict]:
    """Trains a cell in its run folder `work` (`marljax.run`: a checkpoint after every
    evaluation period), resuming from the last checkpoint where an earlier process stopped.
    Returns the final train state (every seed), the per-period metrics `[seeds, periods]` of
    `CURVES`, and what the training used, summed over the processes that trained it as far as
    each got through its last period (`run_usage`)."""
    if (work / "config.json").exists() and load_config(work) != config:
        raise ValueError(f"{work} holds a partly trained cell of another config; delete it to train this one")
    elapsed = work / "seconds.json"
    before = json.loads(elapsed.read_text()) if elapsed.exists() else {"seconds": 0.0, "cpu_seconds": 0.0}
    start = time.perf_counter(), time.process_time()
    load_averages = before.get("load_averages", [])

    def usage() -> dict:
        spent = {"seconds": before["seconds"] + time.perf_counter() - start[0], "load_averages": load_averages}
        if "cpu_seconds" in before:  # absent where an earlier process predates the field
            spent["cpu_seconds"] = before["cpu_seconds"] + time.process_time() - start[1]
        return spent

    def on_period(done: int, total: int, metrics: dict) -> None:
        load_averages.append(os.getloadavg()[0])
        spent = usage()
        report.write_atomically(elapsed, json.dumps(spent))
        log(f"{name}: period {done} of {total} ({spent['seconds']:.0f} s)")

    try:
        result = run(config, work, on_period=on_period, finish=False)
    except TrainingDiverged as error:  # resuming would diverge again from the same checkpoint
        raise TrainingDiverged(f"{name}: {error}. To train the cell again from the start, delete {work}") from None
    curves = {metric: np.array([period[metric] for period in result.history]).T for metric in CURVES}
    return result.state, curves, run_usage(usage())


def run_usage(spent: dict) -> dict:
    """The wall time of a training (compilation included) and the conditions it ran under, for
    its record: the cores it kept busy on average (process CPU time over wall time; None where
    an earlier process of a resumed cell did not count it), the machine's mean one-minute load
    average at the ends of its evaluation periods (the cell itself included: above the cores
    it used, something else was running beside it), and the niceness of the process that
    finished it (a resumed cell's earlier processes may have run at another)."""
    loads = spent["load_averages"]
    cpu = spent.get("cpu_seconds")
    return {
        "seconds": spent["seconds"],
        "cores_used": None if cpu is None else round(cpu / spent["seconds"], 2),
        "load_average": round(float(np.mean(loads)), 2) if loads else None,
        "niceness": os.nice(0),
    }


def load_actors(results_dir: Path, record: dict, model: Model = "final") -> tuple[TrainConfig, Any]:
    """A finished cell's config and trained actors (every seed): the final model's or the best's."""
    config = config_from_json(record["config"])
    path = results_dir / "cells" / f"{record['name']}.{ACTOR_FILES[model]}.msgpack"
    if not path.exists():
        raise ValueError(f"{record['name']}: no {model} model's actors ({path.name}); the cell was run before they were kept")
    trainer = make_trainer(config)
    like = jax.eval_shape(jax.vmap(trainer.init_actor), config_keys(config))
    like = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), like)
    return config, serialization.from_bytes(like, path.read_bytes())


def model_record(record: dict, model: Model = "final") -> dict:
    """The part of a record that evaluates `model`: the record itself for the final model, its
    "best" for the best one (refused, saying so, for records written before it was kept)."""
    if model == "final":
        return record
    if "best" not in record:
        raise ValueError(f"{record['name']}: the record has no best model (written before it was kept); delete it to rerun")
    return record["best"]


def cell_summary(record: dict, model: Model = "final") -> dict:
    """metric -> (mean, std) of a record's final or best model, for the tables."""
    return {name: (cell["mean"], cell["std"]) for name, cell in model_record(record, model)["metrics"].items()}


def table_cells(rows: Sequence[Any], columns: Sequence[Any], cell: Callable[[Any, Any], dict | None]) -> dict:
    """row -> column -> record of a results table, every row kept without its missing cells:
    `cell(row, column)` is the record (trained first where the command's options choose it)
    or None. The chapters' tables show every cell trained at the budget this way, so that a
    run on a subset adds to the results rather than replacing them. A cell missing at the
    first look is looked for again after the others are trained: another process training
    beside this one may have finished it meanwhile, and the table must not leave it out."""
    found = {row: {column: cell(row, column) for column in columns} for row in rows}
    found = {row: {c: r if r is not None else cell(row, c) for c, r in got.items()} for row, got in found.items()}
    return {row: {column: record for column, record in got.items() if record is not None} for row, got in found.items()}


def refuse_unknown(choices: dict[str, tuple[Sequence[Any], Sequence[Any]]]) -> None:
    """Exits with what is allowed when a command-line choice is not, or is empty (a command
    would write empty tables over the results): `choices` maps an option's name to (what was
    chosen, what is allowed)."""
    for name, (chosen, allowed) in choices.items():
        if not chosen:
            raise SystemExit(f"error: --{name.replace('_', '-')} chose nothing; allowed: {', '.join(map(str, allowed))}")
        unknown = [x for x in chosen if x not in allowed]
        if unknown:
            raise SystemExit(f"error: unknown {name} {unknown}; allowed: {', '.join(map(str, allowed))}")


def machines(out: Path) -> str:
    """The machines that trained the cells in `out/cells`, as their records name them, for a
    results file's heading: a table rewritten from cells trained earlier (`--only-trained`)
    must not name the machine that rewrote it. Records from before the field name none; with
    none named, the machine writing the file is said to be only that."""
    named = [json.loads(p.read_text()).get("machine") for p in (out / "cells").glob("*.json") if p.name != "index.json"]
    found = sorted({m for m in named if m})
    if not found:
        return f"Machine: not in the cells' records (this file written on {report.machine()})"
    unnamed = sum(m is None for m in named)
    return f"Machine{'s' if len(found) > 1 else ''}: {'; '.join(found)}" + (
        f" ({unnamed} older records name none)" if unnamed else ""
    )


def write_result(out: Path, name: str, text: str) -> None:
    """A table or note of an experiment, `out/name`, said on the terminal."""
    out.mkdir(parents=True, exist_ok=True)
    (out / name).write_text(text)
    print(f"wrote {out / name}")


def run_commands(commands: dict[str, Any], command: str, experiment: Any) -> None:
    """Runs `command` of a chapter's `commands` (name -> method; "all": every one, in order)
    on `experiment`, then indexes the cells in its results folder (`experiment.out`)."""
    for name, method in commands.items():
        if command in (name, "all"):
            method(experiment)
    write_index(experiment.out)


def write_index(out: Path) -> None:
    """`cells/index.json`: the names of the cells whose records are there."""
    (out / "cells").mkdir(parents=True, exist_ok=True)
    index = sorted(p.stem for p in (out / "cells").glob("*.json") if p.name != "index.json")
    (out / "cells" / "index.json").write_text(json.dumps(index, indent=1) + "\n")
