"""Why the friction pass gains less than 2x on two cores: its balance, its barriers, or the machine.

The state: the paper bed of benchmarks/dem_throughput.py (cached there) with the 1 g projectile
at 40 m/s, after its 200 warm-up steps with friction (mu = 0.5), as benchmarks/friction_pass.py
has it. Timed on that one state, side by side (one call of each a round, ``--rounds`` rounds,
round-by-round medians; a call does not change what the next computes):

- "pass, 1 thread" and "pass, 2 threads": the friction pass as the engine runs it
  (dem.kernels._pair_forces_half_friction, with the engine's groups for each thread count):
  the pass's own scaling;
- "balance": each task of the 2-thread pass (a phase's group of cell layers, as
  Simulation._half_groups shares them out by list entries and contacts) run alone on one thread
  (the same blocked row kernel, the same rows, the same order). Two threads can do the pass no
  faster than the sum over its two phases of the slower task, plus zeroing the forces: the gap
  between that and half the 1-thread pass is what the shares' imbalance costs, the rest of the
  gap to the measured 2-thread pass is the threads' own cost (start, barrier, contention);
- "the machine": two independent copies of the whole state (every array copied), each swept by
  its own thread through all its rows with the same serial blocked kernel (no barrier, no shared
  data, no shared writes), against one copy swept on one thread: the throughput this machine's
  two cores give to this memory traffic with no scheme at all, the ceiling of any scheme;
- "arithmetic": the pass's vectorised arithmetic alone (dem.kernels._block_contacts over one
  block of the bed's contacts, over and over, in cache), on one and on two threads, a private
  block each: the ceiling for work that touches no memory beyond the core's own cache.

Writes reports/benchmarks/friction_scaling.json (with the CPU model and the load average at the
start: a machine doing something else scales less).

    python benchmarks/friction_scaling.py [--rounds 15]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.friction_pass import _alternating, friction_state  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.config import NJIT, NJIT_PARALLEL  # noqa: E402
from labkit.atomic import atomic_write_text  # noqa: E402


@njit(**NJIT)
def _task(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio, mu, dt, hist,
          valid, f, tq, maxov, chunk, k0, k1, phase, cap, prefetch):
    """One task of the pass: chunks 2 k + phase for k in [k0, k1), as the pass runs them."""
    G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = K._block_scratch(cap)
    for k in range(k0, k1):
        c = 2 * k + phase
        K._half_rows_friction_blocked(
            x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio, mu, dt, hist,
            valid, f, tq, maxov, chunk[c], chunk[c + 1], G, P, J, GB, PB, JB, RI, RE, REB, buf,
            geo, 0.0, 0.0, 0.0, False, chunk[min(c + 2, chunk.shape[0] - 1)], prefetch)


@njit(**NJIT)
def _zero(f, tq, maxov):
    for i in range(f.shape[0]):
        for c in range(3):
            f[i, c] = 0.0
            tq[i, c] = 0.0
        maxov[i] = 0.0


@njit(**NJIT_PARALLEL)
def _copies(xs, vs, ws, rs, inv2rs, hstarts, hnbrs, damps, reffs, law, kn, estar, kt_ratio, mu,
            dt, hists, valids, fs, tqs, maxovs, chunk, cap, prefetch):
    """Each copy t (axis 0 of every array) swept through all its rows in memory order by one
    thread: zeroing, then every chunk with the serial blocked kernel (both phases' chunks in
    order: one thread writes each copy, so no phase barrier is needed)."""
    for t in prange(xs.shape[0]):
        _zero(fs[t], tqs[t], maxovs[t])
        G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = K._block_scratch(cap)
        for c in range(chunk.shape[0] - 1):
            K._half_rows_friction_blocked(
                xs[t], vs[t], ws[t], rs[t], inv2rs[t], hstarts[t], hnbrs[t], damps[t], reffs[t],
                law, kn, estar, kt_ratio, mu, dt, hists[t], valids[t], fs[t], tqs[t], maxovs[t],
                chunk[c], chunk[c + 1], G, P, J, GB, PB, JB, RI, RE, REB, buf, geo, 0.0, 0.0,
                0.0, False, chunk[min(c + 1, chunk.shape[0] - 1)], prefetch)


@njit(**NJIT_PARALLEL)
def _arithmetic(Gs, nc, law, kn, estar, kt_ratio, mu, dt, reps):
    """_block_contacts on its own copy of one gathered block per thread, ``reps`` times."""
    for t in prange(Gs.shape[0]):
        for _ in range(reps):
            K._block_contacts(Gs[t], nc, law, kn, estar, kt_ratio, mu, dt, 0.0, 0.0)


def _stack(a, n):
    return np.ascontiguousarray(np.broadcast_to(a, (n, *a.shape)).copy())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    load = os.getloadavg()
    _, sim, rows, consts = friction_state()
    s = sim.state
    hist, valid = sim.hist_h.copy(), sim.hvalid.copy()
    f, tq, mo = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    common = (*rows, *consts)
    pf = bool(sim.prefetch)
    n_contacts = int((valid & 1).sum())
    numba.set_num_threads(2)
    groups2 = sim._half_groups().copy()
    numba.set_num_threads(1)
    groups1 = sim._half_groups().copy()

    def pass_on(threads, groups):
        def call():
            numba.set_num_threads(threads)
            K._pair_forces_half_friction(*common, sim.chunk, groups, sim.hcap, hist, valid, f,
                                         tq, mo, 0.0, 0.0, 0.0, False, pf)
            numba.set_num_threads(1)
        return call

    def task(phase, t):
        def call():
            _task(*common, hist, valid, f, tq, mo, sim.chunk, groups2[phase, t],
                  groups2[phase, t + 1], phase, sim.hcap, pf)
        return call

    copies = {}
    for n in (1, 2):
        st = [_stack(x, n) for x in rows]
        copies[n] = (st, _stack(hist, n), _stack(valid, n), _stack(f, n), _stack(tq, n),
                     _stack(mo, n))

    def copies_on(n):
        st, h, vl, ff, tt, mm = copies[n]

        def call():
            numba.set_num_threads(n)
            _copies(*st, *consts, h, vl, ff, tt, mm, sim.chunk, sim.hcap, pf)
            numba.set_num_threads(1)
        return call

    # one block of the bed's contacts, gathered by the pass itself (as friction_pass.py does)
    scratch = K._block_scratch(sim.hcap)
    G, RE = scratch[0], scratch[7]
    mid = (len(sim.chunk) - 1) // 2
    i0 = int(sim.chunk[mid])
    K._half_rows_friction_blocked(*common, hist.copy(), valid.copy(), f.copy(), tq.copy(),
                                  mo.copy(), i0, i0 + 8, *scratch, 0.0, 0.0, 0.0, False, i0 + 8,
                                  False)
    nc = int(RE[7])
    reps = max(1, 200_000 // max(nc, 1))
    Gs = {n: _stack(G, n) for n in (1, 2)}

    def arith_on(n):
        def call():
            numba.set_num_threads(n)
            _arithmetic(Gs[n], nc, *consts, reps)
            numba.set_num_threads(1)
        return call

    fns = {"pass, 1 thread": pass_on(1, groups1), "pass, 2 threads": pass_on(2, groups2),
           "zeroing": lambda: _zero(f, tq, mo)}
    for ph in range(2):
        for t in range(2):
            fns[f"task phase {ph} group {t}"] = task(ph, t)
    fns["one copy, 1 thread"] = copies_on(1)
    fns["two copies, 2 threads"] = copies_on(2)
    fns["arithmetic, 1 thread"] = arith_on(1)
    fns["arithmetic, 2 threads"] = arith_on(2)
    ts = _alternating(fns, a.rounds)
    med = {k: float(np.median(v)) for k, v in ts.items()}

    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_average_at_start": load,
           "numba": numba.__version__, "particles": int(s.n),
           "half_list_entries": int(len(sim.hnbr)), "contacts": n_contacts,
           "rounds": a.rounds, "prefetch": pf,
           "median_ms": {k: 1e3 * v for k, v in med.items()}}
    r_pass = ts["pass, 1 thread"] / ts["pass, 2 threads"]
    ideal = med["zeroing"] + sum(max(med[f"task phase {ph} group 0"],
                                     med[f"task phase {ph} group 1"]) for ph in range(2))
    tasks_sum = sum(med[f"task phase {ph} group {t}"] for ph in range(2) for t in range(2))
    r_copies = 2 * ts["one copy, 1 thread"] / ts["two copies, 2 threads"]
    r_arith = 2 * ts["arithmetic, 1 thread"] / ts["arithmetic, 2 threads"]
    res["scaling"] = {
        "pass (1-thread time / 2-thread time)": float(np.median(r_pass)),
        "pass, round-by-round range": [float(r_pass.min()), float(r_pass.max())],
        "balance bound (1-thread pass / (zeroing + slower task of each phase))":
            med["pass, 1 thread"] / ideal,
        "tasks alone, summed, over the 1-thread pass": tasks_sum / med["pass, 1 thread"],
        "machine: two copies on two threads (throughput over one copy on one)":
            float(np.median(r_copies)),
        "machine, round-by-round range": [float(r_copies.min()), float(r_copies.max())],
        "arithmetic in cache on two threads (throughput over one)": float(np.median(r_arith)),
    }
    res["share of each phase's work in its slower task"] = [
        max(med[f"task phase {ph} group 0"], med[f"task phase {ph} group 1"])
        / (med[f"task phase {ph} group 0"] + med[f"task phase {ph} group 1"]) for ph in range(2)]
    for k, v in med.items():
        print(f"{k:28s} {1e3 * v:8.3f} ms (median of {a.rounds})")
    for k, v in res["scaling"].items():
        print(f"{k}: {v if isinstance(v, list) else round(v, 3)}")
    print("slower task's share of each phase: "
          + ", ".join(f"{x:.3f}" for x in res["share of each phase's work in its slower task"]))
    print(f"on {res['cpu']}, load average at the start {load[0]:.2f}")
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "friction_scaling.json"
    atomic_write_text(path, json.dumps(res, indent=1))
    print(f"written: {path}")


if __name__ == "__main__":
    main()
