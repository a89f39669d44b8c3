"""Private numba kernels on plain arrays: cells, neighbour lists, contact forces, integration,
probes. Nothing here imports from the package but its numba configuration; every parameter
arrives as an array or a scalar. The engine picks which kernels a scene needs: a frictionless
scene never calls the tangential kernels, a scene without cohesion never the capillary one.

Shapes: x, v, f, w (angular velocity), tq (torque): (N, 3) float64; r (radius), m (mass),
inv_m, inv_I: (N,); active: (N,) bool (False once a particle left through the open top).
The neighbour list is full (each pair in both rows) in CSR form, start (N+1,), nbr (M,). Where
the full-list kernels use it (no reordering by cell) or springs are carried over, each row is
sorted by the neighbours' ids, so every particle's force is summed by one thread in a fixed
order: results of the full-list kernels do not depend on the thread count or on when the list
was rebuilt; otherwise rows are in memory order. With particles sorted by cell (the engine's
default) the contact, friction and capillary forces come from a half list derived from it
(each pair once; see "half list" below), whose results do not depend on the thread count
either; the full-list kernels are the fallback without reordering and the reference the
half-list ones are tested against.
Law codes: 0 hooke, 1 hertz (see :mod:`dem.contact` for the equations).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .config import NJIT, NJIT_PARALLEL

#: Row indices in the hot loops are cast to unsigned: numba adds a negative-index wrap-around
#: (a compare and select) to every access with a signed index and none with an unsigned one.
#: On the paper bed's pair kernel, 1 thread: 2.39 -> 1.89 ms, bit-identical forces
#: (benchmarks/dem_throughput.py shows the whole step). Keep arithmetic on these indices in
#: unsigned operands: numba types uint64 + int64 as int64.
_U = np.uint64


# ---------------------------------------------------------------------------- cells, lists
@njit(**NJIT)
def _cell_of(x0, x1, x2, lo, cell, ncell):
    cx = int((x0 - lo[0]) / cell)
    cy = int((x1 - lo[1]) / cell)
    cz = int((x2 - lo[2]) / cell)
    cx = min(max(cx, 0), ncell[0] - 1)
    cy = min(max(cy, 0), ncell[1] - 1)
    cz = min(max(cz, 0), ncell[2] - 1)
    return cx, cy, cz


@njit(**NJIT)
def _cell_index(cx, cy, cz, ncell, major):
    """Linear index of cell (cx, cy, cz), axis ``major`` (0, 1, 2) varying slowest: the cells
    of one layer across that axis are contiguous (the half list's chunks)."""
    if major == 2:
        return (cz * ncell[1] + cy) * ncell[0] + cx
    if major == 1:
        return (cy * ncell[2] + cz) * ncell[0] + cx
    return (cx * ncell[2] + cz) * ncell[1] + cy


@njit(**NJIT)
def _minor_axis(major):
    """The axis varying fastest in _cell_index."""
    return 1 if major == 0 else 0


@njit(**NJIT)
def _build_cells(x, active, lo, cell, ncell, major):
    """Counting sort of particles into cells (linear index :func:`_cell_index`):
    (cell_start (C+1,), cell_items (n_active,))."""
    n = x.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cid = np.empty(n, np.int64)
    counts = np.zeros(nc + 1, np.int64)
    for i in range(n):
        if active[i]:
            cx, cy, cz = _cell_of(x[i, 0], x[i, 1], x[i, 2], lo, cell, ncell)
            c = _cell_index(cx, cy, cz, ncell, major)
            cid[i] = c
            counts[c + 1] += 1
        else:
            cid[i] = -1
    for c in range(nc):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    items = np.empty(counts[nc], np.int64)
    for i in range(n):
        c = cid[i]
        if c >= 0:
            items[fill[c]] = i
            fill[c] += 1
    return counts, items


@njit(**NJIT_PARALLEL)
def _build_neighbors(x, r, ids, active, lo, cell, ncell, major, offsets, cell_start, cell_items,
                     reach, table, sort_ids):
    """Full neighbour list: j in row i when |x_i - x_j| < r_i + r_j + reach.

    The neighbour cells are visited as 9 strips of three cells along the minor axis (the one
    varying fastest in _cell_index: a strip is one contiguous range of cell_items; 27
    separate cells of ~2 particles each cost 1.6x the time, in loop overhead), the strips at
    ``offsets`` (9, 3; 0 along the minor axis). With the engine's order (increasing linear
    cell index) and particles sorted by cell, a row comes out sorted by memory index.
    ``sort_ids``: sort each row by the neighbours' ids instead (for the full-list kernels,
    whose order of summation must not depend on the order in memory, and for carrying
    tangential springs over, which merges rows by id).

    One pass into the (N, cap + 1) scratch ``table`` (kept by the caller: a fresh one per
    rebuild cost page faults), then compacted to CSR. Returns (start, nbr, overflow);
    overflow > 0 means some row had more than ``cap`` entries (call again, wider)."""
    n = x.shape[0]
    cap = table.shape[1] - 1  # the last column takes the writes past a full row
    minor = _minor_axis(major)
    counts = np.zeros(n + 1, np.int64)
    over = np.zeros(n, np.int64)
    for ii in prange(n):
        i = _U(ii)
        if not active[i]:
            continue
        cx, cy, cz = _cell_of(x[i, 0], x[i, 1], x[i, 2], lo, cell, ncell)
        c_n = 0
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        for o in range(offsets.shape[0]):
            xx = cx + offsets[o, 0]
            y = cy + offsets[o, 1]
            z = cz + offsets[o, 2]
            if (xx < 0 or xx >= ncell[0] or y < 0 or y >= ncell[1] or z < 0
                    or z >= ncell[2]):
                continue
            # the strip of three cells along the minor axis (contiguous in cell order)
            if minor == 0:
                c0 = _cell_index(max(xx - 1, 0), y, z, ncell, major)
                c1 = _cell_index(min(xx + 1, ncell[0] - 1), y, z, ncell, major) + 1
            else:
                c0 = _cell_index(xx, max(y - 1, 0), z, ncell, major)
                c1 = _cell_index(xx, min(y + 1, ncell[1] - 1), z, ncell, major) + 1
            for k in range(_U(cell_start[c0]), _U(cell_start[c1])):
                j = _U(cell_items[k])
                cut = r[i] + r[j] + reach
                d0 = x[j, 0] - xi0
                d1 = x[j, 1] - xi1
                d2 = x[j, 2] - xi2
                # without a branch: written at the next free place, kept if it is a neighbour
                table[i, min(c_n, cap)] = j
                c_n += (d0 * d0 + d1 * d1 + d2 * d2 < cut * cut) & (j != i)
        if c_n > cap:
            over[i] = c_n
            c_n = cap
        if sort_ids:  # insertion sort of the row by id (short rows; no allocation)
            for a in range(1, c_n):
                item = table[i, a]
                key = ids[item]
                b = a - 1
                while b >= 0 and ids[table[i, b]] > key:
                    table[i, b + 1] = table[i, b]
                    b -= 1
                table[i, b + 1] = item
        counts[ii + 1] = c_n
    for i in range(n):
        counts[i + 1] += counts[i]
    nbr = np.empty(counts[n], np.int64)
    for i in prange(n):
        a = counts[i]
        for q in range(counts[i + 1] - a):
            nbr[a + q] = table[i, q]
    return counts, nbr, over.max()


@njit(**NJIT_PARALLEL)
def _remap_history(old_start, old_nbr_ids, old_hist, old_row, new_start, new_nbr_ids):
    """Carry tangential springs over to a rebuilt list: new row i was row old_row[i] of the
    old list (-1: none); entries are matched by neighbour id (rows sorted by id: a merge)."""
    n = new_start.shape[0] - 1
    hist = np.zeros((new_nbr_ids.shape[0], 3))
    for i in prange(n):
        o = old_row[i]
        if o < 0 or o >= old_start.shape[0] - 1:
            continue
        a = old_start[o]
        a_end = old_start[o + 1]
        for p in range(new_start[i], new_start[i + 1]):
            j = new_nbr_ids[p]
            while a < a_end and old_nbr_ids[a] < j:
                a += 1
            if a < a_end and old_nbr_ids[a] == j:
                hist[p, 0] = old_hist[a, 0]
                hist[p, 1] = old_hist[a, 1]
                hist[p, 2] = old_hist[a, 2]
    return hist


# ---------------------------------------------------------------------------- normal law
@njit(**NJIT)
def _normal_force(law, delta, vn, m_eff, r_eff, kn, ce, estar, de):
    """Magnitude of the repulsive normal force (dem.contact.hooke_force / hertz_force)."""
    if law == 0:
        return kn * delta - ce * math.sqrt(m_eff * kn) * vn
    sq = math.sqrt(r_eff * delta)
    return (4.0 / 3.0) * estar * sq * delta - de * math.sqrt(2.0 * estar * sq * m_eff) * vn


@njit(**NJIT)
def _normal_stiffness(law, delta, r_eff, kn, estar):
    """k_n (hooke) or the tangent stiffness S_n = 2 E* sqrt(R* delta) (hertz) [N/m]."""
    if law == 0:
        return kn
    return 2.0 * estar * math.sqrt(r_eff * delta)


# ---------------------------------------------------------------------------- pair forces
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


# ---------------------------------------------------------------------------- half list
# Frictionless scenes compute each pair once. The particles are sorted by cell in memory, the
# axis with the most cells varying slowest (_cell_index; z for a tall column, x across a wide
# bed: more, thinner layers balance the threads better), so for a pair (i, j > i) particle j
# lies in i's layer of cells across that axis or in the next one.
# One "chunk" is one layer of cells; a chunk's rows write into their own layer and the next
# one, so the even chunks can run in parallel, then the odd ones, with no two threads writing
# the same particle. Within a chunk the rows run in memory order. The order of summation is
# therefore fixed by the memory order and the cell layers alone: the same for any number of
# threads and any assignment of chunks to threads (results do not depend on the thread
# count), but not independent of when the list was rebuilt (a checkpoint keeps the positions
# of the last rebuild, so that a restart rebuilds the same list: dem.engine.load_checkpoint).
#: cost of a pair in contact relative to a list entry that is not (measured on the paper's bed:
#: ~21 ns against ~6 ns per entry, timed per cell layer on a 32k bed)
WORK_PER_CONTACT = 4


@njit(**NJIT_PARALLEL)
def _half_list(x, start, nbr, r, m, law, kn, ce, estar, de):
    """From the full list: the entries j > i of each row (sorted by index), with the per-pair
    constants of the normal law, computed once per rebuild: ``damp`` = ce sqrt(m* k_n) [kg/s]
    (hooke) or de sqrt(2 E* m*) (hertz; times (R* delta)^(1/4) v_n it is the damping force
    [N]), and R* [m]. The same expressions as dem.contact. Also the work of each row, for
    balancing the threads: entries + WORK_PER_CONTACT x (pairs in contact at x), and for each
    half entry its position in the full list (to carry tangential springs over). Returns
    (hstart, hnbr, damp, reff, work, hsrc)."""
    n = start.shape[0] - 1
    hstart = np.zeros(n + 1, np.int64)
    for i in prange(n):
        c = 0
        for p in range(start[i], start[i + 1]):
            if nbr[p] > i:
                c += 1
        hstart[i + 1] = c
    for i in range(n):
        hstart[i + 1] += hstart[i]
    hnbr = np.empty(hstart[n], np.int64)
    damp = np.empty(hstart[n])
    reff = np.empty(hstart[n])
    work = np.zeros(n, np.int64)
    hsrc = np.empty(hstart[n], np.int64)
    for i in prange(n):
        a = hstart[i]
        q = a
        for p in range(start[i], start[i + 1]):
            if nbr[p] > i:
                hnbr[q] = nbr[p]
                hsrc[q] = p
                q += 1
        for u in range(a + 1, q):  # insertion sort by index (memory locality)
            it = hnbr[u]
            src = hsrc[u]
            b = u - 1
            while b >= a and hnbr[b] > it:
                hnbr[b + 1] = hnbr[b]
                hsrc[b + 1] = hsrc[b]
                b -= 1
            hnbr[b + 1] = it
            hsrc[b + 1] = src
        w = q - a
        for p in range(a, q):
            j = hnbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            rs = r[i] + r[j]
            if d0 * d0 + d1 * d1 + d2 * d2 < rs * rs:
                w += WORK_PER_CONTACT
            m_eff = m[i] * m[j] / (m[i] + m[j])
            reff[p] = r[i] * r[j] / (r[i] + r[j])
            if law == 0:
                damp[p] = ce * math.sqrt(m_eff * kn)
            else:
                damp[p] = de * math.sqrt(2.0 * estar * m_eff)
        work[i] = w
    return hstart, hnbr, damp, reff, work, hsrc


@njit(**NJIT)
def _find(a, lo, hi, key):
    """Position of key in the sorted a[lo:hi] (binary search); -1 if absent."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < a.shape[0] and a[lo] == key else -1


@njit(**NJIT_PARALLEL)
def _half_to_full_hist(start, nbr, hstart, hnbr, hist_h):
    """Tangential springs of a half list written out for the full list: entry (i, j) holds
    the half entry's spring, (j, i) its negative (the spring of j relative to i)."""
    n = start.shape[0] - 1
    out = np.zeros((nbr.shape[0], 3))
    for i in prange(n):
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            if j > i:
                h = _find(hnbr, hstart[i], hstart[i + 1], j)
                sign = 1.0
            else:
                h = _find(hnbr, hstart[j], hstart[j + 1], i)
                sign = -1.0
            if h >= 0:
                out[p, 0] = sign * hist_h[h, 0]
                out[p, 1] = sign * hist_h[h, 1]
                out[p, 2] = sign * hist_h[h, 2]
    return out


@njit(**NJIT)
def _pair_geometry(x, j, xi0, xi1, xi2, ri, r):
    """Contact of i (at xi, radius ri) with j: (delta, n0, n1, n2) [m], [-], n from i to j."""
    d0 = x[j, 0] - xi0
    d1 = x[j, 1] - xi1
    d2 = x[j, 2] - xi2
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    inv = 1.0 / dist
    return ri + r[j] - dist, d0 * inv, d1 * inv, d2 * inv


@njit(**NJIT)
def _collect(x, r, hstart, hnbr, i, xi0, xi1, xi2, ri, extra, buf, geo):
    """The entries p of half-list row i (unsigned) with |x_j - x_i| < r_i + r_j + extra
    [m], collected without a branch (a mispredicted branch per entry costs more than the
    test): p in buf[:c], (x_j - x_i, r_i + r_j) in geo[:c] (so the force loop does not
    gather x_j again: 5 % of the pair kernel). Returns c."""
    c = _U(0)
    for p in range(_U(hstart[i]), _U(hstart[i + _U(1)])):
        j = _U(hnbr[p])
        d0 = x[j, 0] - xi0
        d1 = x[j, 1] - xi1
        d2 = x[j, 2] - xi2
        rs = ri + r[j]
        reach = rs + extra
        buf[c] = p
        geo[c, 0] = d0
        geo[c, 1] = d1
        geo[c, 2] = d2
        geo[c, 3] = rs
        c += _U((d0 * d0 + d1 * d1 + d2 * d2) < reach * reach)
    return c


@njit(**NJIT)
def _geo_normal(geo, k):
    """(delta, n0, n1, n2) [m], [-] of the k-th collected entry (as _pair_geometry)."""
    d0 = geo[k, 0]
    d1 = geo[k, 1]
    d2 = geo[k, 2]
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    inv = 1.0 / dist
    return geo[k, 3] - dist, d0 * inv, d1 * inv, d2 * inv


@njit(**NJIT)
def _half_normal(law, kn, estar, damp, reff, delta, vn):
    """Normal force [N] with the per-pair constants of _half_list, and (R* delta)^(1/4)
    (hertz; 1 for hooke), which the tangential damping needs: (fn, sq, q4) with sq = sqrt(R*
    delta) (hertz; 0 for hooke)."""
    if law == 0:
        return kn * delta - damp * vn, 0.0, 1.0
    sq = math.sqrt(reff * delta)
    q4 = math.sqrt(sq)
    return (4.0 / 3.0) * estar * sq * delta - damp * q4 * vn, sq, q4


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


@njit(**NJIT)
def _tangential(vc0, vc1, vc2, n0, n1, n2, s0, s1, s2, fn, kt, eta_t, mu, dt):
    """Cundall-Strack spring (s0, s1, s2) [m]: returns the tangential force on i [N] and the
    updated spring, (ft0, ft1, ft2, s0, s1, s2). Scalars in and out (no array views: they
    cost more than the arithmetic). One square root per rescaling (the chain of square roots
    and divisions is what a contact waits for): the friction kernel 7.58 -> 7.07 ms on the
    paper bed against the two-root form, same results to 2e-16. (Selects instead of the two
    branches were slower: 7.8 ms.)"""
    vcn = vc0 * n0 + vc1 * n1 + vc2 * n2
    vt0 = vc0 - vcn * n0
    vt1 = vc1 - vcn * n1
    vt2 = vc2 - vcn * n2
    # keep the spring in the current tangent plane, at its length
    old2 = s0 * s0 + s1 * s1 + s2 * s2
    sn = s0 * n0 + s1 * n1 + s2 * n2
    s0 -= sn * n0
    s1 -= sn * n1
    s2 -= sn * n2
    new2 = s0 * s0 + s1 * s1 + s2 * s2
    if new2 > 0.0:
        q = math.sqrt(old2 / new2)
        s0 *= q
        s1 *= q
        s2 *= q
    s0 += vt0 * dt
    s1 += vt1 * dt
    s2 += vt2 * dt
    ft0 = -kt * s0 - eta_t * vt0
    ft1 = -kt * s1 - eta_t * vt1
    ft2 = -kt * s2 - eta_t * vt2
    # Coulomb: |F_t| <= mu |F_n|; sliding, the spring holds the Coulomb force
    ftm2 = ft0 * ft0 + ft1 * ft1 + ft2 * ft2
    lim = mu * abs(fn)
    if ftm2 > lim * lim:
        q = lim / math.sqrt(ftm2)
        ft0 *= q
        ft1 *= q
        ft2 *= q
        ik = -1.0 / kt
        s0 = ft0 * ik
        s1 = ft1 * ik
        s2 = ft2 * ik
    return ft0, ft1, ft2, s0, s1, s2


@njit(**NJIT)
def _half_rows_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                        mu, dt, hist, valid, f, tq, maxov, i0, i1, buf, geo):
    """Rows i0..i1-1 of the half list with Cundall-Strack friction (the pair terms of
    _pair_forces_friction, computed once: j gets -F and the torque l_j (n x F_t), n from i to
    j). hist: (Mh, 3), i relative to j, holds an entry's spring where valid[p] (uint8) is 1;
    an entry out of contact becomes invalid (its spring is zero), so that the springs of the
    many entries out of contact are neither read nor written (a reset pass over all of them
    cost a fifth of the kernel's time). buf, geo: scratch as in _half_rows."""
    for ii in range(i0, i1):
        i = _U(ii)
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = r[i]
        c = _U(0)
        for p in range(_U(hstart[i]), _U(hstart[ii + 1])):
            j = _U(hnbr[p])
            d0 = x[j, 0] - xi0
            d1 = x[j, 1] - xi1
            d2 = x[j, 2] - xi2
            rs = ri + r[j]
            touch = (d0 * d0 + d1 * d1 + d2 * d2) < rs * rs
            valid[p] &= np.uint8(touch)
            buf[c] = p
            geo[c, 0] = d0
            geo[c, 1] = d1
            geo[c, 2] = d2
            geo[c, 3] = rs
            c += _U(touch)
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        mo = maxov[i]
        for k in range(c):
            p = buf[k]
            j = _U(hnbr[p])
            delta, n0, n1, n2 = _geo_normal(geo, k)
            vn = (v[j, 0] - v[i, 0]) * n0 + (v[j, 1] - v[i, 1]) * n1 + (v[j, 2] - v[i, 2]) * n2
            fn, sq, q4 = _half_normal(law, kn, estar, damp[p], reff[p], delta, vn)
            s_n = kn if law == 0 else 2.0 * estar * sq  # tangent stiffness S_n [N/m]
            eta_t = 0.5 * damp[p] * q4
            li = ri - 0.5 * delta
            lj = r[j] - 0.5 * delta
            a0 = li * w[i, 0] + lj * w[j, 0]
            a1 = li * w[i, 1] + lj * w[j, 1]
            a2 = li * w[i, 2] + lj * w[j, 2]
            vc0 = v[i, 0] - v[j, 0] + (a1 * n2 - a2 * n1)
            vc1 = v[i, 1] - v[j, 1] + (a2 * n0 - a0 * n2)
            vc2 = v[i, 2] - v[j, 2] + (a0 * n1 - a1 * n0)
            if valid[p]:
                h0 = hist[p, 0]
                h1 = hist[p, 1]
                h2 = hist[p, 2]
            else:  # a new contact
                h0 = 0.0
                h1 = 0.0
                h2 = 0.0
                valid[p] = 1
            ft0, ft1, ft2, s0, s1, s2 = _tangential(vc0, vc1, vc2, n0, n1, n2, h0, h1, h2, fn,
                                                    kt_ratio * s_n, eta_t, mu, dt)
            hist[p, 0] = s0
            hist[p, 1] = s1
            hist[p, 2] = s2
            g0 = -fn * n0 + ft0
            g1 = -fn * n1 + ft1
            g2 = -fn * n2 + ft2
            f0 += g0
            f1 += g1
            f2 += g2
            f[j, 0] -= g0
            f[j, 1] -= g1
            f[j, 2] -= g2
            c0 = n1 * ft2 - n2 * ft1
            c1 = n2 * ft0 - n0 * ft2
            c2 = n0 * ft1 - n1 * ft0
            t0 += li * c0
            t1 += li * c1
            t2 += li * c2
            tq[j, 0] += lj * c0
            tq[j, 1] += lj * c1
            tq[j, 2] += lj * c2
            ov = delta * max(inv2r[i], inv2r[j])
            mo = max(mo, ov)
            maxov[j] = max(maxov[j], ov)
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2
        tq[i, 0] += t0
        tq[i, 1] += t1
        tq[i, 2] += t2
        maxov[i] = mo


