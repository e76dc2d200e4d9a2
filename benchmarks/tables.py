"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

from pathlib import Path

import pandas as pd


def merge_sizes(table: pd.DataFrame, previous: Path, same: dict | None = None) -> pd.DataFrame:
    """``table`` plus the rows of an earlier ``previous`` CSV for cell sizes not measured now.

    A size measured again replaces its old row; ``same`` (column -> value) keeps only old rows
    measured with the same setting (e.g. the chunk length).
    """
    if not previous.exists():
        return table
    old = pd.read_csv(previous)
    keep = ~old["grains"].isin(table["grains"])
    for column, value in (same or {}).items():
        keep &= old[column] == value
    return pd.concat([old[keep], table]).sort_values("grains").reset_index(drop=True)


def markdown_rows(table: pd.DataFrame, columns: list[str] | None = None, digits: int = 3) -> list[str]:
    """A Markdown table (header, rule, one line per row); floats to ``digits`` significant digits."""
    columns = list(table.columns) if columns is None else columns
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for _, r in table[columns].iterrows():
        lines.append("| " + " | ".join(f"{r[c]:.{digits}g}" if isinstance(r[c], float) else str(r[c])
                                       for c in columns) + " |")
    return lines
