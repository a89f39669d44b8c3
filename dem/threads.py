"""How many threads a run uses: never more than the CPUs this process may run on, one for small
scenes, and, when the machine is shared, whatever is fastest now.

A step opens several numba parallel regions, and each region waits for its slowest thread. On a
2-core machine beside one CPU-bound process the second thread gets its core only in the
scheduler's time slices, and a two-thread run of the paper bed's pour went 5x slower than idle
(benchmarks/contention.py), while a one-thread run hardly noticed the other process. So by
default (``threads=None``) a :class:`ThreadGovernor`

- caps the count at the CPUs in this process's affinity mask (``os.sched_getaffinity``), not
  the machine's cores;
- runs scenes below :data:`SERIAL_BELOW` particles on one thread (there two threads gained
  nothing even on an idle machine);
- otherwise starts with every available CPU (or the count the previous simulation in this
  process settled on) and, after 1, 2, 4, 8 and then every :data:`PROBE_EVERY_S` s of wall
  time, times one block of steps with another count between two blocks with the current one;
  it switches when the other count is faster by :data:`SWITCH_MARGIN` in two probes in a row.
  Results do not depend on the thread count (the kernels sum in a fixed order), so switching
  changes the speed only.

An explicit ``threads=N`` is used as given (a benchmark, a Dask worker's single thread).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numba

__all__ = ["available_cpus", "ThreadGovernor", "SERIAL_BELOW", "PROBE_EVERY_S", "FIRST_PROBE_S",
           "SWITCH_MARGIN", "BLOCK_S"]

#: Scenes with fewer particles run on one thread. benchmarks/contention.py, size sweep on an idle
#: 2-core machine (dense lattice, linear spring; with friction alike): 2 threads against 1 is
#: 0.83x at 216 particles, 1.02x at 512, 1.11x at 1,000, 1.18x at 2,197, 1.75x at 4,096.
SERIAL_BELOW = 1000
#: Wall time between probes of the other thread count [s]: the first after FIRST_PROBE_S, then
#: twice as long each time, up to PROBE_EVERY_S (1, 2, 4, 8, 10, 10, ... s), so that a probe
#: that fell on a noisy block is soon repeated, and a long run pays ~1 % for probing.
PROBE_EVERY_S = 10.0
FIRST_PROBE_S = 1.0
#: A new simulation starts with the count the last one in this process settled on, if that was
#: decided less than this long ago [s] (a pour's stages follow each other).
REMEMBER_S = 60.0
_LAST = {"count": None, "at": -1e300}
#: Wall time of one timed block [s] (a probe costs one block at the other count).
BLOCK_S = 0.1
#: The other count must be this much faster, in two probes in a row, to be taken [-] (a
#: pour's cost per step drifts by ~10 % between blocks; contention changes it 2-5x).
SWITCH_MARGIN = 0.15


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), for benchmarks and reports: machines differ."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask), at most numba's thread pool."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        n = os.cpu_count() or 1
    return max(1, min(n, numba.config.NUMBA_NUM_THREADS))


class ThreadGovernor:
    """The thread count of one simulation (see the module docstring).

    Parameters
    ----------
    threads : int or None
        A fixed count, or None for the adaptive policy.
    n_particles : int
        Scene size (below :data:`SERIAL_BELOW`: one thread).
    """

    def __init__(self, threads: int | None, n_particles: int):
        self.max = available_cpus()
        self.n_particles = int(n_particles)
        if threads is not None:
            self.mode = "fixed"
            self.current = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
        elif self.max == 1 or n_particles < SERIAL_BELOW:
            self.mode = "serial"
            self.current = 1
        else:
            self.mode = "auto"
            recent = time.perf_counter() - _LAST["at"] < REMEMBER_S
            self.current = _LAST["count"] if recent and _LAST["count"] else self.max
        self.options = sorted({1, max(1, self.max // 2), self.max})
        self.block_steps = 32
        self.steps_at = {}  # threads -> steps run with it
        self.switches = 0
        self.probes = []  # (time [s], home, candidate, s/step home before, probe, home after)
        self._interval = FIRST_PROBE_S
        self._next_probe = time.perf_counter() + FIRST_PROBE_S
        self._phase = None  # None, or (stage, candidate, rate of the first block)
        self._t0 = None
        self._k0 = 0
        self.apply()

    def apply(self):
        numba.set_num_threads(self.current)

    def describe(self) -> dict:
        return {"mode": self.mode, "available_cpus": self.max, "current": self.current,
                "steps_at": {str(k): v for k, v in sorted(self.steps_at.items())},
                "switches": self.switches, "probes": self.probes[-10:]}

    # -- the adaptive loop -------------------------------------------------------------
    def start_block(self, step: int):
        self._t0 = time.perf_counter()
        self._k0 = step

    def end_block(self, step: int, final: bool = False) -> bool:
        """Account for the steps since :meth:`start_block` and, after a full block of the
        adaptive policy, decide the count of the next one. ``final``: the run ends here (a
        partial block: only counted)."""
        steps = step - self._k0
        self.steps_at[self.current] = self.steps_at.get(self.current, 0) + steps
        if self.mode != "auto" or final or steps <= 0:
            return True
        now = time.perf_counter()
        wall = now - self._t0
        rate = wall / max(steps, 1)
        # blocks of about BLOCK_S
        self.block_steps = int(min(4096, max(8, BLOCK_S / max(rate, 1e-9))))
        ph = self._phase
        if ph is None:
            if now >= self._next_probe and len(self.options) > 1:
                others = [t for t in self.options if t != self.current]
                cand = others[self.switches % len(others)]
                self._phase = {"stage": "probe", "home": self.current, "cand": cand,
                               "before": rate}
                self.current = cand
                self.apply()
            return True
        if ph["stage"] == "probe":  # the block just ended ran the candidate
            ph.update(stage="return", probe=rate)
            self.current = ph["home"]
            self.apply()
            return True
        # back home: compare the probe with the mean of the blocks before and after it
        home_rate = 0.5 * (ph["before"] + rate)
        faster = ph["probe"] < (1.0 - SWITCH_MARGIN) * home_rate
        self.probes.append((round(now, 3), ph["home"], ph["cand"], ph["before"], ph["probe"], rate))
        if faster and ph.get("confirm"):
            self.current = ph["cand"]
            self.switches += 1
            self.apply()
        _LAST.update(count=self.current, at=now)
        if faster and not ph.get("confirm"):  # probe again at once, to confirm
            self._phase = {"stage": "probe", "home": self.current, "cand": ph["cand"],
                           "before": rate, "confirm": True}
            self.current = ph["cand"]
            self.apply()
            return True
        self._phase = None
        self._interval = min(2.0 * self._interval, PROBE_EVERY_S)
        self._next_probe = now + self._interval
        return True
