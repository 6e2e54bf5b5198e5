"""The benchmark scripts load: `make bench` runs them only where the peers are installed,
so a broken import between them would otherwise show first there."""

import importlib
import sys
import warnings
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
SCRIPTS = (
    "common",
    "env_throughput",
    "train_throughput",
    "memory_cost",
    "before_after",
    "swarm_throughput",
    "cdc_throughput",
    "algorithm_throughput",
    "drone_throughput",
)


@pytest.mark.parametrize("script", SCRIPTS[1:])
def test_a_benchmark_script_imports(script, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # the scripts import each other, as when run
    try:
        module = importlib.import_module(script)  # the peers (torch, VMAS, BenchMARL) load only in their runners
        assert callable(module.main)
    finally:
        for name in SCRIPTS:
            sys.modules.pop(name, None)


def test_the_period_timer_runs_consecutive_periods_of_a_donated_state(tiny, monkeypatch):
    """As `marljax.run` does (an undonated state makes each call copy the replay buffer first,
    which the benchmarks would time as training); JAX warns where a donation is refused."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    try:
        common = importlib.import_module("common")
        timings = {}
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=".*donated buffers were not usable")
            seconds = common.period_seconds(tiny, seeds=2, repeats=3, timings=timings)  # past total_steps: harmless
        assert 0 < seconds < timings["compile_seconds"] + 60
    finally:
        sys.modules.pop("common", None)
