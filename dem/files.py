"""Atomic writes for the run folders, through the project's one helper
(:func:`labkit.atomic.atomic_path`: a temporary file beside the target, flushed to disk, then
``os.replace``; the umask applied by the kernel, never swapped)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from labkit.atomic import atomic_path

__all__ = ["atomic_savez", "atomic_json", "atomic_write_text"]


def _atomic(path, write):
    path = Path(path)
    with atomic_path(path) as tmp:
        write(tmp)
    return path


def atomic_savez(path, **arrays) -> Path:
    """``np.savez`` to ``path`` atomically."""
    def write(tmp):
        with open(tmp, "wb") as fh:  # (a handle: np.savez appends .npz to a bare name)
            np.savez(fh, **arrays)
    return _atomic(path, write)


def atomic_json(path, doc) -> Path:
    """JSON (numpy scalars as floats) to ``path`` atomically."""
    def write(tmp):
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=2, default=float)
    return _atomic(path, write)


def atomic_write_text(path, text: str) -> Path:
    """A text file at ``path`` atomically."""
    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return _atomic(path, write)
