# Two commands set up and run everything: `make train` and `make test`.
# Each creates .venv when it is missing and installs into it exactly what the lock names
# (requirements.lock: versions and hashes; --no-deps, so pip resolves nothing: with resolution,
# pip 23.2 took a new google-api-core release in through the [grpc] extra of a locked package),
# checks that the lock is complete (pip check), then the project itself with no dependencies
# and no build isolation, so that no release of anything can change what gets installed.
PYTHON ?= python3
VENV := .venv
BENCH_VENV := .venv-bench
LOCK_VENV := .venv-lock
UV_VERSION := 0.13.15

# The venv's own pip is the one bundled with the Python (ensurepip): not upgraded from the network.
# The lock's setuptools goes in first, and the lock's few sdists (gym, antlr4-python3-runtime, vmas
# and benchmarl, all in the bench lock) are built with it: pip's build isolation would fetch the
# newest setuptools from the index for each, so a setuptools release could break the set-up.
define install_locked
	test -d $(1) || $(PYTHON) -m venv $(1)
	sed -n '/^setuptools==/,/^[^ ]/{/^setuptools==\|^ *--hash/p}' $(2) > $(1)/build-backend.txt
	$(1)/bin/python -m pip install --quiet --quiet --require-hashes --no-deps -r $(1)/build-backend.txt
	$(1)/bin/python -m pip install --quiet --quiet --require-hashes --no-deps --no-build-isolation -r $(2)
	$(1)/bin/python -m pip check
	$(1)/bin/python -m pip install --quiet --quiet --no-deps --no-build-isolation -e .
	touch $@
endef

$(VENV)/.installed: requirements.lock pyproject.toml
	$(call install_locked,$(VENV),requirements.lock)

# The peers pull torch; a separate environment keeps it out of the test environment.
# requirements-bench.lock pins torch 2.13.0+cpu, the CPU build that pip finds on the project's machines.
$(BENCH_VENV)/.installed: requirements-bench.lock pyproject.toml
	$(call install_locked,$(BENCH_VENV),requirements-bench.lock)

.PHONY: install train demo test test-slow bench lock
install: $(VENV)/.installed

# The main job: MADDPG on Cooperative Navigation with 3 agents, a few minutes on 2 cores
# (about 1M transitions; the thesis trains for 6M), then the evaluation table.
train: $(VENV)/.installed
	$(VENV)/bin/marljax train --env cn --n-agents 3 --algo maddpg --actor-hidden 64 64 --critic-hidden 64 64 \
		--total-steps 1025600 --learning-starts 25600 --eval-every 100000 --name make_train --overwrite

# Every environment: throughput, scripted and random returns, a GIF of an episode.
demo: $(VENV)/.installed
	$(VENV)/bin/python -m marljax.demo

# Two workers (pytest-xdist), a test file each at a time: compilation, which dominates the
# tests, runs on one core per process. TEST_WORKERS=0 runs in this process alone.
TEST_WORKERS ?= 2
test: $(VENV)/.installed
	$(VENV)/bin/python -m pytest -n $(TEST_WORKERS) --dist loadfile

# The minutes-long tests that `make test` leaves out (pytest -m slow); CI runs both.
test-slow: $(VENV)/.installed
	$(VENV)/bin/python -m pytest -m slow -n $(TEST_WORKERS) --dist loadfile

bench: $(BENCH_VENV)/.installed
	$(BENCH_VENV)/bin/python benchmarks/env_throughput.py
	$(BENCH_VENV)/bin/python benchmarks/train_throughput.py
	$(BENCH_VENV)/bin/python benchmarks/memory_cost.py
	$(BENCH_VENV)/bin/python benchmarks/swarm_throughput.py
	$(BENCH_VENV)/bin/python benchmarks/drone_throughput.py

# Re-resolve both locks to the newest releases that pyproject.toml's ranges allow, for
# CPython 3.11 on Linux x86_64 (the project's machines). Deliberate: review the diff, run
# `make test` and `make bench`, and say in the commit what moved. The bench lock is
# constrained by the test lock, so the packages they share have the same versions.
# setuptools (the build backend) is locked too, since the project installs without isolation.
# To add one dependency and move nothing else, run the two commands without --upgrade: uv keeps
# the output file's pins and resolves only what is new.
lock:
	test -x $(LOCK_VENV)/bin/uv || ($(PYTHON) -m venv $(LOCK_VENV) && $(LOCK_VENV)/bin/python -m pip install --quiet uv==$(UV_VERSION))
	printf 'setuptools>=68\n' | $(LOCK_VENV)/bin/uv pip compile pyproject.toml - --extra dev \
		--python-version 3.11 --generate-hashes --upgrade --quiet -o requirements.lock
	printf 'setuptools>=68\n' | $(LOCK_VENV)/bin/uv pip compile pyproject.toml - --extra bench \
		--constraint requirements.lock --find-links /opt/wheels \
		--python-version 3.11 --generate-hashes --upgrade --quiet -o requirements-bench.lock
