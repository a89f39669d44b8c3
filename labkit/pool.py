"""Worker processes that end with their parent.

A ``ProcessPoolExecutor``'s workers outlive a parent killed with SIGKILL (kill -9, the
out-of-memory killer, a batch scheduler's time limit): they wait on their queue for minutes.
:func:`process_pool` gives each worker, as it starts, the kernel's parent-death signal
(Linux ``prctl(PR_SET_PDEATHSIG)``), and elsewhere a thread that watches the parent's pid.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

__all__ = ["process_pool", "available_cpus"]

#: Seconds between two looks at the parent's pid where the kernel gives no parent-death signal.
PARENT_POLL_S = 1.0
_PR_SET_PDEATHSIG = 1


def available_cpus() -> int:
    """The cores this process may run on: the affinity mask that taskset or a batch scheduler
    sets, where the system has one (``os.cpu_count`` counts the machine's)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _end_with_parent(parent_pid: int) -> None:
    """Worker initializer: die when the process that started the pool dies."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        def watch():
            while os.getppid() == parent_pid:
                time.sleep(PARENT_POLL_S)
            os._exit(1)

        threading.Thread(target=watch, name="labkit-parent-watch", daemon=True).start()


def process_pool(n_workers: int) -> ProcessPoolExecutor:
    """A pool of ``n_workers`` processes (forked where the system can) that end with this
    process."""
    ctx = multiprocessing.get_context("fork" if "fork" in
                                      multiprocessing.get_all_start_methods() else None)
    return ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_end_with_parent,
                               initargs=(os.getpid(),))
