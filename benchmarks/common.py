"""What both benchmarks share: the machine's description, and writing the results."""

from __future__ import annotations

import time
from pathlib import Path

import jax

from marljax.report import machine

__all__ = ["best_time", "machine", "quote_in_readme", "versions", "write_results"]

README = Path(__file__).parent.parent / "README.md"


def versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    found = []
    for package in ("jax", "jaxlib", "flax", "optax", "flashbax", "jaxmarl", "vmas", "torch", "benchmarl", "torchrl", "mpe2"):
        try:
            found.append(f"{package} {version(package)}")
        except PackageNotFoundError:
            pass
    return ", ".join(found)


def best_time(fn, *args, repeats: int = 50) -> float:
    """The best wall time of `repeats` calls of `fn(*args)`, after a first call that compiles."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return min(times)


def write_results(path: Path, lines: list[str]) -> None:
    """The results file, and the same lines on the terminal."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def quote_in_readme(marker: str, block: list[str]) -> None:
    """Rewrites what stands between README.md's `<!-- marker -->` and `<!-- /marker -->`."""
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->"
    text = README.read_text()
    if start in text and end in text:
        head, rest = text.split(start, 1)
        README.write_text(head + start + "\n".join(block) + "\n" + end + rest.split(end, 1)[1])