@njit(**NJIT_PARALLEL)
def _pair_forces_half_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar,
                               kt_ratio, mu, dt, chunk, groups, cap, hist, valid, f, tq,
                               maxov):
    """Normal and Cundall-Strack forces and torques from the half list (chunks and groups as
    in _pair_forces_half); f, tq and maxov are overwritten, hist (Mh, 3) and valid (Mh,)
    updated (see _half_rows_friction)."""
    n = x.shape[0]
    for i in prange(n):
        for c in range(3):
            f[i, c] = 0.0
            tq[i, c] = 0.0
        maxov[i] = 0.0
    n_tasks = groups.shape[1] - 1
    for phase in range(2):
        for t in prange(n_tasks):
            buf = np.empty(max(cap, 1), np.uint64)
            geo = np.empty((max(cap, 1), 4))
            for k in range(groups[phase, t], groups[phase, t + 1]):
                c = 2 * k + phase
                _half_rows_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn,
                                    estar, kt_ratio, mu, dt, hist, valid, f, tq, maxov,
                                    chunk[c], chunk[c + 1], buf, geo)


@njit(**NJIT_PARALLEL)
def _pair_forces_friction(x, v, w, r, m, start, nbr, law, kn, ce, estar, de, kt_ratio, mu, dt,
                          hist, f, tq, maxov):
    """Normal and Cundall-Strack tangential forces and torques; hist (M, 3) per list entry."""
    n = x.shape[0]
    for i in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        mo = 0.0
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            dist2 = d0 * d0 + d1 * d1 + d2 * d2
            rs = r[i] + r[j]
            if dist2 >= rs * rs:
                hist[p, 0] = 0.0
                hist[p, 1] = 0.0
                hist[p, 2] = 0.0
                continue
            delta, n0, n1, n2 = _pair_geometry(x, j, x[i, 0], x[i, 1], x[i, 2], r[i], r)
            vn = (v[j, 0] - v[i, 0]) * n0 + (v[j, 1] - v[i, 1]) * n1 + (v[j, 2] - v[i, 2]) * n2
            m_eff = m[i] * m[j] / (m[i] + m[j])
            r_eff = r[i] * r[j] / rs
            fn = _normal_force(law, delta, vn, m_eff, r_eff, kn, ce, estar, de)
            # velocity of i relative to j at the contact point, the middle of the overlap:
            # lever arms l_i = r_i - delta/2, l_j = r_j - delta/2 (so that the torques conserve
            # angular momentum exactly)
            li = r[i] - 0.5 * delta
            lj = r[j] - 0.5 * delta
            a0 = li * w[i, 0] + lj * w[j, 0]
            a1 = li * w[i, 1] + lj * w[j, 1]
            a2 = li * w[i, 2] + lj * w[j, 2]
            vc0 = v[i, 0] - v[j, 0] + (a1 * n2 - a2 * n1)
            vc1 = v[i, 1] - v[j, 1] + (a2 * n0 - a0 * n2)
            vc2 = v[i, 2] - v[j, 2] + (a0 * n1 - a1 * n0)
            s_n = _normal_stiffness(law, delta, r_eff, kn, estar)
            kt = kt_ratio * s_n
            eta_t = 0.5 * (ce if law == 0 else de) * math.sqrt(m_eff * s_n)
            ft0, ft1, ft2, s0, s1, s2 = _tangential(vc0, vc1, vc2, n0, n1, n2, hist[p, 0],
                                                    hist[p, 1], hist[p, 2], fn, kt, eta_t, mu,
                                                    dt)
            hist[p, 0] = s0
            hist[p, 1] = s1
            hist[p, 2] = s2
            f0 += -fn * n0 + ft0
            f1 += -fn * n1 + ft1
            f2 += -fn * n2 + ft2
            # torque on i: (l_i n) x F_t
            t0 += li * (n1 * ft2 - n2 * ft1)
            t1 += li * (n2 * ft0 - n0 * ft2)
            t2 += li * (n0 * ft1 - n1 * ft0)
            ov = delta / (2.0 * min(r[i], r[j]))
            if ov > mo:
                mo = ov
        f[i, 0] = f0
        f[i, 1] = f1
        f[i, 2] = f2
        tq[i, 0] = t0
        tq[i, 1] = t1
        tq[i, 2] = t2
        maxov[i] = mo


