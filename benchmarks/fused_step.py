"""A friction step in two parallel regions instead of six: measured, not kept in the engine.

A step with friction on the half list (Simulation.run) calls six numba kernels, each its own
parallel region: _kick_rot, _kick_drift, the friction pass (_pair_forces_half_friction, with
the liquid bridges in it), _wall_forces_friction (and _capillary_walls), _kick, _kick_rot.
The frictionless step already runs its pass, walls and second half-kick as one region
(_pair_forces_half with ``finish``). This benchmark builds the same for friction, here and not
in the engine:

- _kick_rot_drift: _kick_rot and _kick_drift in one loop over the particles;
- _friction_step_end: the friction pass, then, chunk by chunk as soon as a chunk's forces are
  final (c odd and c + 1 after c in the odd phase; chunk 0 after the even phase), its wall
  contacts with friction, its bridges to the walls and its second half-kicks, through the
  engine's own per-particle helpers (dem.kernels._wall_friction_one, _capillary_wall_one,
  _kick_one, _kick_rot_one), so the same arithmetic in the same order per particle.

First it checks the fused step against the engine's: ``--check-steps`` steps of the
hooke+friction+cohesion scenes (bridges within reach and to the walls; bridges that form on
contact, a state per pair) on the paper bed of
benchmarks/dem_throughput.py with the 1 g projectile at 40 m/s, rebuilds included, every array
of the state, the springs, the bridge flags and the wall springs bit for bit, on 1 and 2
threads. Then it times the two halves of a step on one state (the bed after the warm-up,
restored before every call, untimed), fused and as the engine's kernels one after the other,
1 and 2 threads, one call of each a round, ``--rounds`` rounds, for hooke+friction and for
hooke+friction+cohesion/contact (the wet campaigns' bridges).

Measured on the 2-core AMD EPYC VM (2026-12-18): the fused halves are no faster, slower on two
threads (see the note of issue 26 and reports/benchmarks/fused_step.json), so the engine keeps
its six kernels.

    python benchmarks/fused_step.py [--rounds 60] [--check-steps 1000]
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
from numba import njit, prange

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.dem_throughput import impact_start, make_bed  # noqa: E402
from benchmarks.startup import cpu_model  # noqa: E402
from dem import kernels as K  # noqa: E402
from dem.config import NJIT, NJIT_PARALLEL  # noqa: E402
from dem.engine import run_with_probes  # noqa: E402
from labkit.atomic import atomic_write_text  # noqa: E402


@njit(**NJIT)
def _finish_chunk_friction(c, x, v, w, r, m, chunk, cand, cand_chunk, planes, radii, law, kn,
                           ce, estar, de, kt_ratio, mu_w, dt, hist_w, inv_m, inv_I, g, drag,
                           half_dt, active, f, tq, maxov, cap_walls, gc, volume, rupture):
    """Chunk c's pair forces and torques are final: its wall contacts with friction, its
    liquid bridges to the walls (``cap_walls``), then its second half-kicks (translation,
    rotation); per particle the arithmetic of _wall_forces_friction, _capillary_walls, _kick
    and _kick_rot after the pass, in that order."""
    for q in range(cand_chunk[c], cand_chunk[c + 1]):
        K._wall_friction_one(K._U(cand[q]), x, v, w, r, m, planes, radii, law, kn, ce, estar, de,
                           kt_ratio, mu_w, dt, hist_w, f, tq, maxov)
    if cap_walls:
        for q in range(cand_chunk[c], cand_chunk[c + 1]):
            K._capillary_wall_one(K._U(cand[q]), x, r, planes, radii, gc, volume, rupture, f)
    for ii in range(chunk[c], chunk[c + 1]):
        i = K._U(ii)
        if active[i]:
            K._kick_one(i, v, f, inv_m, g, drag, half_dt)
            K._kick_rot_one(i, w, tq, inv_I, half_dt)


@njit(**NJIT_PARALLEL)
def _friction_step_end(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                       mu, dt, chunk, groups, cap, hist, valid, f, tq, maxov, rupture, gc,
                       volume, on_contact, prefetch, m, ce, de, cand, cand_chunk, planes,
                       radii, mu_w, hist_w, inv_m, inv_I, g, drag, half_dt, active, cap_walls):
    """The rest of a velocity-Verlet step with friction in one parallel region: the pass of
    _pair_forces_half_friction (the same arguments up to ``prefetch``), then, chunk by chunk
    as soon as a chunk's forces are final (as _pair_forces_half does with ``finish``), its
    wall contacts with friction (wall friction ``mu_w``, springs ``hist_w``), with
    ``cap_walls`` its liquid bridges to the walls (the pass's ``gc``, ``volume``,
    ``rupture``), and its second half-kicks. The same arithmetic in the same order as
    _pair_forces_half_friction, _wall_forces_friction, _capillary_walls, _kick and _kick_rot
    called one after the other: the same results bit for bit, one parallel region instead of
    four or five, and each chunk's particles kicked while they are in cache."""
    n = x.shape[0]
    for i in prange(n):
        for c in range(3):
            f[i, c] = 0.0
            tq[i, c] = 0.0
        maxov[i] = 0.0
    n_chunks = chunk.shape[0] - 1
    n_tasks = groups.shape[1] - 1
    for phase in range(2):
        for t in prange(n_tasks):
            G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = K._block_scratch(cap)
            for k in range(groups[phase, t], groups[phase, t + 1]):
                c = 2 * k + phase
                K._half_rows_friction_blocked(
                    x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio, mu,
                    dt, hist, valid, f, tq, maxov, chunk[c], chunk[c + 1], G, P, J, GB, PB, JB,
                    RI, RE, REB, buf, geo, rupture, gc, volume, on_contact,
                    chunk[min(c + 2, chunk.shape[0] - 1)], prefetch)
                if phase == 1:
                    # c (odd) and c + 1 are final; chunk 0 after the even phase (see
                    # _pair_forces_half)
                    for e in range(0 if c == 1 else c, min(c + 2, n_chunks)):
                        _finish_chunk_friction(e, x, v, w, r, m, chunk, cand, cand_chunk,
                                               planes, radii, law, kn, ce, estar, de, kt_ratio,
                                               mu_w, dt, hist_w, inv_m, inv_I, g, drag, half_dt,
                                               active, f, tq, maxov, cap_walls, gc, volume,
                                               rupture)
    if n_chunks == 1:  # no odd chunk
        _finish_chunk_friction(0, x, v, w, r, m, chunk, cand, cand_chunk, planes, radii, law,
                               kn, ce, estar, de, kt_ratio, mu_w, dt, hist_w, inv_m, inv_I, g,
                               drag, half_dt, active, f, tq, maxov, cap_walls, gc, volume,
                               rupture)

