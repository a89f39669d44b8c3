"""The contact list of issue 26 (design B of benchmarks/contact_list.py) kept up over a run,
checked against the engine at every step and timed beside its pass.

contact_list.py measures design B on one state. Here it is kept up as the design says, over a
run of the paper bed's impact (the state of benchmarks/friction_pass.py, 1 thread, dry
hooke+friction): at each rebuild the contact list is compacted from the springs the engine
has carried by particle id onto the new half list (the entries holding one, with their
damping and R*); at each step the half list's touch scan finds the pairs that touch, those
not in the list are appended with a zero spring, and the blocked contact-list pass computes
every pair force from the list with the list's own springs (a pair no longer touching gets no
force and its spring is zeroed; it stays in the list until the next rebuild). The engine's
friction pass is wrapped so that the design runs on exactly the state and half list the
engine's pass sees, before it, into forces and torques of its own; after it, the engine's
springs at the listed entries and its pair forces and torques (the pass overwrites f and tq)
are compared with the design's. Each step also times both, side by side (the design: scan, appends and pass).

    python benchmarks/contact_list_steps.py [--steps 600]

Prints the largest differences over the run (relative to the largest value), the contacts
appended between rebuilds, and the design's time over the engine's pass, step by step;
writes reports/benchmarks/contact_list_steps.json (with the CPU model). Bridges (cohesion)
are not in it: this is the dry bed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.contact_list import _contact_blocks  # noqa: E402
from benchmarks.friction_pass import friction_state  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.kernels import friction as KF  # noqa: E402
from labkit.atomic import atomic_write_text  # noqa: E402


@njit(cache=True)
def _scan_append(x, r, hstart, hnbr, damp_h, reff_h, slot, n, entry, ci, cj, hist, damp, reff):
    """The half list's touch scan, appending each touching pair not yet in the list (a zero
    spring) at n onward; returns the new length, or -1 where the capacity ran out first (the
    list is then left as it was up to the old n)."""
    n0 = n
    for i in range(x.shape[0]):
        for p in range(hstart[i], hstart[i + 1]):
            if slot[p] >= 0:
                continue
            j = hnbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            rs = r[i] + r[j]
            if d0 * d0 + d1 * d1 + d2 * d2 < rs * rs:
                if n == entry.shape[0]:
                    for q in range(n0, n):
                        slot[entry[q]] = -1
                    return -1
                slot[p] = n
                entry[n] = p
                ci[n] = i
                cj[n] = j
                hist[n, 0] = 0.0
                hist[n, 1] = 0.0
                hist[n, 2] = 0.0
                damp[n] = damp_h[p]
                reff[n] = reff_h[p]
                n += 1
    return n


class DesignB:
    """The contact list: (i, j) per contact, its spring, damping constant and R* (arrays with
    room to grow, the first ``n`` rows in use), and the slot of each half-list entry in it
    (-1: none)."""

    def __init__(self, sim):
        self.sim = sim
        self.G = np.empty(KF._NFIELD * KF._BLOCK)
        self.compact()

    def _alloc(self, cap):
        old = getattr(self, "n", 0)
        arrays = {"entry": np.int64, "ci": np.uint32, "cj": np.uint32, "damp": np.float64,
                  "reff": np.float64}
        for name, dt in arrays.items():
            a = np.empty(cap, dt)
            if old:
                a[:old] = getattr(self, name)[:old]
            setattr(self, name, a)
        h = np.empty((cap, 3))
        if old:
            h[:old] = self.hist[:old]
        self.hist = h

    def compact(self):
        sim = self.sim
        # the entries holding a spring (after a rebuild every entry is marked valid, zero
        # where there is none: a zero spring is no contact; touching ones come by the scan)
        p = np.flatnonzero(((sim.hvalid & KF._SPRING) != 0) & np.any(sim.hist_h != 0, axis=1))
        rows = np.repeat(np.arange(sim.state.n, dtype=np.uint32), np.diff(sim.hstart))
        self.n = 0
        self._alloc(int(1.25 * len(p)) + 1024)
        n = len(p)
        self.entry[:n] = p
        self.ci[:n], self.cj[:n] = rows[p], sim.hnbr[p]
        self.hist[:n] = sim.hist_h[p]
        self.damp[:n], self.reff[:n] = sim.damp[p], sim.reff[p]
        self.n = n
        self.slot = np.full(len(sim.hnbr), -1, np.int64)
        self.slot[p] = np.arange(n)

    def step(self, f, tq, mo):
        """The design's step: the scan with its appends, the list's pass. Returns the number
        appended."""
        sim, s = self.sim, self.sim.state
        while True:
            n = _scan_append(s.x, s.r, sim.hstart, sim.hnbr, sim.damp, sim.reff, self.slot,
                             self.n, self.entry, self.ci, self.cj, self.hist, self.damp,
                             self.reff)
            if n >= 0:
                break
            self._alloc(2 * len(self.entry))  # rare: room for twice as many
        appended, self.n = n - self.n, n
        fr = sim.scene.friction
        _contact_blocks(s.x, s.v, s.w, s.r, sim.inv2r, self.ci[:n], self.cj[:n], self.hist[:n],
                        self.damp[:n], self.reff[:n], sim.law, sim.kn, sim.estar,
                        fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt, f, tq, mo, self.G)
        return appended


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    _, sim, _, _ = friction_state()
    design = DesignB(sim)
    real = K._pair_forces_half_friction
    log = {"force": [], "torque": [], "spring": [], "appended": [], "t_engine": [],
           "t_design": [], "contacts": [], "rebuilt": []}
    rebuilds = [sim.n_rebuilds]

    def wrapped(*args):
        hist, valid, f, tq = args[18], args[19], args[20], args[21]
        rebuilt = sim.n_rebuilds != rebuilds[0]
        if rebuilt:  # the engine carried the springs by id onto its new half list
            rebuilds[0] = sim.n_rebuilds
            design.compact()
        fd, td, md = np.zeros_like(f), np.zeros_like(tq), np.zeros(len(f))
        t0 = time.perf_counter()
        appended = design.step(fd, td, md)
        t1 = time.perf_counter()
        t2 = time.perf_counter()
        real(*args)  # overwrites f and tq with the pair forces and torques
        t3 = time.perf_counter()
        df, dt_ = f, tq
        log["force"].append(float(np.abs(df - fd).max() / np.abs(df).max()))
        log["torque"].append(float(np.abs(dt_ - td).max() / np.abs(dt_).max()))
        ent = design.entry[:design.n]
        he = hist[ent] * ((valid[ent] & KF._SPRING) != 0)[:, None]
        log["spring"].append(float(np.abs(he - design.hist[:design.n]).max()
                                   / np.abs(he).max()))
        log["appended"].append(appended)
        log["contacts"].append(design.n)
        log["rebuilt"].append(bool(rebuilt))
        log["t_design"].append(t1 - t0)
        log["t_engine"].append(t3 - t2)

    K._pair_forces_half_friction = wrapped
    try:
        sim.run(1)  # compile the wrapper's path once
        for k in log:
            log[k].clear()
        t = time.perf_counter()
        sim.run(a.steps)
        wall = time.perf_counter() - t
    finally:
        K._pair_forces_half_friction = real
    ratio = np.array(log["t_design"]) / np.array(log["t_engine"])
    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": 1, "numba": numba.__version__,
           "particles": int(sim.state.n), "steps": a.steps, "wall_s": wall,
           "rebuilds": int(sum(log["rebuilt"])),
           "appended_between_rebuilds": int(sum(log["appended"])),
           "largest_rel_difference": {"forces": max(log["force"]), "torques": max(log["torque"]),
                                      "springs": max(log["spring"])},
           "contacts_in_list": [min(log["contacts"]), max(log["contacts"])],
           "design_over_engine_pass": {"median": float(np.median(ratio)),
                                       "p10": float(np.percentile(ratio, 10)),
                                       "p90": float(np.percentile(ratio, 90))},
           "engine_pass_ms_median": 1e3 * float(np.median(log["t_engine"])),
           "design_ms_median": 1e3 * float(np.median(log["t_design"]))}
    print(f"{a.steps} steps, {res['rebuilds']} rebuilds, {res['appended_between_rebuilds']} "
          f"contacts appended between them; list {res['contacts_in_list'][0]}-"
          f"{res['contacts_in_list'][1]} entries")
    print("largest differences from the engine over the run (relative to the largest): "
          + ", ".join(f"{k} {v:.2e}" for k, v in res["largest_rel_difference"].items()))
    print(f"design (scan, appends, list pass) over the engine's pass, step by step: median "
          f"{res['design_over_engine_pass']['median']:.3f} (10-90 %: "
          f"{res['design_over_engine_pass']['p10']:.3f}-{res['design_over_engine_pass']['p90']:.3f}"
          f"); engine {res['engine_pass_ms_median']:.3f} ms, design {res['design_ms_median']:.3f} ms")
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "contact_list_steps.json"
    atomic_write_text(path, json.dumps(res, indent=1) + "\n")
    print(f"written: {path}")
    return res


if __name__ == "__main__":
    main()