@njit(**NJIT_PARALLEL)
def _capillary_forces(x, r, start, nbr, gamma, cos_theta, volume, rupture, f):
    """Add liquid-bridge attraction (dem.contact.capillary_force) for pairs closer than rupture."""
    n = x.shape[0]
    for i in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            dist2 = d0 * d0 + d1 * d1 + d2 * d2
            rs = r[i] + r[j]
            if dist2 >= (rs + rupture) * (rs + rupture):
                continue
            dist = math.sqrt(dist2)
            s = dist - rs
            R = 2.0 * r[i] * r[j] / rs
            S = max(s, 0.0) * math.sqrt(R / volume)
            fc = 2.0 * math.pi * R * gamma * cos_theta / (1.0 + 2.1 * S + 10.0 * S * S)
            inv = 1.0 / dist
            f0 += fc * d0 * inv
            f1 += fc * d1 * inv
            f2 += fc * d2 * inv
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2


@njit(**NJIT)
def _half_rows_capillary(x, r, hstart, hnbr, gamma, cos_theta, volume, rupture, f, i0, i1, buf,
                         geo):
    """Rows i0..i1-1 of the half list: liquid-bridge forces (as _capillary_forces), each pair
    once; the bridged entries are collected first (_collect; buf, geo as in _half_rows)."""
    for ii in range(i0, i1):
        i = _U(ii)
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = r[i]
        c = _collect(x, r, hstart, hnbr, i, xi0, xi1, xi2, ri, rupture, buf, geo)
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for k in range(c):
            j = _U(hnbr[buf[k]])
            d0 = geo[k, 0]
            d1 = geo[k, 1]
            d2 = geo[k, 2]
            dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rs = geo[k, 3]
            R = 2.0 * ri * r[j] / rs
            S = max(dist - rs, 0.0) * math.sqrt(R / volume)
            fc = 2.0 * math.pi * R * gamma * cos_theta / (1.0 + 2.1 * S + 10.0 * S * S)
            g = fc / dist
            a0 = g * d0
            a1 = g * d1
            a2 = g * d2
            f0 += a0
            f1 += a1
            f2 += a2
            f[j, 0] -= a0
            f[j, 1] -= a1
            f[j, 2] -= a2
        f[i, 0] += f0
        f[i, 1] += f1
        f[i, 2] += f2