@njit(**NJIT_PARALLEL)
def _kick_rot_drift(x, v, w, f, tq, inv_m, inv_I, g, drag, half_dt, dt, active, x_ref, disp2):
    """_kick_rot, then _kick_drift, in one pass over the particles (a scene with friction:
    one parallel region instead of two; per particle the same arithmetic, so the same
    results bit for bit). Returns max(disp2)."""
    n = x.shape[0]
    for ii in prange(n):
        i = K._U(ii)
        if not active[i]:
            disp2[i] = 0.0
            continue
        K._kick_rot_one(i, w, tq, inv_I, half_dt)
        s = 0.0
        for c in range(3):
            v[i, c] += half_dt * ((f[i, c] - drag * v[i, c]) * inv_m[i] + g[c])
            x[i, c] += dt * v[i, c]
            d = x[i, c] - x_ref[i, c]
            s += d * d
        disp2[i] = s
    return disp2.max() if n else 0.0


def _first_half(sim, fused):
    """The first half-kicks and the drift; returns the largest squared displacement."""
    s, half = sim.state, 0.5 * sim.dt
    if fused:
        return _kick_rot_drift(s.x, s.v, s.w, sim.f, sim.tq, sim.inv_m, sim.inv_I, sim.g,
                               sim.drag, half, sim.dt, sim.move, sim.x_ref, sim.disp2)
    K._kick_rot(s.w, sim.tq, sim.inv_I, half, sim.move)
    return K._kick_drift(s.x, s.v, sim.f, sim.inv_m, sim.g, sim.drag, half, sim.dt, sim.move,
                         sim.x_ref, sim.disp2)


def _second_half(sim, fused):
    """The forces, torques, walls and the second half-kicks."""
    s, half = sim.state, 0.5 * sim.dt
    if not fused:
        sim.compute_forces()
        K._kick(s.v, sim.f, sim.inv_m, sim.g, sim.drag, half, sim.move)
        K._kick_rot(s.w, sim.tq, sim.inv_I, half, sim.move)
        return
    fr, c = sim.scene.friction, sim.scene.cohesion
    assert sim.half and sim.friction and (not sim.cohesion or sim.bridged)
    _friction_step_end(
        s.x, s.v, s.w, s.r, sim.inv2r, sim.hstart, sim.hnbr, sim.damp, sim.reff, sim.law,
        sim.kn, sim.estar, fr.tangential_stiffness_ratio, fr.mu_pp, sim.dt, sim.chunk,
        sim._half_groups(), sim.hcap, sim.hist_h, sim.hvalid, sim.f, sim.tq, sim.maxov,
        *sim.bridge_args, sim.prefetch, s.m, sim.ce, sim.de, sim.wall_cand, sim.cand_chunk,
        sim.planes, sim.radii, fr.mu_pw, sim.hist_w, sim.inv_m, sim.inv_I, sim.g, sim.drag, half,
        sim.move, bool(sim.cohesion and c.walls and sim.n_walls))


def _steps(sim, n, fused):
    """``n`` velocity-Verlet steps as Simulation.run takes them (its periodic checks aside)."""
    half_skin2 = (0.5 * sim.skin) ** 2
    for _ in range(n):
        if _first_half(sim, fused) > half_skin2:
            sim.rebuild()
        _second_half(sim, fused)
        sim.state.step += 1
        sim.state.t += sim.dt


