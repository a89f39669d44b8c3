"""Where the friction pass waits: its cost per contact on the whole paper bed against the same
rows when their data sit in the core's own cache, beside the frictionless pass.

The state: the paper bed of benchmarks/dem_throughput.py (cached there) with the 1 g projectile
at 40 m/s, after its 200 warm-up steps with friction (mu = 0.5), on 1 thread. Timed on that one
state, best of ``--repeats`` calls each (a call does not change what the next one computes: the
springs it writes are what the next reads, with the same contacts):

- the friction pass as the engine runs it (_pair_forces_half_friction: blocks of contacts), its
  row-by-row reference (_pair_forces_half_friction_rows) and the frictionless pass on the same
  half list (_pair_forces_half, without the walls and kick);
- "in cache": the rows of one layer of cells (the middle chunk: ~1,000 rows, their data ~0.3 MB,
  inside a core's L2) done over and over by the blocked row kernel, and the same for all rows in
  memory order (one sweep over the bed, ~15 MB): per contact in each case. The ratio is what the
  pass loses to memory.

Writes reports/benchmarks/friction_pass.json (with the CPU model).

    python benchmarks/friction_pass.py [--repeats 15]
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

from benchmarks.dem_throughput import impact_start, make_bed  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.engine import run_with_probes  # noqa: E402


@njit(cache=True)
def _rows_over_and_over(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                        mu, dt, hist, valid, f, tq, maxov, i0, i1, reps, cap):
    """Rows i0..i1-1 of the blocked friction kernel, ``reps`` times (dry)."""
    G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = K._block_scratch(cap)  # the pass's own
    for _ in range(reps):
        K._half_rows_friction_blocked(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn,
                                      estar, kt_ratio, mu, dt, hist, valid, f, tq, maxov, i0,
                                      i1, G, P, J, GB, PB, JB, RI, RE, REB, buf, geo, 0.0, 0.0,
                                      0.0, False)


def _best(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts), float(np.median(ts))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    bed = make_bed(32768, ROOT / "benchmarks" / ".cache")
    _, sim, pos, zs = impact_start(bed, 32768, "hooke+friction", 1)
    run_with_probes(sim, 200, pos[:2], zs)
    s, fr = sim.state, sim.scene.friction
    hist, valid = sim.hist_h.copy(), sim.hvalid.copy()
    f, tq, mo = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    common = (s.x, s.v, s.w, s.r, sim.inv2r, sim.hstart, sim.hnbr, sim.damp, sim.reff, sim.law,
              sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt)
    n_entries = len(sim.hnbr)
    n_contacts = int((valid & 1).sum())

    def friction_pass(kernel):
        return lambda: kernel(*common, sim.chunk, sim._half_groups(), sim.hcap, hist, valid, f,
                              tq, mo, 0.0, 0.0, 0.0, False)

    def frictionless():
        K._pair_forces_half(s.x, s.v, s.r, s.m, sim.inv2r, sim.hstart, sim.hnbr, sim.damp,
                            sim.reff, sim.law, sim.kn, sim.ce, sim.estar, sim.de, sim.chunk,
                            sim._half_groups(), sim.hcap, f, mo, False, sim.wall_cand,
                            sim.cand_chunk, sim.planes, sim.radii, sim.inv_m, sim.g, sim.drag,
                            0.0, sim.move)

    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": 1, "numba": numba.__version__,
           "particles": int(s.n), "half_list_entries": n_entries, "contacts": n_contacts,
           "repeats": a.repeats}
    for name, fn in (("friction pass (blocks)", friction_pass(K._pair_forces_half_friction)),
                     ("friction pass (row by row)",
                      friction_pass(K._pair_forces_half_friction_rows)),
                     ("frictionless pass", frictionless)):
        best, med = _best(fn, a.repeats)
        res[name] = {"best_ms": 1e3 * best, "median_ms": 1e3 * med,
                     "ns_per_contact": 1e9 * best / n_contacts}
        print(f"{name:28s} {1e3 * best:7.3f} ms (median {1e3 * med:.3f}), "
              f"{1e9 * best / n_contacts:6.1f} ns per contact")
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