@njit(**NJIT_PARALLEL)
def _capillary_forces_half(x, r, hstart, hnbr, gamma, cos_theta, volume, rupture, chunk, groups,
                           cap, f):
    """Add liquid-bridge attraction from the half list (chunks and groups as in
    _pair_forces_half)."""
    n_tasks = groups.shape[1] - 1
    for phase in range(2):
        for t in prange(n_tasks):
            buf = np.empty(max(cap, 1), np.uint64)
            geo = np.empty((max(cap, 1), 4))
            for k in range(groups[phase, t], groups[phase, t + 1]):
                c = 2 * k + phase
                _half_rows_capillary(x, r, hstart, hnbr, gamma, cos_theta, volume, rupture, f,
                                     chunk[c], chunk[c + 1], buf, geo)


# ---------------------------------------------------------------------------- walls
@njit(**NJIT)
def _wall_contact(x0, x1, x2, ri, planes, k, radii):
    """(overlap, n0, n1, n2) of a particle at (x0, x1, x2) with wall k; n points from the
    particle into the wall. Scalars, not a row x[i]: passing an array view costs 4x the
    kernel's time.

    Walls 0..P-1 are planes (point, inward normal), then cylinders (vertical, axis at x=y=0)."""
    npl = planes.shape[0]
    if k < npl:
        gap = ((x0 - planes[k, 0]) * planes[k, 3] + (x1 - planes[k, 1]) * planes[k, 4]
               + (x2 - planes[k, 2]) * planes[k, 5])
        return ri - gap, -planes[k, 3], -planes[k, 4], -planes[k, 5]
    R = radii[k - npl]
    rho = math.sqrt(x0 * x0 + x1 * x1)
    if rho == 0.0:
        return ri - R, 1.0, 0.0, 0.0
    return ri - (R - rho), x0 / rho, x1 / rho, 0.0


