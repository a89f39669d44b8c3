"""Where the friction pass waits: its cost per contact on the whole paper bed against the same
rows when their data sit in the core's own cache, beside the frictionless pass.

The state: the paper bed of benchmarks/dem_throughput.py (cached there) with the 1 g projectile
at 40 m/s, after its 200 warm-up steps with friction (mu = 0.5), on 1 thread. Timed on that one
state, best of ``--repeats`` calls each (a call does not change what the next one computes: the
springs it writes are what the next reads, with the same contacts):

- the friction pass as the engine runs it (_pair_forces_half_friction: blocks of contacts,
  with software prefetch), the same without prefetch, its row-by-row reference
  (_pair_forces_half_friction_rows) and the frictionless pass on the same half list
  (_pair_forces_half, without the walls and kick), one call of each a round, side by side;
  the prefetch's gain is the ratio round by round;
- "in cache" (without prefetch): the rows of one layer of cells (the middle chunk: ~1,000 rows, their data ~0.3 MB,
  inside a core's L2) done over and over by the blocked row kernel, and the same for all rows in
  memory order (one sweep over the bed, ~15 MB): per contact in each case. The ratio is what the
  pass loses to memory.

- "arithmetic alone": _block_contacts, the vectorised loop of the blocked pass, over and over
  on one block of the bed's own contacts (gathered by the pass itself), in cache: what the
  pass's arithmetic costs per contact without its scan, gather and scatter;
- "C row loop": the same pass written as a straightforward C loop (benchmarks/
  friction_pass_ref.c: one loop over a row's entries with a branch per entry, as a pair style
  of a C/C++ DEM code is written), built here with ``cc -O3 -march=native -ffp-contract=off``
  and called through ctypes on the same arrays; its forces, torques and springs are checked
  bit for bit against the numba row-by-row reference before it is timed. Skipped, and said so,
  where no C compiler is found.

- "whole steps": the benchmark's hooke+friction run itself (its 200 warm-up steps, then
  ``--steps`` timed), with and without prefetch, on 1 and 2 threads, alternating, for
  ``--step-rounds`` rounds: what prefetch gains in the step, walls, rebuilds and kicks included;
- "step parts": where one such run's step goes (each kernel the step calls timed from Python
  around its call: the friction pass, the walls, the kicks and drift, the list rebuilds, the
  rest), 1 and 2 threads.

Writes reports/benchmarks/friction_pass.json (with the CPU model).

    python benchmarks/friction_pass.py [--repeats 15] [--step-rounds 3] [--steps 1000]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.dem_throughput import impact_start, make_bed  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.engine import run_with_probes  # noqa: E402

#: the compiler flags of the C row loop: optimised for this CPU, no fused multiply-adds (numba
#: does not contract without fastmath: the same roundings, so the same results)
C_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-shared", "-fPIC")


@njit(cache=True)
def _rows_over_and_over(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                        mu, dt, hist, valid, f, tq, maxov, i0, i1, reps, cap):
    """Rows i0..i1-1 of the blocked friction kernel, ``reps`` times (dry)."""
    G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = K._block_scratch(cap)  # the pass's own
    for _ in range(reps):
        K._half_rows_friction_blocked(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn,
                                      estar, kt_ratio, mu, dt, hist, valid, f, tq, maxov, i0,
                                      i1, G, P, J, GB, PB, JB, RI, RE, REB, buf, geo, 0.0, 0.0,
                                      0.0, False, i1, False)


@njit(cache=True)
def _contacts_over_and_over(G, nc, law, kn, estar, kt_ratio, mu, dt, reps):
    """_block_contacts on one gathered block, ``reps`` times (its inputs are not written)."""
    for _ in range(reps):
        K._block_contacts(G, nc, law, kn, estar, kt_ratio, mu, dt, 0.0, 0.0)


def _c_row_loop(work: Path):
    """benchmarks/friction_pass_ref.c built with the C compiler found (``cc``, ``gcc`` or
    ``clang``) and loaded: (function, compiler command), or (None, reason)."""
    cc = next((c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
    if cc is None:
        return None, "no C compiler (cc, gcc, clang) on PATH"
    lib = work / "friction_pass_ref.so"
    cmd = [cc, *C_FLAGS, "-o", str(lib), str(ROOT / "benchmarks" / "friction_pass_ref.c"), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        return None, f"{' '.join(cmd)} failed: {done.stderr.strip()[:300]}"
    fn = ctypes.CDLL(str(lib)).friction_pass
    fn.restype = None
    fn.argtypes = ([ctypes.c_int64] + [ctypes.c_void_p] * 8 + [ctypes.c_double] * 4
                   + [ctypes.c_void_p] * 2 + [ctypes.c_int64] + [ctypes.c_void_p] * 5)
    return fn, " ".join([cc, *C_FLAGS])


def _best(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts), float(np.median(ts))


def _alternating(fns, repeats):
    """Each of ``fns`` (name -> call) once a round, ``repeats`` rounds after one warm-up
    call each: {name: per-round times [s]} (side by side: a slow minute of the machine
    slows them all)."""
    for fn in fns.values():
        fn()
    ts = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            ts[name].append(time.perf_counter() - t)
    return {name: np.array(t) for name, t in ts.items()}


def _whole_steps(bed, rounds, steps):
    """Particle-steps per second [M/s] of hooke+friction runs from the start, prefetch on
    and off, 1 and 2 threads, one run of each a round: {(threads, prefetch): rates}."""
    rates = {}
    for rnd in range(rounds + 1):  # round 0 compiles and warms up
        for threads in (1, 2):
            for prefetch in (True, False):
                numba.set_num_threads(threads)
                _, sim, pos, zs = impact_start(bed, 32768, "hooke+friction", threads)
                sim.prefetch = prefetch
                run_with_probes(sim, 200, pos[:2], zs)
                wall = run_with_probes(sim, steps, pos[:2], zs)[0]["wall_s"]
                if rnd:
                    rates.setdefault((threads, prefetch), []).append(
                        sim.state.n * steps / wall / 1e6)
    numba.set_num_threads(1)
    return {k: np.array(v) for k, v in rates.items()}


#: the kernels of a hooke+friction step, timed by _step_parts: part -> names in dem.kernels
STEP_PARTS = {"friction pass": ("_pair_forces_half_friction",),
              "walls": ("_wall_forces_friction",),
              "kicks and drift": ("_kick", "_kick_rot", "_kick_drift", "_kick_rot_drift")}


def _step_parts(bed, threads, steps):
    """ms per step of each part of a hooke+friction run (200 warm-up steps, then ``steps``
    timed), each kernel timed around its call (dem.kernels' functions wrapped for the run,
    restored after it), list rebuilds (Simulation.rebuild) included; "rest": the step's time
    not in any of them (the probes' bookkeeping, checks, Python)."""
    from dem import simulation as S

    numba.set_num_threads(threads)
    spent = dict.fromkeys([*STEP_PARTS, "rebuilds"], 0.0)
    saved = []

    def timed(owner, name, part):
        fn = getattr(owner, name)
        saved.append((owner, name, fn))

        def call(*args, **kw):
            t = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                spent[part] += time.perf_counter() - t
        setattr(owner, name, call)

    _, sim, pos, zs = impact_start(bed, 32768, "hooke+friction", threads)
    run_with_probes(sim, 200, pos[:2], zs)
    try:
        for part, names in STEP_PARTS.items():
            for name in names:
                if hasattr(K, name):
                    timed(K, name, part)
        timed(S.Simulation, "rebuild", "rebuilds")
        wall = run_with_probes(sim, steps, pos[:2], zs)[0]["wall_s"]
    finally:
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)
    numba.set_num_threads(1)
    out = {part: 1e3 * t / steps for part, t in spent.items()}
    out["whole step"] = 1e3 * wall / steps
    out["rest"] = out["whole step"] - sum(1e3 * t / steps for t in spent.values())
    return out


