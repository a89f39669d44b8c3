"""Pool workers end with their parent (issue 37, item 7): two were alive 15 min after a
report's parent was killed."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from labkit.pool import available_cpus

CHILD = textwrap.dedent("""
    import os, sys, time
    from labkit.pool import process_pool

    def work(k):
        with open(os.path.join(sys.argv[1], f"w{os.getpid()}"), "w"):
            pass
        time.sleep(120)

    with process_pool(2) as ex:
        list(ex.map(work, range(2)))
""")


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for its reaper is gone too
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and /proc")
def test_workers_end_when_their_parent_is_killed(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)])
    try:
        t0 = time.monotonic()
        while len(list(tmp_path.iterdir())) < 2 and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        pids = [int(p.name[1:]) for p in tmp_path.iterdir()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    t0 = time.monotonic()
    while any(_alive(p) for p in pids) and time.monotonic() - t0 < 10:
        time.sleep(0.05)
    left = [p for p in pids if _alive(p)]
    for p in left:  # (do not leave them behind if the test fails)
        os.kill(p, signal.SIGKILL)
    assert not left


def test_available_cpus_follows_the_affinity_mask(monkeypatch):
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no affinity mask here")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    assert available_cpus() == 1
    from labkit.campaign import _n_workers
    assert _n_workers(None, 1000) == 1
