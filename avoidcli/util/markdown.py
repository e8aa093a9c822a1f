"""Markdown tables, as every report and generated block of avoid writes them."""

from __future__ import annotations


def md_table(columns: list[str], rows: list[list]) -> str:
    """A markdown table, and the blank line after it."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]) + "\n"
