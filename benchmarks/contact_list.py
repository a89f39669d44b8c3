"""Would a contact list pay? The design issue 26 asks for, measured before it is built.

The engine's friction pass scans the half list (every pair within reach, ~2.3 entries per
contact on the paper bed) and, in the same pass, computes the normal, tangential and torque
terms of the pairs in contact, their springs kept per half-list entry. The contact-list
design keeps the normal pass over the half list as it is (the frictionless pass) and adds a
tangential pass over a compact list of the contacts only: (i, j), spring, damping constant and
R* per contact, contiguous, in the half list's order. Its cost is the frictionless pass plus
the tangential pass; the design pays only where that sum is below the fused pass.

On the state of benchmarks/friction_pass.py (the paper bed of benchmarks/dem_throughput.py,
32,769 particles, the 1 g projectile at 40 m/s after 200 warm-up steps with friction, 1 thread),
one call of each a round, side by side:

- the engine's fused friction pass (_pair_forces_half_friction, blocks, prefetch);
- the frictionless pass over the same half list (_pair_forces_half);
- the tangential pass over the compact contact list (_tangential_pass below: geometry, normal
  force for the Coulomb cap, spring, tangential force and torques, scattered to i and j);
- the tangential pass's in-cache limit: the contacts of one layer of cells done over and over.

Checked first: frictionless + tangential forces and torques equal the fused pass's to 1e-12
of the largest, the springs to 1e-12 of theirs (the design computes the same thing).
The list's upkeep, timed since 2026-12-18 (section 4): at each rebuild the engine already
carries the springs across by particle id onto the new half list (Simulation.rebuild); the
design adds the compaction (the entries with a spring gathered into the contact list with
their damping and R*), and between rebuilds the contacts that form are found by the touch
scan timed beside the pass. Both are charged per step at the rebuild interval measured on the
same bed (the engine's own rebuild count over --steps steps of the impact).

    python benchmarks/contact_list.py [--repeats 15] [--steps 1000]

Writes reports/benchmarks/contact_list.json (with the CPU model).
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

from benchmarks.friction_pass import _alternating, friction_state  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.kernels import friction as KF  # noqa: E402
from dem.kernels.laws import _half_normal, _tangential  # noqa: E402

_hn = njit(inline="always", cache=True)(_half_normal.py_func)
_tg = njit(inline="always", cache=True)(_tangential.py_func)


@njit(cache=True)
def _tangential_pass(x, v, w, r, ci, cj, hist, damp, reff, law, kn, estar, kt_ratio, mu, dt,
                     f, tq, reps):
    """Tangential forces and torques of the listed contacts (ci sorted), ``reps`` times; a
    contact whose spheres no longer touch gets no force and its spring is zeroed. i's sums are
    kept in registers over its run of contacts; j's are added as they come."""
    nc = ci.shape[0]
    for _ in range(reps):
        k = 0
        while k < nc:
            i = ci[k]
            xi0 = x[i, 0]
            xi1 = x[i, 1]
            xi2 = x[i, 2]
            ri = r[i]
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            t0 = 0.0
            t1 = 0.0
            t2 = 0.0
            while k < nc and ci[k] == i:
                j = cj[k]
                d0 = x[j, 0] - xi0
                d1 = x[j, 1] - xi1
                d2 = x[j, 2] - xi2
                rs = ri + r[j]
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if not dd < rs * rs:
                    hist[k, 0] = 0.0
                    hist[k, 1] = 0.0
                    hist[k, 2] = 0.0
                    k += 1
                    continue
                dist = np.sqrt(dd)
                inv = 1.0 / dist
                delta = rs - dist
                n0 = d0 * inv
                n1 = d1 * inv
                n2 = d2 * inv
                vn = (v[j, 0] - v[i, 0]) * n0 + (v[j, 1] - v[i, 1]) * n1 + (v[j, 2] - v[i, 2]) * n2
                fn, sq, q4 = _hn(law, kn, estar, damp[k], reff[k], delta, vn)
                s_n = kn if law == 0 else 2.0 * estar * sq
                eta_t = 0.5 * damp[k] * q4
                li = ri - 0.5 * delta
                lj = r[j] - 0.5 * delta
                a0 = li * w[i, 0] + lj * w[j, 0]
                a1 = li * w[i, 1] + lj * w[j, 1]
                a2 = li * w[i, 2] + lj * w[j, 2]
                vc0 = v[i, 0] - v[j, 0] + (a1 * n2 - a2 * n1)
                vc1 = v[i, 1] - v[j, 1] + (a2 * n0 - a0 * n2)
                vc2 = v[i, 2] - v[j, 2] + (a0 * n1 - a1 * n0)
                ft0, ft1, ft2, s0, s1, s2 = _tg(vc0, vc1, vc2, n0, n1, n2, hist[k, 0],
                                                hist[k, 1], hist[k, 2], fn, kt_ratio * s_n,
                                                eta_t, mu, dt)
                hist[k, 0] = s0
                hist[k, 1] = s1
                hist[k, 2] = s2
                f0 += ft0
                f1 += ft1
                f2 += ft2
                f[j, 0] -= ft0
                f[j, 1] -= ft1
                f[j, 2] -= ft2
                c0 = n1 * ft2 - n2 * ft1
                c1 = n2 * ft0 - n0 * ft2
                c2 = n0 * ft1 - n1 * ft0
                t0 += li * c0
                t1 += li * c1
                t2 += li * c2
                tq[j, 0] += lj * c0
                tq[j, 1] += lj * c1
                tq[j, 2] += lj * c2
                k += 1
            f[i, 0] += f0
            f[i, 1] += f1
            f[i, 2] += f2
            tq[i, 0] += t0
            tq[i, 1] += t1
            tq[i, 2] += t2


