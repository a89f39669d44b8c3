"""Atomic writes: a temporary file in the target's folder, flushed to disk, then ``os.replace``.

A reader of an output never sees half a file, and a crash (or a power cut) leaves the old
file or the new one, never a mix (the data are flushed before the rename; a writer of many
files flushes their folder once at the end, :func:`fsync_dir`, as the report does). This is
the one helper of the project: ``dem.files`` writes through it too.

The temporary file is created with mode 0o666 and the kernel applies the process's umask to
it, as to any file ``open`` creates (``tempfile.mkstemp`` makes it private, and reading the
umask back with ``os.umask`` changes it process-wide for a moment: a thread writing a file in
that moment would get the wrong mode).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_path", "fsync_path",
           "fsync_dir"]


def fsync_path(path) -> None:
    """Flush a written file's data to disk [``fsync``]."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path) -> None:
    """Flush a folder's entries (a rename into it) to disk, where the system allows it."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # (Windows opens no folder)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _temporary_beside(path: Path) -> Path:
    """Create and return an empty, new file beside ``path`` (mode 0o666 less the umask)."""
    for _ in range(100):
        tmp = path.parent / f".{path.stem}.{secrets.token_hex(6)}{path.suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name beside {path}")  # pragma: no cover


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; when the block succeeds, flush its data to disk
    and rename it over ``path``; when it fails, remove it (``path`` is left as it was).

    For writers that want a file name (matplotlib ``savefig``, ObsPy ``Trace.write``,
    ``np.savez``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_beside(path)
    try:
        yield tmp
        fsync_path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