_STATE = ("x", "v", "w")
_ENGINE = ("f", "tq", "maxov", "hist_h", "hvalid", "hist_w", "disp2")


def _check(bed, steps, threads, case):
    """The fused step against the engine's, ``steps`` steps of ``case`` from the same start:
    True where every array agrees bit for bit; the rebuilds, the bridges held at the end (a
    state only where they form on contact) and the nonzero wall-spring components."""
    sims = []
    for fused in (True, False):
        numba.set_num_threads(threads)
        _, sim, pos, zs = impact_start(bed, 32768, case, threads)
        run_with_probes(sim, 20, pos[:2], zs)
        n0 = sim.n_rebuilds
        _steps(sim, steps, fused)
        sims.append((sim, sim.n_rebuilds - n0))
    numba.set_num_threads(1)
    (a, ra), (b, rb) = sims
    same = (all(np.array_equal(getattr(a.state, n), getattr(b.state, n)) for n in _STATE)
            and all(np.array_equal(getattr(a, n), getattr(b, n)) for n in _ENGINE) and ra == rb)
    return same, ra, int(np.count_nonzero(a.hvalid & 2)), int(np.count_nonzero(a.hist_w))


def _halves_on_one_state(sim, rounds):
    """Each half of a step, fused and as the engine's kernels, 1 and 2 threads, from the same
    state every call (restored before it, untimed): {name: per-round times [s]}."""
    s = sim.state
    owners = [(s, n) for n in _STATE] + [(sim, n) for n in _ENGINE]
    saved = [getattr(o, n).copy() for o, n in owners]

    def restore():
        for (o, n), a_ in zip(owners, saved, strict=True):
            getattr(o, n)[...] = a_

    cases = [(f"{h} half, {'fused' if fu else 'engine'}, {t} thread(s)", fn, fu, t)
             for t in (1, 2) for fu in (True, False)
             for h, fn in (("first", _first_half), ("second", _second_half))]
    ts = {name: [] for name, *_ in cases}
    for rnd in range(rounds + 1):  # round 0 compiles and warms up
        for name, fn, fused, threads in cases:
            restore()
            numba.set_num_threads(threads)
            t = time.perf_counter()
            fn(sim, fused)
            dt = time.perf_counter() - t
            numba.set_num_threads(1)
            if rnd:
                ts[name].append(dt)
    restore()
    return {name: np.array(v) for name, v in ts.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=60)
    ap.add_argument("--check-steps", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    bed = make_bed(32768, ROOT / "benchmarks" / ".cache")
    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_average_at_start": os.getloadavg(),
           "numba": numba.__version__, "rounds": a.rounds, "check": {}, "halves": {}}
    for case in ("hooke+friction+cohesion", "hooke+friction+cohesion/contact"):
        for threads in (1, 2):
            same, rebuilds, bridges, wall_springs = _check(bed, a.check_steps, threads, case)
            res["check"][f"{case}, {threads} threads"] = {
                "steps": a.check_steps, "bit_for_bit": same, "rebuilds": rebuilds,
                "bridges_on_contact": bridges, "wall_springs_nonzero": wall_springs}
            print(f"check, {case}, {threads} thread(s): {a.check_steps} steps ({rebuilds} "
                  f"rebuilds, {bridges} bridges formed on contact, {wall_springs} wall spring "
                  f"components): fused {'the same as' if same else 'NOT the same as'} the "
                  "engine's bit for bit")
            if not same:
                raise SystemExit("the fused step differs from the engine's: not timed")
    for case in ("hooke+friction", "hooke+friction+cohesion/contact"):
        numba.set_num_threads(1)
        _, sim, pos, zs = impact_start(bed, 32768, case, 1)
        run_with_probes(sim, 200, pos[:2], zs)
        ts = _halves_on_one_state(sim, a.rounds)
        out = res["halves"][case] = {k: 1e3 * float(np.median(v)) for k, v in ts.items()}
        for half in ("first", "second"):
            for threads in (1, 2):
                eng = ts[f"{half} half, engine, {threads} thread(s)"]
                fus = ts[f"{half} half, fused, {threads} thread(s)"]
                r = eng / fus
                out[f"{half} half, {threads} thread(s): engine time / fused time"] = {
                    "median": float(np.median(r)), "min": float(r.min()), "max": float(r.max())}
                print(f"{case}, {half} half, {threads} thread(s): engine {1e3 * np.median(eng):.3f}"
                      f" ms, fused {1e3 * np.median(fus):.3f} ms (medians of {a.rounds}); engine"
                      f" / fused round by round: median {np.median(r):.3f} ({r.min():.3f}-"
                      f"{r.max():.3f})")
    print(f"on {res['cpu']}, load average at the start {res['load_average_at_start'][0]:.2f}")
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "fused_step.json"
    atomic_write_text(path, json.dumps(res, indent=1))
    print(f"written: {path}")


if __name__ == "__main__":
    main()
