"""Provenance on ObsPy Traces: each step appends a line to ``stats.processing``."""

from __future__ import annotations

__all__ = ["record", "processing"]


def record(tr, entry: str) -> None:
    """Append ``entry`` to ``tr.stats.processing`` (created when absent), as ObsPy does."""
    if "processing" not in tr.stats:
        tr.stats.processing = []
    tr.stats.processing.append(entry)


def processing(tr) -> list[str]:
    """The processing history of a trace (empty list when none)."""
    return list(tr.stats.get("processing", []))
