"""Atomic writes for the run folders: a temporary file beside the target, then ``os.replace``."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_savez", "atomic_json", "atomic_write_text"]


def _atomic(path, suffix, write):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=suffix)
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes it private; a written file is not
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def atomic_savez(path, **arrays) -> Path:
    """``np.savez`` to ``path`` atomically."""
    return _atomic(path, ".npz", lambda tmp: np.savez(tmp, **arrays))


def atomic_json(path, doc) -> Path:
    """JSON (numpy scalars as floats) to ``path`` atomically."""
    def write(tmp):
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=2, default=float)
    return _atomic(path, ".json", write)


def atomic_write_text(path, text: str) -> Path:
    """A text file at ``path`` atomically."""
    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return _atomic(path, Path(path).suffix or ".txt", write)