@njit(cache=True)
def _contact_blocks(x, v, w, r, inv2r, ci, cj, hist, damp, reff, law, kn, estar, kt_ratio, mu,
                    dt, f, tq, maxov, G):
    """Every force of the listed contacts (normal, tangential, torques) in blocks of
    KF._BLOCK: gathered from the list (a contact whose spheres no longer touch is dropped and
    its spring zeroed), computed by the engine's own vectorised _block_contacts, scattered;
    the blocked friction pass without its scan of the half list."""
    nc = ci.shape[0]
    B = KF._BLOCK
    idx = np.empty(B, np.int64)
    k = 0
    while k < nc:
        m = 0
        while k < nc and m < B:
            i = ci[k]
            j = cj[k]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            rs = r[i] + r[j]
            if d0 * d0 + d1 * d1 + d2 * d2 < rs * rs:
                G[KF._D0 + m] = d0
                G[KF._D1 + m] = d1
                G[KF._D2 + m] = d2
                G[KF._RS + m] = rs
                G[KF._E0 + m] = v[i, 0] - v[j, 0]
                G[KF._E1 + m] = v[i, 1] - v[j, 1]
                G[KF._E2 + m] = v[i, 2] - v[j, 2]
                G[KF._WI0 + m] = w[i, 0]
                G[KF._WI1 + m] = w[i, 1]
                G[KF._WI2 + m] = w[i, 2]
                G[KF._WJ0 + m] = w[j, 0]
                G[KF._WJ1 + m] = w[j, 1]
                G[KF._WJ2 + m] = w[j, 2]
                G[KF._RI + m] = r[i]
                G[KF._RJ + m] = r[j]
                G[KF._H0 + m] = hist[k, 0]
                G[KF._H1 + m] = hist[k, 1]
                G[KF._H2 + m] = hist[k, 2]
                G[KF._DAMP + m] = damp[k]
                G[KF._REFF + m] = reff[k]
                G[KF._INV2R + m] = max(inv2r[i], inv2r[j])
                idx[m] = k
                m += 1
            else:
                hist[k, 0] = 0.0
                hist[k, 1] = 0.0
                hist[k, 2] = 0.0
            k += 1
        KF._block_contacts(G, m, law, kn, estar, kt_ratio, mu, dt, 0.0, 0.0)
        for q in range(m):
            c = idx[q]
            i = ci[c]
            j = cj[c]
            g0 = G[KF._G0 + q]
            g1 = G[KF._G1 + q]
            g2 = G[KF._G2 + q]
            f[i, 0] += g0
            f[i, 1] += g1
            f[i, 2] += g2
            f[j, 0] -= g0
            f[j, 1] -= g1
            f[j, 2] -= g2
            li = G[KF._LI + q]
            lj = G[KF._LJ + q]
            tq[i, 0] += li * G[KF._C0 + q]
            tq[i, 1] += li * G[KF._C1 + q]
            tq[i, 2] += li * G[KF._C2 + q]
            tq[j, 0] += lj * G[KF._C0 + q]
            tq[j, 1] += lj * G[KF._C1 + q]
            tq[j, 2] += lj * G[KF._C2 + q]
            hist[c, 0] = G[KF._S0 + q]
            hist[c, 1] = G[KF._S1 + q]
            hist[c, 2] = G[KF._S2 + q]
            ov = G[KF._OV + q]
            maxov[i] = max(maxov[i], ov)
            maxov[j] = max(maxov[j], ov)