@njit(**NJIT)
def _wall_one(i, x, v, r, m, planes, radii, law, kn, ce, estar, de, f, maxov):
    """Add the frictionless wall contact forces of particle i (the particle's own law, R* =
    r_i, m* = m_i) to f[i]; the overlap to maxov[i]."""
    nw = planes.shape[0] + radii.shape[0]
    for k in range(nw):
        delta, n0, n1, n2 = _wall_contact(x[i, 0], x[i, 1], x[i, 2], r[i], planes, k, radii)
        if delta <= 0.0:
            continue
        vn = -(v[i, 0] * n0 + v[i, 1] * n1 + v[i, 2] * n2)
        fn = _normal_force(law, delta, vn, m[i], r[i], kn, ce, estar, de)
        f[i, 0] -= fn * n0
        f[i, 1] -= fn * n1
        f[i, 2] -= fn * n2
        ov = delta / (2.0 * r[i])
        if ov > maxov[i]:
            maxov[i] = ov


@njit(**NJIT_PARALLEL)
def _wall_forces_frictionless(x, v, r, m, cand, planes, radii, law, kn, ce, estar, de, f,
                              maxov):
    """Add wall contact forces for the candidates ``cand`` (particles within the skin of a
    wall at the last rebuild)."""
    for q in prange(cand.shape[0]):
        _wall_one(_U(cand[q]), x, v, r, m, planes, radii, law, kn, ce, estar, de, f, maxov)


