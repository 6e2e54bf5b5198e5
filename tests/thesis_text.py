"""The text of the thesis, where this checkout has it beside it (shared/reference/thesis.txt),
for the tests that check the transcribed numbers of each chapter against it."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def thesis_lines() -> list[str]:
    """The thesis's lines; skips the calling test where the text is not here."""
    for candidate in (ROOT / "shared/reference/thesis.txt", ROOT.parent / "shared/reference/thesis.txt"):
        if candidate.exists():
            return candidate.read_text().splitlines()
    pytest.skip("thesis.txt not found")


def printed_rows(lines: list[str], caption: str) -> list[list[str]]:
    """The fields of the markdown rows just above the line that starts with `caption`, the
    header and the separator left out."""
    end = next(i for i, line in enumerate(lines) if line.startswith(caption))
    while not lines[end - 1].startswith("|"):
        end -= 1
    start = end
    while lines[start - 1].startswith("|"):
        start -= 1
    return [[f.strip() for f in line.strip().strip("|").split("|")] for line in lines[start + 2 : end]]


def parse_cell(text: str) -> tuple[float, float | None] | None:
    """A printed cell, "mean ± std", "mean ± (std)" or "$mean \\pm (std)$", as (mean, std);
    (mean, None) for a bare number, None for NA."""
    if "NA" in text:
        return None
    text = text.replace("$", "").replace("\\pm", "±").replace("(", "").replace(")", "")
    parts = [float(p) for p in text.split("±")]
    return (parts[0], parts[1] if len(parts) == 2 else None)
