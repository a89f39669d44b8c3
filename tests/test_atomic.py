"""One atomic-write helper (issue 37, item 7): labkit.atomic, used by dem.files too; the data
flushed to disk before the rename; the file's mode from the umask, without swapping it."""

import os
import stat
import threading

import numpy as np
import pytest

from labkit import atomic
from labkit.atomic import atomic_path, atomic_write_text


def test_a_written_file_gets_the_umask_mode_and_no_temporary_is_left(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_the_umask_is_never_changed_by_a_write(tmp_path, monkeypatch):
    """os.umask is process-wide: swapping it to read it races with every other thread."""
    def no_umask(*a):
        raise AssertionError("os.umask called")

    monkeypatch.setattr(os, "umask", no_umask)
    atomic_write_text(tmp_path / "a.txt", "x")
    from dem.files import atomic_json, atomic_savez
    from dem.files import atomic_write_text as dem_text
    atomic_json(tmp_path / "a.json", {"a": np.float64(1.5)})
    atomic_savez(tmp_path / "a.npz", x=np.arange(3))
    atomic_savez(tmp_path / "b.checkpoint", x=np.arange(3))  # any name: np.savez got a handle
    dem_text(tmp_path / "b", "y")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.npz", "a.txt", "b",
                                                          "b.checkpoint"]
    assert np.load(tmp_path / "b.checkpoint")["x"].tolist() == [0, 1, 2]


def test_the_data_is_flushed_before_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(atomic.os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(atomic.os, "replace",
                        lambda a, b: (events.append("replace"), real_replace(a, b)))
    atomic_write_text(tmp_path / "a.txt", "x")
    assert events[:2] == ["fsync", "replace"]


def test_a_failed_write_leaves_the_old_file(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert p.read_text() == "old" and [q.name for q in tmp_path.iterdir()] == ["a.txt"]


def test_threads_writing_at_once_each_get_their_file(tmp_path):
    def write(k):
        for j in range(20):
            atomic_write_text(tmp_path / f"f{k}.txt", f"{k}-{j}")

    threads = [threading.Thread(target=write, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(p.read_text() for p in tmp_path.iterdir()) == [f"{k}-19" for k in range(8)]