@njit(**NJIT_PARALLEL)
def _wall_forces_friction(x, v, w, r, m, cand, planes, radii, law, kn, ce, estar, de,
                          kt_ratio, mu, dt, hist_w, f, tq, maxov):
    """Wall contacts with Cundall-Strack friction for the candidates; hist_w (N, n_walls, 3)
    (a particle that leaves the candidate list is out of reach: its springs are zero)."""
    nw = planes.shape[0] + radii.shape[0]
    for q in prange(cand.shape[0]):
        i = _U(cand[q])
        for k in range(nw):
            delta, n0, n1, n2 = _wall_contact(x[i, 0], x[i, 1], x[i, 2], r[i], planes, k,
                                            radii)
            if delta <= 0.0:
                hist_w[i, k, 0] = 0.0
                hist_w[i, k, 1] = 0.0
                hist_w[i, k, 2] = 0.0
                continue
            vn = -(v[i, 0] * n0 + v[i, 1] * n1 + v[i, 2] * n2)
            fn = _normal_force(law, delta, vn, m[i], r[i], kn, ce, estar, de)
            li = r[i] - 0.5 * delta
            a0 = li * w[i, 0]
            a1 = li * w[i, 1]
            a2 = li * w[i, 2]
            vc0 = v[i, 0] + (a1 * n2 - a2 * n1)
            vc1 = v[i, 1] + (a2 * n0 - a0 * n2)
            vc2 = v[i, 2] + (a0 * n1 - a1 * n0)
            s_n = _normal_stiffness(law, delta, r[i], kn, estar)
            kt = kt_ratio * s_n
            eta_t = 0.5 * (ce if law == 0 else de) * math.sqrt(m[i] * s_n)
            ft0, ft1, ft2, s0, s1, s2 = _tangential(vc0, vc1, vc2, n0, n1, n2, hist_w[i, k, 0],
                                                    hist_w[i, k, 1], hist_w[i, k, 2], fn, kt,
                                                    eta_t, mu, dt)
            hist_w[i, k, 0] = s0
            hist_w[i, k, 1] = s1
            hist_w[i, k, 2] = s2
            f[i, 0] += -fn * n0 + ft0
            f[i, 1] += -fn * n1 + ft1
            f[i, 2] += -fn * n2 + ft2
            tq[i, 0] += li * (n1 * ft2 - n2 * ft1)
            tq[i, 1] += li * (n2 * ft0 - n0 * ft2)
            tq[i, 2] += li * (n0 * ft1 - n1 * ft0)
            ov = delta / (2.0 * r[i])
            if ov > maxov[i]:
                maxov[i] = ov