@njit(cache=True)
def _touch_scan(x, r, hstart, hnbr, valid):
    """The half list's contact test alone (which entries touch: what finds new contacts): a
    lower bound on what the design must scan each step besides its contact pass."""
    n = x.shape[0]
    count = 0
    for i in range(n):
        for p in range(hstart[i], hstart[i + 1]):
            j = hnbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            rs = r[i] + r[j]
            t = d0 * d0 + d1 * d1 + d2 * d2 < rs * rs
            valid[p] = np.uint8(t) | (valid[p] & np.uint8(254))
            count += t
    return count


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--steps", type=int, default=1000,
                    help="steps of the impact over which the rebuild interval is counted")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    _, sim, rows, consts = friction_state()
    s, fr = sim.state, sim.scene.friction
    hist0, valid0 = sim.hist_h.copy(), sim.hvalid.copy()
    common = (*rows, *consts)
    # the contact list: the half-list entries with a spring, in the half list's order
    p = np.flatnonzero(valid0 & 1)
    rows = np.repeat(np.arange(s.n, dtype=np.uint32), np.diff(sim.hstart))
    ci, cj = rows[p].copy(), sim.hnbr[p].astype(np.uint32)
    hist_c0 = hist0[p].copy()
    damp_c, reff_c = sim.damp[p].copy(), sim.reff[p].copy()
    nc = len(p)

    def fused(hist, valid, f, tq, mo):
        K._pair_forces_half_friction(*common, sim.chunk, sim._half_groups(), sim.hcap, hist,
                                     valid, f, tq, mo, 0.0, 0.0, 0.0, False, True)

    def normal(f, mo):
        K._pair_forces_half(s.x, s.v, s.r, s.m, sim.inv2r, sim.hstart, sim.hnbr, sim.damp,
                            sim.reff, sim.law, sim.kn, sim.ce, sim.estar, sim.de, sim.chunk,
                            sim._half_groups(), sim.hcap, f, mo, False, sim.wall_cand,
                            sim.cand_chunk, sim.planes, sim.radii, sim.inv_m, sim.g, sim.drag,
                            0.0, sim.move)

    def tangential(hist_c, f, tq, reps=1, sel=slice(None)):
        _tangential_pass(s.x, s.v, s.w, s.r, ci[sel], cj[sel], hist_c, damp_c[sel], reff_c[sel],
                         sim.law, sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp,
                         sim.dt, f, tq, reps)

    # 1. the same forces, torques and springs
    hA, vA = hist0.copy(), valid0.copy()
    fA, tA, mA = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    fused(hA, vA, fA, tA, mA)
    fB, tB, mB = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    normal(fB, mB)
    hB = hist_c0.copy()
    tangential(hB, fB, tB)
    fC, tC, mC = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    hC = hist_c0.copy()
    G = np.empty(KF._NFIELD * KF._BLOCK)

    def blocks(hist_c, f, tq, mo):
        _contact_blocks(s.x, s.v, s.w, s.r, sim.inv2r, ci, cj, hist_c, damp_c, reff_c, sim.law,
                        sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt, f,
                        tq, mo, G)

    blocks(hC, fC, tC, mC)
    err_bf = float(np.abs(fA - fC).max() / np.abs(fA).max())
    err_bt = float(np.abs(tA - tC).max() / np.abs(tA).max())
    err_bs = float(np.abs(hA[p] - hC).max() / np.abs(hA[p]).max())
    print(f"blocked contact-list pass against fused: forces {err_bf:.2e}, torques {err_bt:.2e}, "
          f"springs {err_bs:.2e}")
    new = int((vA & 1).sum()) - int(((vA & 1)[p]).sum())  # contacts the list does not hold
    err_f = float(np.abs(fA - fB).max() / np.abs(fA).max())
    err_t = float(np.abs(tA - tB).max() / np.abs(tA).max())
    err_s = float(np.abs(hA[p] - hB).max() / np.abs(hA[p]).max())
    print(f"{nc} contacts of {len(sim.hnbr)} half-list entries; {new} new this step (not in "
          f"the list: their force is missing from the design's sum)")
    print(f"design against fused: forces {err_f:.2e}, torques {err_t:.2e}, springs {err_s:.2e} "
          "(relative to the largest)")

    # 2. timed side by side (each call starts from the same springs)
    f, tq, mo = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros_like(sim.maxov)
    fns = {"fused friction pass": lambda: fused(hist0.copy(), valid0.copy(), f, tq, mo),
           "frictionless pass": lambda: normal(f, mo),
           "tangential pass (contact list)": lambda: tangential(hist_c0.copy(), f, tq),
           "blocked contact-list pass": lambda: blocks(hist_c0.copy(), f, tq, mo),
           "touch scan of the half list": lambda: _touch_scan(s.x, s.r, sim.hstart, sim.hnbr,
                                                              vscratch),
           "copy (fused)": lambda: (hist0.copy(), valid0.copy()),
           "copy (list)": lambda: hist_c0.copy()}
    vscratch = valid0.copy()
    times = _alternating(fns, a.repeats)
    cp_fused, cp_list = times.pop("copy (fused)"), times.pop("copy (list)")
    copies = {"fused friction pass": cp_fused, "tangential pass (contact list)": cp_list,
              "blocked contact-list pass": cp_list}
    times = {k: v - copies.get(k, 0.0) for k, v in times.items()}  # each pass less its copies
    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": 1, "numba": numba.__version__,
           "particles": int(s.n), "half_list_entries": int(len(sim.hnbr)), "contacts": nc,
           "new_contacts_this_step": new, "repeats": a.repeats,
           "design_vs_fused_rel_error": {"forces": err_f, "torques": err_t, "springs": err_s}}
    for name, ts in times.items():
        best, med = float(ts.min()), float(np.median(ts))
        res[name] = {"best_ms": 1e3 * best, "median_ms": 1e3 * med,
                     "ns_per_contact": 1e9 * best / nc}
        print(f"{name:32s} {1e3 * best:7.3f} ms (median {1e3 * med:.3f}), "
              f"{1e9 * best / nc:6.1f} ns per contact")
    ratio = ((times["frictionless pass"] + times["tangential pass (contact list)"])
             / times["fused friction pass"])
    res["design_over_fused"] = {"median": float(np.median(ratio)), "min": float(ratio.min()),
                                "max": float(ratio.max())}
    print(f"design (frictionless + tangential) over fused, round by round: median "
          f"{np.median(ratio):.3f} ({ratio.min():.3f}-{ratio.max():.3f})")
    ratio_b = ((times["touch scan of the half list"] + times["blocked contact-list pass"])
               / times["fused friction pass"])
    res["blocked_design_over_fused"] = {"median": float(np.median(ratio_b)),
                                        "min": float(ratio_b.min()), "max": float(ratio_b.max())}
    res["design_vs_fused_rel_error"]["blocked"] = {"forces": err_bf, "torques": err_bt,
                                                   "springs": err_bs}
    print(f"design B (touch scan + blocked contact-list pass) over fused, round by round: "
          f"median {np.median(ratio_b):.3f} ({ratio_b.min():.3f}-{ratio_b.max():.3f})")
    # 3. the tangential pass's in-cache limit: the contacts of the middle layer of cells
    mid = (len(sim.chunk) - 1) // 2
    i0, i1 = int(sim.chunk[mid]), int(sim.chunk[mid + 1])
    sel = slice(int(np.searchsorted(ci, i0)), int(np.searchsorted(ci, i1)))
    n_sel = sel.stop - sel.start
    reps = max(1, 200_000 // n_sel)
    hs = hist_c0[sel].copy()
    tangential(hs, f, tq, 1, sel)
    ts = []
    for _ in range(max(3, a.repeats // 3)):
        t = time.perf_counter()
        tangential(hs, f, tq, reps, sel)
        ts.append(time.perf_counter() - t)
    best = min(ts)
    res["tangential pass, one layer in cache"] = {"contacts": n_sel,
                                                  "ns_per_contact": 1e9 * best / reps / n_sel}
    print(f"tangential pass, one layer of cells in cache ({n_sel} contacts): "
          f"{1e9 * best / reps / n_sel:.1f} ns per contact")
    # the blocked contact-list pass in cache: the same layer's contacts, over and over
    ci_s, cj_s = ci[sel].copy(), cj[sel].copy()
    hb, db, rb = hist_c0[sel].copy(), damp_c[sel].copy(), reff_c[sel].copy()
    Gs = np.empty(KF._NFIELD * KF._BLOCK)

    def layer_blocks():
        for _ in range(reps):
            _contact_blocks(s.x, s.v, s.w, s.r, sim.inv2r, ci_s, cj_s, hb, db, rb, sim.law,
                            sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt,
                            f, tq, mo, Gs)

    layer_blocks()
    ts = []
    for _ in range(max(3, a.repeats // 3)):
        t = time.perf_counter()
        layer_blocks()
        ts.append(time.perf_counter() - t)
    best = min(ts)
    res["blocked contact-list pass, one layer in cache"] = {
        "contacts": n_sel, "ns_per_contact": 1e9 * best / reps / n_sel}
    print(f"blocked contact-list pass, the same layer in cache: "
          f"{1e9 * best / reps / n_sel:.1f} ns per contact")
    # 4. the upkeep: the compaction the design adds at each rebuild, the engine's rebuild
    # itself (which carries the springs by id, as the design would), and the interval
    def compact():
        q = np.flatnonzero(sim.hvalid & 1)
        return rows[q], sim.hnbr[q], sim.hist_h[q], sim.damp[q], sim.reff[q]

    ts_c = []
    for _ in range(a.repeats):
        t = time.perf_counter()
        compact()
        ts_c.append(time.perf_counter() - t)
    ts_r = []
    for _ in range(max(3, a.repeats // 3)):
        t = time.perf_counter()
        sim.rebuild()
        ts_r.append(time.perf_counter() - t)
    n0 = sim.n_rebuilds
    t = time.perf_counter()
    sim.run(a.steps)
    wall = time.perf_counter() - t
    n_reb = sim.n_rebuilds - n0
    interval = a.steps / max(n_reb, 1)  # with no rebuild: at least the steps run
    comp = float(np.median(ts_c))
    pass_ms = res["fused friction pass"]["median_ms"]
    res["upkeep"] = {"compaction_ms": 1e3 * comp, "engine_rebuild_ms": 1e3 * float(np.median(ts_r)),
                     "steps": a.steps, "rebuilds": n_reb, "steps_per_rebuild": interval,
                     "step_ms": 1e3 * wall / a.steps,
                     "compaction_per_step_ms": 1e3 * comp / interval,
                     "design_b_over_fused_with_upkeep": float(np.median(ratio_b))
                     + 1e3 * comp / interval / pass_ms}
    print(f"upkeep: compaction {1e3 * comp:.3f} ms a rebuild (the engine's rebuild itself "
          f"{1e3 * np.median(ts_r):.2f} ms); {n_reb} rebuilds in {a.steps} steps "
          f"({'' if n_reb else 'at least '}{interval:.0f} steps each; a step {1e3 * wall / a.steps:.2f} ms): "
          f"{1e3 * comp / interval:.4f} ms a step; design B with it over fused: "
          f"{res['upkeep']['design_b_over_fused_with_upkeep']:.3f} (medians)")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "contact_list.json").write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
