"""Thesis tables 4.2 and 5.2, how each algorithm communicates, written from the code
(`Algorithm.communication` in `marljax.algorithms`) beside the thesis's cells:

    python -m experiments.communication_features   # -> experiments/results/communication_features.md

Each cell reads "ours (thesis's)". The two thesis tables disagree with each other on ST-MARL (implicit in 4.2,
explicit in 5.2) and When2Com (implicit, explicit and targeted); ours follow the
definitions in `Communication`'s docstring, one answer per algorithm for both tables.
"""

from __future__ import annotations

from pathlib import Path

from experiments.chapter4.thesis_numbers import ALGORITHM_LABELS
from marljax import algorithms
from marljax.algorithms.common import Communication

OUT = Path(__file__).resolve().parent / "results" / "communication_features.md"

LABELS = {**ALGORITHM_LABELS, "md_maddpg": "MD-MADDPG"}  # table 5.2 adds chapter 3's MD-MADDPG

#: Table 4.2, transcribed: type of communication, aggregation, graph-based, delayed.
TABLE_4_2: dict[str, tuple[str, str, str, str]] = {
    "ddpg": ("NA", "NA", "No", "NA"),
    "maddpg": ("Implicit", "Observation and action concatenation", "No", "Yes"),
    "commnet": ("Explicit", "Sharing neural-networks hidden states", "No", "No"),
    "maac": ("Implicit", "Attention", "No", "Yes"),
    "st_marl": ("Implicit", "RNN + Attention", "Yes", "No"),
    "when2com": ("Implicit", "Attention", "Yes", "No"),
    "tarmac": ("Explicit", "Attention", "No", "Yes"),
    "intention_sharing": ("Explicit", "Attention", "No", "No"),
    "cdc": ("Explicit", "Heat Kernel", "Yes", "No"),
}
#: Table 5.2, transcribed: explicit, targeted, aggregation, graph-based.
TABLE_5_2: dict[str, tuple[str, str, str, str]] = {
    "ddpg": ("NA", "NA", "NA", "No"),
    "maddpg": ("No", "NA", "Observation and action concatenation", "No"),
    "md_maddpg": ("Yes", "No", "Memory Cell", "No"),
    "cdc": ("Yes", "No", "Heat-Kernel", "Yes"),
    "maac": ("No", "NA", "Attention", "No"),
    "st_marl": ("Yes", "No", "RNN + Attention", "Yes"),
    "when2com": ("Yes", "Yes", "Attention", "Yes"),
    "tarmac": ("Yes", "No", "Attention", "No"),
    "intention_sharing": ("Yes", "No", "Attention", "No"),
}


def yes_no(value: bool | None) -> str:
    return "NA" if value is None else ("Yes" if value else "No")


def kind(c: Communication) -> str:
    return "NA" if c.explicit is None else ("Explicit" if c.explicit else "Implicit")


def table_4_2_row(c: Communication) -> tuple[str, ...]:
    return kind(c), c.aggregation or "NA", yes_no(c.graph_based), yes_no(c.delayed)


def table_5_2_row(c: Communication) -> tuple[str, ...]:
    return yes_no(c.explicit), yes_no(c.targeted), c.aggregation or "NA", yes_no(c.graph_based)


def table(title: str, header: tuple[str, ...], thesis: dict[str, tuple[str, ...]], row_of) -> str:
    lines = [f"## {title}", "", "| Algorithm | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
    for name, theirs in thesis.items():
        ours = row_of(algorithms.get(name).communication)
        cells = [f"{o} ({t})" for o, t in zip(ours, theirs)]
        lines.append(f"| {LABELS[name]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def features() -> str:
    text = (
        "# How each algorithm communicates (thesis tables 4.2 and 5.2)\n\n"
        "Written by `python -m experiments.communication_features` from `Algorithm.communication`"
        " (marljax/algorithms/__init__.py); each cell ours (the thesis's). Definitions: the docstring of"
        " `marljax.algorithms.common.Communication`. Implicit methods pass the others' information through a"
        " centralised critic in training: they send no message, so whether it is delayed does not apply here,"
        " where table 4.2 says yes for MADDPG and MAAC.\n\n"
    )
    text += table(
        "Table 4.2",
        ("Type of communication", "How information is aggregated", "Graph-based", "Delayed"),
        TABLE_4_2,
        table_4_2_row,
    )
    text += "\n" + table(
        "Table 5.2",
        ("Explicit communication", "Targeted", "How information is aggregated", "Graph-based"),
        TABLE_5_2,
        table_5_2_row,
    )
    return text


def main(out: Path = OUT) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(features())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