def friction_state(count: int = 32768):
    """The state the friction benchmarks time (this one, contact_list.py, friction_scaling.py):
    the paper bed (benchmarks/dem_throughput.py, cached) with the 1 g projectile at 40 m/s,
    after its 200 warm-up steps with friction, on 1 thread. Returns (bed, sim, rows, consts):
    the bed's checkpoint, the Simulation, and the friction pass's leading arguments, the
    per-particle and per-entry arrays (x, v, w, r, inv2r, hstart, hnbr, damp, reff) and the
    constants (law, kn, estar, kt ratio, mu, dt)."""
    numba.set_num_threads(1)
    bed = make_bed(count, ROOT / "benchmarks" / ".cache")
    _, sim, pos, zs = impact_start(bed, count, "hooke+friction", 1)
    run_with_probes(sim, 200, pos[:2], zs)
    s, fr = sim.state, sim.scene.friction
    rows = (s.x, s.v, s.w, s.r, sim.inv2r, sim.hstart, sim.hnbr, sim.damp, sim.reff)
    consts = (sim.law, sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt)
    return bed, sim, rows, consts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--step-rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    bed, sim, rows, consts = friction_state()
    s, fr = sim.state, sim.scene.friction
    hist, valid = sim.hist_h.copy(), sim.hvalid.copy()
    f, tq, mo = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    common = (*rows, *consts)
    n_entries = len(sim.hnbr)
    n_contacts = int((valid & 1).sum())

    def friction_pass(kernel, *prefetch):
        return lambda: kernel(*common, sim.chunk, sim._half_groups(), sim.hcap, hist, valid, f,
                              tq, mo, 0.0, 0.0, 0.0, False, *prefetch)

    def frictionless():
        K._pair_forces_half(s.x, s.v, s.r, s.m, sim.inv2r, sim.hstart, sim.hnbr, sim.damp,
                            sim.reff, sim.law, sim.kn, sim.ce, sim.estar, sim.de, sim.chunk,
                            sim._half_groups(), sim.hcap, f, mo, False, sim.wall_cand,
                            sim.cand_chunk, sim.planes, sim.radii, sim.inv_m, sim.g, sim.drag,
                            0.0, sim.move)

    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": 1, "numba": numba.__version__,
           "particles": int(s.n), "half_list_entries": n_entries, "contacts": n_contacts,
           "repeats": a.repeats}
    passes = {"friction pass (blocks)": friction_pass(K._pair_forces_half_friction, True),
              "friction pass (blocks, no prefetch)":
                  friction_pass(K._pair_forces_half_friction, False),
              "friction pass (row by row)": friction_pass(K._pair_forces_half_friction_rows),
              "frictionless pass": frictionless}
    times = _alternating(passes, a.repeats)
    for name, ts in times.items():
        best, med = ts.min(), float(np.median(ts))
        res[name] = {"best_ms": 1e3 * best, "median_ms": 1e3 * med,
                     "ns_per_contact": 1e9 * best / n_contacts}
        print(f"{name:36s} {1e3 * best:7.3f} ms (median {1e3 * med:.3f}), "
              f"{1e9 * best / n_contacts:6.1f} ns per contact")
    gain = times["friction pass (blocks)"] / times["friction pass (blocks, no prefetch)"]
    res["prefetch_over_none"] = {"median": float(np.median(gain)), "min": float(gain.min()),
                                 "max": float(gain.max())}
    print(f"software prefetch: the pass takes {np.median(gain):.3f} of its time without "
          f"(round by round {gain.min():.3f}-{gain.max():.3f})")
    mid = (len(sim.chunk) - 1) // 2
    for name, (i0, i1) in (("one layer of cells, in cache", (sim.chunk[mid], sim.chunk[mid + 1])),
                           ("all rows in memory order", (0, s.n))):
        nc = int((valid[sim.hstart[i0]:sim.hstart[i1]] & 1).sum())
        reps = max(1, 200_000 // max(nc, 1))

        def rows(i0=i0, i1=i1, reps=reps):
            _rows_over_and_over(*common, hist, valid, f, tq, mo, i0, i1, reps, sim.hcap)

        best, med = _best(rows, max(3, a.repeats // 3))
        res[name] = {"rows": int(i1 - i0), "contacts": nc,
                     "ns_per_contact": 1e9 * best / reps / nc,
                     "ns_per_contact_median": 1e9 * med / reps / nc}
        print(f"{name:28s} {i1 - i0:6d} rows, {nc:6d} contacts: "
              f"{1e9 * best / reps / nc:6.1f} ns per contact (median {1e9 * med / reps / nc:.1f})")
    # the arithmetic alone: the first block of the middle chunk, as full as the pass makes it
    # (the most rows that its scan takes into one block; the pass's own scan and gather fill
    # G, and its inputs stay there after the call)
    scratch = K._block_scratch(sim.hcap)
    G, RI, RE = scratch[0], scratch[6], scratch[7]
    i0 = int(sim.chunk[mid])

    def one_block(i1):
        K._half_rows_friction_blocked(*common, hist.copy(), valid.copy(), f.copy(), tq.copy(),
                                      mo.copy(), i0, i1, *scratch, 0.0, 0.0, 0.0, False, i1,
                                      False)
        return RI[0] == i0  # the last block began at i0: the rows made one block

    i1 = i0 + 1
    while one_block(i1 + 1):
        i1 += 1
    one_block(i1)
    nc = int(RE[i1 - i0 - 1])
    reps = 200_000 // nc

    def arithmetic():
        _contacts_over_and_over(G, nc, sim.law, sim.kn, sim.estar, fr.tangential_stiffness_ratio,
                                fr.mu_pp, sim.dt, reps)

    best, med = _best(arithmetic, max(3, a.repeats // 3))
    res["arithmetic alone, one block in cache"] = {
        "contacts": nc, "ns_per_contact": 1e9 * best / reps / nc,
        "ns_per_contact_median": 1e9 * med / reps / nc}
    print(f"{'arithmetic alone':28s} one block of {nc} contacts: {1e9 * best / reps / nc:6.1f} ns "
          f"per contact (median {1e9 * med / reps / nc:.1f})")
    with tempfile.TemporaryDirectory() as work:
        c_pass, how = _c_row_loop(Path(work))
        if c_pass is None:
            res["C row loop"] = {"skipped": how}
            print(f"{'C row loop':28s} skipped: {how}")
        else:
            grp = np.ascontiguousarray(sim._half_groups(), np.int64)
            hc, vc = hist.copy(), valid.copy()
            fc, tc, mc = np.zeros_like(f), np.zeros_like(tq), np.zeros_like(mo)
            ptr = [a_.ctypes.data for a_ in (s.x, s.v, s.w, s.r, sim.inv2r, sim.hstart,
                                              sim.hnbr, sim.damp)]
            out = [a_.ctypes.data for a_ in (hc, vc, fc, tc, mc)]
            assert sim.law == 0 and all(a_.flags.c_contiguous for a_ in (s.x, s.v, s.w, hist))

            def c_call():
                c_pass(s.n, *ptr, sim.kn, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt,
                       sim.chunk.ctypes.data, grp.ctypes.data, grp.shape[1] - 1, *out)

            c_call()
            hr, vr = hist.copy(), valid.copy()
            fr_, tr, mr = np.zeros_like(f), np.zeros_like(tq), np.zeros_like(mo)
            K._pair_forces_half_friction_rows(*common, sim.chunk, grp, sim.hcap, hr, vr, fr_, tr,
                                              mr, 0.0, 0.0, 0.0, False)
            same = all(np.array_equal(p_, q_) for p_, q_ in
                       ((fc, fr_), (tc, tr), (mc, mr), (hc, hr), (vc, vr)))
            best, med = _best(c_call, a.repeats)
            res["C row loop"] = {"compiler": how, "same_as_numba_rows_bit_for_bit": same,
                                 "best_ms": 1e3 * best, "median_ms": 1e3 * med,
                                 "ns_per_contact": 1e9 * best / n_contacts}
            print(f"{'C row loop':28s} {1e3 * best:7.3f} ms (median {1e3 * med:.3f}), "
                  f"{1e9 * best / n_contacts:6.1f} ns per contact ({how}; results "
                  f"{'the same as' if same else 'NOT the same as'} the numba rows' bit for bit)")
    if a.step_rounds > 0:
        rates = _whole_steps(bed, a.step_rounds, a.steps)
        res["whole steps"] = {"steps": a.steps, "rounds": a.step_rounds}
        for threads in (1, 2):
            on, off = rates[(threads, True)], rates[(threads, False)]
            gain = on / off
            res["whole steps"][f"{threads} threads"] = {
                "prefetch_M_per_s": on.tolist(), "no_prefetch_M_per_s": off.tolist(),
                "rate_ratio_median": float(np.median(gain)), "rate_ratio_min": float(gain.min()),
                "rate_ratio_max": float(gain.max())}
            print(f"whole steps, {threads} thread(s): {on.max():.2f} M particle-steps/s with "
                  f"prefetch (median {np.median(on):.2f}), {off.max():.2f} without (median "
                  f"{np.median(off):.2f}); rate with / without, round by round: median "
                  f"{np.median(gain):.3f} ({gain.min():.3f}-{gain.max():.3f})")
    if a.step_rounds > 0:
        res["step parts [ms per step]"] = {}
        for threads in (1, 2):
            parts = _step_parts(bed, threads, a.steps)
            res["step parts [ms per step]"][f"{threads} threads"] = parts
            print(f"step parts, {threads} thread(s), ms per step: "
                  + ", ".join(f"{k} {v:.3f}" for k, v in parts.items()))
    lost = res["all rows in memory order"]["ns_per_contact"] / \
        res["one layer of cells, in cache"]["ns_per_contact"]
    res["memory_over_cache"] = lost
    print(f"on {res['cpu']}: the whole bed costs {lost:.2f}x per contact what rows in cache do")
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "friction_pass.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=1))
    tmp.replace(path)
    print(f"written: {path}")


if __name__ == "__main__":
    main()