# ---------------------------------------------------------------------------- integration
@njit(**NJIT)
def _kick_one(i, v, f, inv_m, g, drag, half_dt):
    for c in range(3):
        v[i, c] += half_dt * ((f[i, c] - drag * v[i, c]) * inv_m[i] + g[c])


@njit(**NJIT_PARALLEL)
def _kick(v, f, inv_m, g, drag, half_dt, active):
    """v += half_dt (f / m + g - drag v / m)."""
    for ii in prange(v.shape[0]):
        i = _U(ii)
        if active[i]:
            _kick_one(i, v, f, inv_m, g, drag, half_dt)


@njit(**NJIT_PARALLEL)
def _kick_rot(w, tq, inv_I, half_dt, active):
    """w += half_dt tq / I (spheres: no orientation to track)."""
    for ii in prange(w.shape[0]):
        i = _U(ii)
        if not active[i]:
            continue
        for c in range(3):
            w[i, c] += half_dt * tq[i, c] * inv_I[i]


@njit(**NJIT_PARALLEL)
def _kick_drift(x, v, f, inv_m, g, drag, half_dt, dt, active, x_ref, disp2):
    """The first half of a velocity-Verlet step in one pass over the particles:
    v += half_dt (f / m + g - drag v / m), then x += dt v; disp2[i] = |x - x_ref|^2 [m2].
    Returns max(disp2), the Verlet-skin criterion."""
    n = x.shape[0]
    for ii in prange(n):
        i = _U(ii)
        if not active[i]:
            disp2[i] = 0.0
            continue
        s = 0.0
        for c in range(3):
            v[i, c] += half_dt * ((f[i, c] - drag * v[i, c]) * inv_m[i] + g[c])
            x[i, c] += dt * v[i, c]
            d = x[i, c] - x_ref[i, c]
            s += d * d
        disp2[i] = s
    return disp2.max() if n else 0.0


