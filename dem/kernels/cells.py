"""Cell list, Verlet neighbour list (full, CSR), the half list derived from it, the carrying
over of tangential springs between lists, and the pair geometry both kinds of list share.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL

#: Row indices in the hot loops are cast to unsigned: numba adds a negative-index wrap-around
#: (a compare and select) to every access with a signed index and none with an unsigned one.
#: On the paper bed's pair kernel, 1 thread: 2.39 -> 1.89 ms, bit-identical forces
#: (benchmarks/dem_throughput.py shows the whole step). Keep arithmetic on these indices in
#: unsigned operands: numba types uint64 + int64 as int64.
_U = np.uint64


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
# of the last rebuild, so that a restart rebuilds the same list: dem.checkpoint.load_checkpoint).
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
