"""The set-up a fresh machine gets is the one CI passed with: the lock, and nothing else.

README's two commands (`make train`, `make test`) build `.venv` from requirements.lock
(versions and hashes) and install the project without dependencies; `.ci/run` is
`make test`. These tests fail when any of that drifts: a dependency added to
pyproject.toml but not locked, a lock that no longer satisfies pyproject.toml's ranges,
an environment that is not the lock's, or a recipe that installs from anywhere else.
"""

from __future__ import annotations

import re
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def pins(lock: str) -> dict[str, str]:
    """{package: version} of a hashed requirements lock; every pin must carry a hash."""
    text = (ROOT / lock).read_text()
    entries = re.split(r"\n(?=[A-Za-z0-9])", text.split("\n", 2)[2])  # one per pinned package
    found = {}
    for entry in entries:
        match = PIN.match(entry)
        assert match, f"{lock}: not a pin: {entry.splitlines()[0]!r}"
        assert "--hash=sha256:" in entry, f"{lock}: {match[1]} has no hash"
        found[canonicalize_name(match[1])] = match[2]
    return found


def requirements(*extras: str) -> list[Requirement]:
    """pyproject.toml's dependencies and those of `extras`, self-references resolved."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    found, todo, seen = [Requirement(r) for r in project["dependencies"]], list(extras), set()
    while todo:
        extra = todo.pop()
        seen.add(extra)
        for line in project["optional-dependencies"][extra]:
            requirement = Requirement(line)
            if canonicalize_name(requirement.name) == canonicalize_name(project["name"]):
                todo += [e for e in requirement.extras if e not in seen]
            else:
                found.append(requirement)
    return found


@pytest.mark.parametrize(("lock", "extra"), [("requirements.lock", "dev"), ("requirements-bench.lock", "bench")])
def test_the_lock_satisfies_pyproject(lock, extra):
    locked = pins(lock)
    for requirement in requirements(extra):
        name = canonicalize_name(requirement.name)
        assert name in locked, f"{requirement} is in pyproject.toml but not in {lock}: run `make lock`"
        assert requirement.specifier.contains(locked[name], prereleases=True), (
            f"{lock} pins {name} {locked[name]}, outside pyproject.toml's {requirement}: run `make lock`"
        )


def test_the_two_locks_agree_on_what_they_share():
    dev, bench = pins("requirements.lock"), pins("requirements-bench.lock")
    differ = {name: (dev[name], bench[name]) for name in dev.keys() & bench.keys() if dev[name] != bench[name]}
    assert not differ, f"the locks disagree (test, bench): {differ}"


def test_this_environment_is_the_lock():
    """Run from a venv that `make` built: every locked package at its locked version."""
    wrong = {}
    for name, pinned in pins("requirements.lock").items():
        try:
            installed = version(name)
        except PackageNotFoundError:
            installed = None
        if installed != pinned:
            wrong[name] = (pinned, installed)
    assert not wrong, f"installed packages differ from requirements.lock (locked, installed): {wrong}"


def test_the_readme_commands_install_only_from_the_lock():
    readme = (ROOT / "README.md").read_text()
    setup = readme.split("## Set-up", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    assert [line.split("#")[0].strip() for line in setup.strip().splitlines()] == ["make train", "make test"]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert ci[-2:] == ["make test", "make test-slow"], "CI runs the README's test command and the slow tests"

    def recipe(target: str) -> list[str]:  # what make would run on a fresh machine, without running it
        dry = subprocess.run(["make", "-n", "-B", target], cwd=ROOT, capture_output=True, text=True, check=True)
        return [line for line in dry.stdout.splitlines() if "pip install" in line or "pip check" in line or line.startswith("sed ")]

    for target, lock in ((".venv/.installed", "requirements.lock"), (".venv-bench/.installed", "requirements-bench.lock")):
        venv = target.split("/")[0]
        extract, backend, installs, check, project = recipe(target)
        # The lock's setuptools first, alone: the lock's sdists are then built with it, without
        # build isolation, which would fetch the newest setuptools from the index.
        command, written = extract.split(" > ")
        assert written == f"{venv}/build-backend.txt" and f" {lock}" in command
        extracted = subprocess.run(command, shell=True, cwd=ROOT, capture_output=True, text=True, check=True).stdout
        assert extracted.startswith(f"setuptools=={pins(lock)['setuptools']} ") and extracted.count("--hash=sha256:") >= 1
        assert all(line.startswith(("setuptools==", "    --hash=")) for line in extracted.splitlines()), extracted
        assert f"--require-hashes --no-deps -r {written}" in backend
        # --no-deps: pip installs the lock's files and resolves nothing, so a release cannot enter
        # (pip 23.2 let google-api-core 2.46.2 in through the [grpc] extra of a locked package);
        # pip check then fails the set-up if the lock misses a dependency.
        assert f"--require-hashes --no-deps --no-build-isolation -r {lock}" in installs
        assert check.endswith("pip check")
        assert "--no-deps --no-build-isolation -e ." in project
    for target in ("train", "test", "test-slow"):
        assert recipe(target) == recipe(".venv/.installed")