@njit(**NJIT)
def _scan(x, r, active, maxov, planes, radii, top):
    """One pass for the engine's periodic check: (i_maxov, i_nonfinite, plane k and particle
    of a breach, particle through a cylinder, number above the open top); -1 where none.
    A centre beyond a wall by more than its radius went through it."""
    n = x.shape[0]
    i_mo = 0
    i_nan = -1
    k_pl = -1
    i_pl = -1
    i_cy = -1
    n_top = 0
    for i in range(n):
        if maxov[i] > maxov[i_mo]:
            i_mo = i
        if not active[i]:
            continue
        x0 = x[i, 0]
        x1 = x[i, 1]
        x2 = x[i, 2]
        if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)):
            if i_nan < 0:
                i_nan = i
            continue
        for k in range(planes.shape[0]):
            gap = ((x0 - planes[k, 0]) * planes[k, 3] + (x1 - planes[k, 1]) * planes[k, 4]
                   + (x2 - planes[k, 2]) * planes[k, 5])
            if gap < -r[i] and i_pl < 0:
                k_pl = k
                i_pl = i
        rho = math.sqrt(x0 * x0 + x1 * x1)
        for k in range(radii.shape[0]):
            if rho > radii[k] + r[i] and i_cy < 0:
                i_cy = i
        if x2 > top:
            n_top += 1
    return i_mo, i_nan, k_pl, i_pl, i_cy, n_top


# ---------------------------------------------------------------------------- probes
@njit(**NJIT)
def _binned_mean_az(x, f, inv_m, active, axis_x, axis_y, surface_z, r_width, z_width, nr, nz,
                    sums, counts):
    """Per (r, z) bin: sum of the vertical contact acceleration f_z / m and the count.

    r = horizontal distance from the axis, z measured down from surface_z; serial and in index
    order, so the sums are reproducible to the last bit."""
    sums[:, :] = 0.0
    counts[:, :] = 0
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        dz = surface_z - x[i, 2]
        if dz < 0.0:
            continue
        kz = int(dz / z_width)
        if kz >= nz:
            continue
        dx = x[i, 0] - axis_x
        dy = x[i, 1] - axis_y
        kr = int(math.sqrt(dx * dx + dy * dy) / r_width)
        if kr >= nr:
            continue
        sums[kr, kz] += f[i, 2] * inv_m[i]
        counts[kr, kz] += 1


@njit(**NJIT_PARALLEL)
def _elastic_energy(x, r, start, nbr, active, planes, radii, law, kn, estar):
    """Elastic energy stored in the contacts [J] (pairs counted once, walls once)."""
    n = x.shape[0]
    e = np.zeros(n)
    nw = planes.shape[0] + radii.shape[0]
    for i in prange(n):
        if not active[i]:
            continue
        s = 0.0
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            rs = r[i] + r[j]
            delta = rs - math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if delta > 0.0:
                if law == 0:
                    s += 0.25 * kn * delta * delta  # half of 1/2 k delta^2: each pair twice
                else:
                    s += 0.5 * (8.0 / 15.0) * estar * math.sqrt(r[i] * r[j] / rs) * delta ** 2.5
        for k in range(nw):
            delta, n0, n1, n2 = _wall_contact(x[i, 0], x[i, 1], x[i, 2], r[i], planes, k,
                                            radii)
            if delta > 0.0:
                if law == 0:
                    s += 0.5 * kn * delta * delta
                else:
                    s += (8.0 / 15.0) * estar * math.sqrt(r[i]) * delta ** 2.5
        e[i] = s
    return e.sum()
