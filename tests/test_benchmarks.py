"""The benchmark scripts load: `make bench` runs them only where the peers are installed,
so a broken import between them would otherwise show first there."""

import importlib
import sys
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
