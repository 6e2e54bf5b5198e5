# Two commands set up and run everything: `make train` and `make test`.
# Each creates .venv when it is missing and installs the project into it.
PYTHON ?= python3
VENV := .venv
BENCH_VENV := .venv-bench

$(VENV)/.installed: pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[dev]'
	touch $@

# The peers pull torch; a separate environment keeps it out of the test environment.
$(BENCH_VENV)/.installed: pyproject.toml
	test -d $(BENCH_VENV) || $(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BENCH_VENV)/bin/python -m pip install --quiet torch==2.13.0
	$(BENCH_VENV)/bin/python -m pip install --quiet -e '.[bench]'
	touch $@

.PHONY: install train demo test bench
install: $(VENV)/.installed

# The main job: MADDPG on Cooperative Navigation with 3 agents, a few minutes on 2 cores
# (about 1M transitions; the thesis trains for 6M), then the evaluation table.
train: $(VENV)/.installed
	$(VENV)/bin/marljax train --env cn --n-agents 3 --algo maddpg --actor-hidden 64 64 --critic-hidden 64 64 \
		--total-steps 1025600 --learning-starts 25600 --eval-every 100000 --name make_train --overwrite

# Every environment: throughput, scripted and random returns, a GIF of an episode.
demo: $(VENV)/.installed
	$(VENV)/bin/python -m marljax.demo

test: $(VENV)/.installed
	$(VENV)/bin/python -m pytest

bench: $(BENCH_VENV)/.installed
	$(BENCH_VENV)/bin/python benchmarks/env_throughput.py
	$(BENCH_VENV)/bin/python benchmarks/train_throughput.py
	$(BENCH_VENV)/bin/python benchmarks/memory_cost.py
