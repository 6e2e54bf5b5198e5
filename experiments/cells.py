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
folder is deleted once the record is written.

A cell too long for one sitting can be trained in parts (`seeds`: a run of consecutive seeds
of its budget's, e.g. 1, 2001, 4001 of chapter 4's five): each part is a cell of its own in
`<results>/cells/parts/<name>.seeds-<s1>-<s2>....json` with its actors, trained and resumed
as above. Each seed's training depends on its own key only, so a part trains its seeds as
the whole cell would (up to the floating-point rounding of a differently batched program).
When the parts cover the budget's seeds, the cell's record and actors are assembled from
them (the pooled metrics from the parts' means and standard deviations, weighted by their
seeds; the wall time their sum; each part's time and conditions under "parts") and the
part files are deleted. Records written before the best model was kept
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


PARTS = "parts"  # cells/parts/: the records and actors of cells trained in parts, until assembled
PART_FIELDS = ("seeds", "seconds", "frames_per_second", "machine", "run_conditions")  # each part's, in its cell's record


def run_cell(
    results_dir: Path,
    name: str,
    config: TrainConfig,
    log=print,
    same_config: bool = False,
    train: bool = True,
    seeds: Sequence[int] | None = None,
) -> dict | None:
    """The cell's record, training it first unless its record exists (without `train`: None
    in its place). With `same_config`, a record trained with another config is refused, naming
    what differs, rather than reused (chapter 3's committed records predate fields whose
    defaults have changed since). With `seeds` (consecutive seeds of the config's), only that
    part of the cell is trained: the record is None until the parts cover every seed, when it
    is assembled from them."""
    record_path = results_dir / "cells" / f"{name}.json"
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
    if seeds is not None and list(seeds) != config_seeds(config):
        if train:
            part = part_config(config, seeds)
            part_name = f"{name}.seeds-" + "-".join(map(str, seeds))
            if not (results_dir / "cells" / PARTS / f"{part_name}.json").exists():
                _train_record(results_dir, results_dir / "cells" / PARTS, part_name, part, log)
        return assemble_parts(results_dir, name, config, log)
    if not train:
        return None
    trained = sorted(seed for part in _parts(results_dir, name) for seed in part["seeds"])
    if trained:  # training every seed again would waste the parts
        left = [seed for seed in config_seeds(config) if seed not in trained]
        raise ValueError(
            f"{name} is being trained in parts (seeds {', '.join(map(str, trained))} are in"
            f" {results_dir / 'cells' / PARTS}); train the others with --seeds {','.join(map(str, left))}"
        )
    return _train_record(results_dir, results_dir / "cells", name, config, log)


def _train_record(results_dir: Path, folder: Path, name: str, config: TrainConfig, log) -> dict:
    """Trains a cell (in `results_dir/cells/.training/<name>`) and writes its record and
    actors in `folder`."""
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
    _write_cell(folder, name, record, {"final": states.actor, "best": states.best_actor})
    shutil.rmtree(work)  # its checkpoints: the record and the actors hold what is kept
    summary = final["metrics"]["return"], best["metrics"]["return"]
    log(
        f"{name}: reward {summary[0]['mean']:.2f} ± {summary[0]['std']:.2f} (final model),"
        f" {summary[1]['mean']:.2f} ± {summary[1]['std']:.2f} (best by training reward) in {seconds:.0f} s"
    )
    return record


def _write_cell(folder: Path, name: str, record: dict, actors: dict[str, Any]) -> None:
    """A cell's actors (`actors[model]`, every seed) and, last, its record, each written atomically."""
    for model, tree in actors.items():
        write_atomically(folder / f"{name}.{ACTOR_FILES[model]}.msgpack", serialization.to_bytes(jax.device_get(tree)))
    write_atomically(folder / f"{name}.json", (json.dumps(record, indent=1) + "\n").encode())


def part_config(config: TrainConfig, seeds: Sequence[int]) -> TrainConfig:
    """The config that trains `seeds`, consecutive seeds of `config`'s sweep, and only them."""
    refuse_part(seeds, config_seeds(config))
    return config.replace(seed=seeds[0], seeds=len(seeds))


def refuse_part(seeds: Sequence[int], every: Sequence[int]) -> None:
    """Raises ValueError, saying what is allowed, unless `seeds` are consecutive seeds of `every`."""
    seeds, every = list(seeds), list(every)
    start = every.index(seeds[0]) if seeds and seeds[0] in every else None
    if start is None or every[start : start + len(seeds)] != seeds:
        raise ValueError(
            f"seeds {', '.join(map(str, seeds)) or '(none)'}: a part of a cell trains consecutive seeds of its"
            f" budget's {', '.join(map(str, every))} (for example {','.join(map(str, every[: max(1, len(every) // 2)]))})"
        )


def seeds_option(seeds: Sequence[int], every: Sequence[int]) -> tuple[int, ...] | None:
    """A command's --seeds (None where not given), refused with what is allowed unless its
    seeds are consecutive seeds of the budget's `every`."""
    if not seeds:
        return None
    try:
        refuse_part(seeds, every)
    except ValueError as error:
        raise SystemExit(f"error: --seeds: {error}") from None
    return tuple(seeds)


def _parts(results_dir: Path, name: str) -> list[dict]:
    """The records of `name`'s trained parts, in the order of their seeds."""
    found = [json.loads(p.read_text()) for p in (results_dir / "cells" / PARTS).glob(f"{name}.seeds-*.json")]
    return sorted(found, key=lambda part: part["seeds"][0])


def assemble_parts(results_dir: Path, name: str, config: TrainConfig, log=print) -> dict | None:
    """The record of a cell trained in parts once they cover its seeds (None before), written
    with its actors in `cells/` and the parts' files deleted; refused where a part was trained
    with another config or two parts share a seed."""
    parts = _parts(results_dir, name)
    for part in parts:
        if config_from_json(part["config"]) != part_config(config, part["seeds"]):
            raise ValueError(f"{results_dir / 'cells' / PARTS / part['name']}.json was trained with another config; delete it")
    trained = [seed for part in parts for seed in part["seeds"]]
    if len(set(trained)) < len(trained):
        raise ValueError(f"{name}: two parts in {results_dir / 'cells' / PARTS} train the same seed; delete one")
    if sorted(trained) != sorted(config_seeds(config)):
        if parts:
            log(f"{name}: seeds {', '.join(map(str, trained))} of {', '.join(map(str, config_seeds(config)))} trained")
        return None
    weights = [len(part["seeds"]) for part in parts]
    models = {model: [model_record(part, model) for part in parts] for model in ("final", "best")}
    seconds = sum(part["seconds"] for part in parts)
    record = {
        "name": name,
        "config": config_to_json(config),
        "seeds": trained,
        "episodes_per_seed": config.final_eval_episodes,
        **_joined_evaluation(models["final"], weights),
        "best": {
            **_joined_evaluation(models["best"], weights),
            "train_return": [r for best in models["best"] for r in best["train_return"]],
        },
        "curve": {
            "episodes": parts[0]["curve"]["episodes"],
            **{key: [row for part in parts for row in part["curve"][key]] for key in ("seed_episodes", *CURVES[1:])},
        },
        "seconds": seconds,  # the parts' wall times added (each part's under "parts")
        "frames_per_second": config.total_steps * config.seeds / seconds,
        "machine": "; ".join(sorted({part["machine"] for part in parts})),
        "run_conditions": _joined_conditions(parts),
        "parts": [{key: part[key] for key in PART_FIELDS} for part in parts],
    }
    folder = results_dir / "cells" / PARTS
    actors = {}
    for model, file in ACTOR_FILES.items():
        trees = [_read_actors(folder / f"{part['name']}.{file}.msgpack", config_from_json(part["config"])) for part in parts]
        actors[model] = jax.tree.map(lambda *leaves: np.concatenate(leaves), *trees)  # seeds in the parts' order
    _write_cell(results_dir / "cells", name, record, actors)
    for part in parts:  # the record holds what they held
        for path in folder.glob(f"{part['name']}.*"):
            path.unlink()
    log(f"{name}: assembled from {len(parts)} parts (seeds {', '.join(map(str, trained))})")
    return record


def _joined_evaluation(evaluations: list[dict], weights: list[int]) -> dict:
    """One evaluation record from those of parts with `weights` seeds each (the same episodes
    per seed): the per-episode values joined, each metric's pooled mean and standard deviation
    from the parts' (the mean of the squares is the variance plus the squared mean)."""
    total = sum(weights)
    metrics = {}
    for metric, first in evaluations[0]["metrics"].items():
        cells = [evaluation["metrics"][metric] for evaluation in evaluations]
        mean = sum(w * cell["mean"] for w, cell in zip(weights, cells)) / total
        square = sum(w * (cell["std"] ** 2 + cell["mean"] ** 2) for w, cell in zip(weights, cells)) / total
        metrics[metric] = {
            "label": first["label"],
            "mean": mean,
            "std": float(np.sqrt(max(square - mean**2, 0.0))),
            "per_seed_mean": [m for cell in cells for m in cell["per_seed_mean"]],
        }
    return {
        "metrics": metrics,
        "per_episode_return": [row for evaluation in evaluations for row in evaluation["per_episode_return"]],
        "per_episode": {
            metric: [row for evaluation in evaluations for row in evaluation["per_episode"][metric]]
            for metric in evaluations[0]["per_episode"]
        },
    }


def _joined_conditions(parts: list[dict]) -> dict:
    """The run conditions of parts trained one after another, weighted by their seconds (None
    where a part did not count one; a niceness and the cores allowed only where the parts
    share them)."""
    seconds = [part["seconds"] for part in parts]

    def weighted(key: str) -> float | None:
        values = [part["run_conditions"].get(key) for part in parts]
        if any(v is None for v in values):
            return None
        return round(sum(s * v for s, v in zip(seconds, values)) / sum(seconds), 2)

    def shared(key: str) -> int | None:
        values = {part["run_conditions"].get(key) for part in parts}  # None where a part predates the field
        return values.pop() if len(values) == 1 else None

    return {
        "cores_used": weighted("cores_used"),
        "load_average": weighted("load_average"),
        "niceness": shared("niceness"),
        "cores_allowed": shared("cores_allowed"),
    }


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
    it used, something else was running beside it), and the niceness and the number of cores
    it was allowed to run on (`taskset`) of the process that finished it (a resumed cell's
    earlier processes may have run otherwise)."""
    loads = spent["load_averages"]
    cpu = spent.get("cpu_seconds")
    return {
        "seconds": spent["seconds"],
        "cores_used": None if cpu is None else round(cpu / spent["seconds"], 2),
        "load_average": round(float(np.mean(loads)), 2) if loads else None,
        "niceness": os.nice(0),
        "cores_allowed": len(os.sched_getaffinity(0)),
    }


def load_actors(results_dir: Path, record: dict, model: Model = "final") -> tuple[TrainConfig, Any]:
    """A finished cell's config and trained actors (every seed): the final model's or the best's."""
    config = config_from_json(record["config"])
    path = results_dir / "cells" / f"{record['name']}.{ACTOR_FILES[model]}.msgpack"
    if not path.exists():
        raise ValueError(f"{record['name']}: no {model} model's actors ({path.name}); the cell was run before they were kept")
    return config, _read_actors(path, config)


def _read_actors(path: Path, config: TrainConfig) -> Any:
    """The actors of every seed of `config`'s sweep from their file."""
    like = jax.eval_shape(jax.vmap(make_trainer(config).init_actor), config_keys(config))
    like = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), like)
    return serialization.from_bytes(like, path.read_bytes())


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
