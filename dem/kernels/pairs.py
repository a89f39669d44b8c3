"""Normal contact forces between particles: the full-list reference kernel and the half-list
kernel (each pair once), which in a frictionless scene without cohesion also runs the walls
and the second half-kick in the same parallel region.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U, _collect, _geo_normal, _pair_geometry
from .integrate import _kick_one
from .laws import _half_normal, _normal_force
from .walls import _wall_one


@njit(**NJIT_PARALLEL)
def _pair_forces_frictionless(x, v, r, m, start, nbr, law, kn, ce, estar, de, f, maxov):
    """Normal contact forces only: f[i] = sum over the row of i. maxov[i]: largest overlap/d."""
    n = x.shape[0]
    for i in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        mo = 0.0
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            dist2 = d0 * d0 + d1 * d1 + d2 * d2
            rs = r[i] + r[j]
            if dist2 >= rs * rs:
                continue
            delta, n0, n1, n2 = _pair_geometry(x, j, x[i, 0], x[i, 1], x[i, 2], r[i], r)
            vn = (v[j, 0] - v[i, 0]) * n0 + (v[j, 1] - v[i, 1]) * n1 + (v[j, 2] - v[i, 2]) * n2
            m_eff = m[i] * m[j] / (m[i] + m[j])
            r_eff = r[i] * r[j] / rs
            fn = _normal_force(law, delta, vn, m_eff, r_eff, kn, ce, estar, de)
            f0 -= fn * n0
            f1 -= fn * n1
            f2 -= fn * n2
            ov = delta / (2.0 * min(r[i], r[j]))
            if ov > mo:
                mo = ov
        f[i, 0] = f0
        f[i, 1] = f1
        f[i, 2] = f2
        maxov[i] = mo


@njit(**NJIT)
def _half_rows(x, v, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, f, maxov, i0, i1,
               buf, geo):
    """Rows i0..i1-1 of the half list: first the entries in contact are collected
    (_collect), then each force is added to i and, with the opposite sign, to j. buf (uint64)
    and geo (., 4): scratch of at least the longest row."""
    for ii in range(i0, i1):
        i = _U(ii)
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = r[i]
        c = _collect(x, r, hstart, hnbr, i, xi0, xi1, xi2, ri, 0.0, buf, geo)
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2]
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        mo = maxov[i]
        for k in range(c):
            p = buf[k]
            j = _U(hnbr[p])
            delta, n0, n1, n2 = _geo_normal(geo, k)
            vn = (v[j, 0] - vi0) * n0 + (v[j, 1] - vi1) * n1 + (v[j, 2] - vi2) * n2
            fn, _, _ = _half_normal(law, kn, estar, damp[p], reff[p], delta, vn)
            a0 = fn * n0
            a1 = fn * n1
            a2 = fn * n2
            f0 -= a0
            f1 -= a1
            f2 -= a2
            f[j, 0] += a0
            f[j, 1] += a1
            f[j, 2] += a2
            ov = delta * max(inv2r[i], inv2r[j])
            mo = max(mo, ov)
            maxov[j] = max(maxov[j], ov)
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2
        maxov[i] = mo


@njit(**NJIT)
def _finish_chunk(c, x, v, r, m, chunk, cand, cand_chunk, planes, radii, law, kn, ce, estar, de,
                  inv_m, g, drag, half_dt, active, f, maxov):
    """Chunk c's pair forces are final: its wall forces, then its second half-kick."""
    for q in range(cand_chunk[c], cand_chunk[c + 1]):
        _wall_one(_U(cand[q]), x, v, r, m, planes, radii, law, kn, ce, estar, de, f, maxov)
    for ii in range(chunk[c], chunk[c + 1]):
        i = _U(ii)
        if active[i]:
            _kick_one(i, v, f, inv_m, g, drag, half_dt)


@njit(**NJIT_PARALLEL)
def _pair_forces_half(x, v, r, m, inv2r, hstart, hnbr, damp, reff, law, kn, ce, estar, de,
                      chunk, groups, cap, f, maxov, finish, cand, cand_chunk, planes, radii,
                      inv_m, g, drag, half_dt, active):
    """Normal contact forces from the half list (see above): f and maxov are overwritten.

    chunk (L+1,): row boundaries of the L cell layers; groups (2, T+1): for the even (0) and
    odd (1) phase, which of that phase's chunks each of T tasks takes (any grouping gives the
    same result; it only balances the work). inv2r = 1 / (2 r) [1/m]; cap: the longest row.

    ``finish`` (frictionless, no cohesion: the rest of the velocity-Verlet step in the same
    parallel region): also the wall forces and the second half-kick, chunk by chunk as soon as
    a chunk's forces are final, while its particles are in cache; the same arithmetic in the
    same order as _wall_forces_frictionless and _kick after this kernel (bit-identical). The
    arguments after ``finish`` are used only with it.

    Chunk c (odd) is written by its own rows and by chunk c-1's (even phase): once a task has
    done c in the odd phase, c and c+1 are final (c+1 is even: its own rows ran in the even
    phase, and only c writes into it), and no task of the odd phase reads them any more
    (rows read their own layer and the next). Chunk 0 is final after the even phase.
    cand: wall candidates (sorted), cand_chunk (L+1,): their boundaries at the chunk
    boundaries."""
    n = x.shape[0]
    for i in prange(n):
        f[i, 0] = 0.0
        f[i, 1] = 0.0
        f[i, 2] = 0.0
        maxov[i] = 0.0
    n_chunks = chunk.shape[0] - 1
    n_tasks = groups.shape[1] - 1
    for phase in range(2):
        for t in prange(n_tasks):
            buf = np.empty(max(cap, 1), np.uint64)
            geo = np.empty((max(cap, 1), 4))
            for k in range(groups[phase, t], groups[phase, t + 1]):
                c = 2 * k + phase
                _half_rows(x, v, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, f, maxov,
                           chunk[c], chunk[c + 1], buf, geo)
                if finish and phase == 1:
                    if c == 1:
                        _finish_chunk(0, x, v, r, m, chunk, cand, cand_chunk, planes, radii,
                                      law, kn, ce, estar, de, inv_m, g, drag, half_dt, active,
                                      f, maxov)
                    for e in range(c, min(c + 2, n_chunks)):
                        _finish_chunk(e, x, v, r, m, chunk, cand, cand_chunk, planes, radii,
                                      law, kn, ce, estar, de, inv_m, g, drag, half_dt, active,
                                      f, maxov)
    if finish and n_chunks == 1:  # no odd chunk
        _finish_chunk(0, x, v, r, m, chunk, cand, cand_chunk, planes, radii, law, kn, ce, estar,
                      de, inv_m, g, drag, half_dt, active, f, maxov)
