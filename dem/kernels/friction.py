"""Coulomb friction with Cundall-Strack springs (contact history): half-list and full-list
kernels (forces and torques). The half-list pass the engine runs works in blocks of contacts
(_half_rows_friction_blocked: scan, gather, one vectorised loop, scatter); the row-by-row
kernel (_half_rows_friction) is its reference and does the rows longer than a block.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U, _geo_normal, _pair_geometry
from .laws import _capillary_pair, _half_normal, _normal_force, _normal_stiffness, _tangential
from .prefetch import _prefetch

#: the flags of a half-list entry (valid[p]): a spring is stored; a liquid bridge holds
#: (bridges that form on contact only)
_SPRING = np.uint8(1)
_BRIDGE = np.uint8(2)


@njit(inline="always", **NJIT)
def _bond_update(valid, p, touch, within):
    """A bridge that forms on contact (Lian et al. 1993): entry p is bridged when its spheres
    touch, or when it was bridged and is still within the rupture distance; it breaks
    beyond. Clears the spring flag of an entry out of contact. Returns 1 where bridged, else
    0. (Bit operations, no branches, inlined by numba: with short-circuit logic and as a call
    the scan of a wet layer's pass took 25 % longer than with bridges within reach.)"""
    vp = valid[p]
    t = np.uint8(touch)
    b = t | (np.uint8(within) & (vp >> 1))  # (vp >> 1): the bridge bit
    valid[p] = (vp & t) | (b << 1)
    return b


@njit(**NJIT)
def _half_rows_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                        mu, dt, hist, valid, f, tq, maxov, i0, i1, buf, geo, rupture, gc,
                        volume, on_contact):
    """Rows i0..i1-1 of the half list with Cundall-Strack friction (the pair terms of
    _pair_forces_friction, computed once: j gets -F and the torque l_j (n x F_t), n from i to
    j). hist: (Mh, 3), i relative to j, holds an entry's spring where valid[p] (uint8) is 1;
    an entry out of contact becomes invalid (its spring is zero), so that the springs of the
    many entries out of contact are neither read nor written (a reset pass over all of them
    cost a fifth of the kernel's time). buf, geo: scratch as in _half_rows.

    With liquid bridges (``rupture`` > 0 [m]; ``gc`` = gamma cos(theta) [N/m], ``volume``
    [m3]) the bridged entries are collected too and get the bridge force of
    _half_rows_capillary in the same pass (the contact and friction terms only where the
    spheres touch); ``rupture`` = 0: dry, the entries in contact only, as before. Bridged:
    every entry within the rupture distance; with ``on_contact``, only those whose spheres
    touch or whose bridge formed at an earlier contact and has not broken since (Lian et al.
    1993: a bridge forms on contact and breaks beyond the rupture distance). valid[p] holds
    the two flags: bit 0 the spring, bit 1 the bridge (on_contact only)."""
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
            dd = d0 * d0 + d1 * d1 + d2 * d2
            touch = dd < rs * rs
            reach = rs + rupture
            buf[c] = p
            geo[c, 0] = d0
            geo[c, 1] = d1
            geo[c, 2] = d2
            geo[c, 3] = rs
            if on_contact:
                c += _U(_bond_update(valid, p, touch, dd < reach * reach))
            else:
                valid[p] &= np.uint8(touch)
                c += _U(dd < reach * reach)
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
            if rupture > 0.0:
                # the bridge (as _half_rows_capillary: separation -delta, pulling i along n
                # towards j), then contact and friction only where the spheres touch
                rs = geo[k, 3]
                # 2 R* = 2 r_i r_j / (r_i + r_j), as _half_rows_capillary has it, bit for bit
                fc = _capillary_pair(-delta, 2.0 * reff[p], gc, volume)
                a0 = fc * n0
                a1 = fc * n1
                a2 = fc * n2
                f0 += a0
                f1 += a1
                f2 += a2
                f[j, 0] -= a0
                f[j, 1] -= a1
                f[j, 2] -= a2
                dk0 = geo[k, 0]
                dk1 = geo[k, 1]
                dk2 = geo[k, 2]
                if not dk0 * dk0 + dk1 * dk1 + dk2 * dk2 < rs * rs:
                    continue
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
            if valid[p] & _SPRING:
                h0 = hist[p, 0]
                h1 = hist[p, 1]
                h2 = hist[p, 2]
            else:  # a new contact
                h0 = 0.0
                h1 = 0.0
                h2 = 0.0
                valid[p] |= _SPRING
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


#: Contacts one block of the blocked half-list pass holds. Its scratch is a structure of
#: arrays (one row of _BLOCK values per field, 33 + 8 fields: 21 kB), so that the arithmetic
#: of a block's contacts is one loop over contiguous arrays that LLVM vectorises (4 contacts
#: a ymm instruction: the square roots and divisions of the spring and the Coulomb cap run
#: side by side instead of one after another). The fields' offsets are compile-time
#: constants: with the rows' stride a run-time value LLVM gave up ("too many memory checks
#: needed"). 64, 128, 256 contacts: 2.45, 2.52, 2.56 ms a pass (paper bed, 1 thread).
_BLOCK = 64
# contact block: geometry (d = x_j - x_i, r_i + r_j); gathered (v_i - v_j, w_i, w_j, r_i,
# r_j, spring, damping constant, R*, max(1/2r)); computed (force on i, n x F_t, lever arms,
# spring, overlap/d)
(_D0, _D1, _D2, _RS, _E0, _E1, _E2, _WI0, _WI1, _WI2, _WJ0, _WJ1, _WJ2, _RI, _RJ, _H0, _H1,
 _H2, _DAMP, _REFF, _INV2R, _G0, _G1, _G2, _C0, _C1, _C2, _LI, _LJ, _S0, _S1, _S2,
 _OV) = (_U(k * _BLOCK) for k in range(33))
_NFIELD = 33
# bridge block: geometry, R*; computed: the bridge force on i
(_B_D0, _B_D1, _B_D2, _B_RS, _B_REFF, _B_A0, _B_A1, _B_A2) = (_U(k * _BLOCK) for k in range(8))
_NFIELD_B = 8
#: Software prefetch in the blocked pass's scan (see :mod:`.prefetch`), in rows or particles
#: ahead of row i: the next layer of cells' particles (_AHEAD_NEXT beyond the place that
#: matches i's in that layer: the j of later rows of this layer), this layer's (_AHEAD_SAME)
#: and the half list's streams (entries, springs, pair constants and flags of the row
#: _AHEAD_ROWS on). On the paper bed (AMD EPYC, 1 thread, the pass alone, pairwise medians of
#: 12-14 alternating rounds): next layer 16 / 96 / 128 / 192 / 320 particles ahead: 0.95 /
#: 0.85 / 0.99 / 0.86 / 0.89 of the pass without (the machine's speed moved between runs);
#: with the streams 0.87-0.91, and the same layer too 0.81-0.90 (2 threads 0.91-0.99).
_AHEAD_NEXT = 128
_AHEAD_SAME = 160
_AHEAD_ROWS = 16
# the per-contact laws inlined by numba itself: a call to a jitted function keeps its error
# status check (a switch), and LLVM does not vectorise a loop with one
_half_normal_inline = njit(inline="always", **NJIT)(_half_normal.py_func)
_tangential_inline = njit(inline="always", **NJIT)(_tangential.py_func)
_capillary_pair_inline = njit(inline="always", **NJIT)(_capillary_pair.py_func)


@njit(**NJIT)
def _block_contacts(G, nc, law, kn, estar, kt_ratio, mu, dt, gc, volume):
    """The forces of a block's nc contacts (fields of G: see _BLOCK): the arithmetic of
    _half_rows_friction, contact by contact the same operations (dry, the same results bit
    for bit), in one loop without memory dependences between contacts. ``gc`` > 0 [N/m]:
    the force on i includes the bridge's contact value (_capillary_pair at separation
    -delta < 0, bridge ``volume`` [m3])."""
    for k in range(nc):
        d0 = G[_D0 + k]
        d1 = G[_D1 + k]
        d2 = G[_D2 + k]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 1.0 / dist
        delta = G[_RS + k] - dist
        n0 = d0 * inv
        n1 = d1 * inv
        n2 = d2 * inv
        e0 = G[_E0 + k]
        e1 = G[_E1 + k]
        e2 = G[_E2 + k]
        vn = -(e0 * n0 + e1 * n1 + e2 * n2)  # (v_j - v_i).n
        damp = G[_DAMP + k]
        fn, sq, q4 = _half_normal_inline(law, kn, estar, damp, G[_REFF + k], delta, vn)
        s_n = kn if law == 0 else 2.0 * estar * sq  # tangent stiffness S_n [N/m]
        eta_t = 0.5 * damp * q4
        li = G[_RI + k] - 0.5 * delta
        lj = G[_RJ + k] - 0.5 * delta
        a0 = li * G[_WI0 + k] + lj * G[_WJ0 + k]
        a1 = li * G[_WI1 + k] + lj * G[_WJ1 + k]
        a2 = li * G[_WI2 + k] + lj * G[_WJ2 + k]
        ft0, ft1, ft2, s0, s1, s2 = _tangential_inline(
            e0 + (a1 * n2 - a2 * n1), e1 + (a2 * n0 - a0 * n2), e2 + (a0 * n1 - a1 * n0),
            n0, n1, n2, G[_H0 + k], G[_H1 + k], G[_H2 + k], fn, kt_ratio * s_n, eta_t, mu, dt)
        G[_S0 + k] = s0
        G[_S1 + k] = s1
        G[_S2 + k] = s2
        g0 = -fn * n0 + ft0
        g1 = -fn * n1 + ft1
        g2 = -fn * n2 + ft2
        if gc > 0.0:
            fc = _capillary_pair_inline(-delta, 2.0 * G[_REFF + k], gc, volume)
            g0 += fc * n0
            g1 += fc * n1
            g2 += fc * n2
        G[_G0 + k] = g0
        G[_G1 + k] = g1
        G[_G2 + k] = g2
        G[_C0 + k] = n1 * ft2 - n2 * ft1
        G[_C1 + k] = n2 * ft0 - n0 * ft2
        G[_C2 + k] = n0 * ft1 - n1 * ft0
        G[_LI + k] = li
        G[_LJ + k] = lj
        G[_OV + k] = delta * G[_INV2R + k]


@njit(**NJIT)
def _block_bridges(GB, nb, gc, volume):
    """The liquid-bridge forces on i of a block's nb bridges between spheres that do not
    touch (as _half_rows_friction: separation -delta, along n towards j), in one vectorised
    loop."""
    for k in range(nb):
        d0 = GB[_B_D0 + k]
        d1 = GB[_B_D1 + k]
        d2 = GB[_B_D2 + k]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 1.0 / dist
        fc = _capillary_pair(dist - GB[_B_RS + k], 2.0 * GB[_B_REFF + k], gc, volume)
        GB[_B_A0 + k] = fc * (d0 * inv)
        GB[_B_A1 + k] = fc * (d1 * inv)
        GB[_B_A2 + k] = fc * (d2 * inv)


@njit(inline="always", **NJIT)
def _prefetch_particle(a, x, v, w, f, tq):
    """Prefetch particle a's position, velocity, spin, force and torque rows."""
    _prefetch(x, a)
    _prefetch(v, a)
    _prefetch(w, a)
    _prefetch(f, a)
    _prefetch(tq, a)


@njit(**NJIT)
def _half_rows_friction_blocked(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar,
                                kt_ratio, mu, dt, hist, valid, f, tq, maxov, i0, i1, G, P, J,
                                GB, PB, JB, RI, RE, REB, buf, geo, rupture, gc, volume,
                                on_contact, i2, prefetch):
    """Rows i0..i1-1 of the half list with friction (and bridges where ``rupture`` > 0), in
    blocks of up to _BLOCK contacts and _BLOCK bridges: (1) the rows' entries are scanned as
    in _half_rows_friction (contacts into G, P, J; bridges between spheres that do not touch
    into GB, PB, JB; row i's ends in RE, REB); (2) the contacts' particle data and springs
    are gathered into G; (3) _block_contacts (with the bridge of a contact) and
    _block_bridges compute every force of the block; (4) the forces are added row by row, in
    the rows' order: to i its row's bridges, then its contacts; to j the opposite. Dry, the
    results are those of _half_rows_friction bit for bit; with bridges a row's forces are
    summed in another order, the same to rounding. A row with more entries than a block
    holds is done by _half_rows_friction (buf, geo).

    ``prefetch``: while scanning row i, ask for the data of the rows and particles ahead
    (_AHEAD_NEXT, _AHEAD_SAME, _AHEAD_ROWS; no effect on the results), the next layer's being
    rows i1..i2-1 (i2 = i1: none)."""
    ii = i0
    last = x.shape[0] - 1
    last_entry = hnbr.shape[0] - 1
    pf = prefetch and last_entry >= 0
    scale = (i2 - i1) / max(i1 - i0, 1)  # rows of the next layer per row of this one
    while ii < i1:
        # (1) scan rows into the block
        nc = _U(0)
        nb = _U(0)
        nr = _U(0)
        while ii < i1 and nr < _U(_BLOCK):
            i = _U(ii)
            lo = _U(hstart[i])
            hi = _U(hstart[ii + 1])
            if hi - lo > _U(_BLOCK) - max(nc, nb):
                break
            if pf:
                _prefetch_particle(_U(min(i1 + int((ii - i0) * scale) + _AHEAD_NEXT, last)),
                                   x, v, w, f, tq)
                _prefetch_particle(_U(min(ii + _AHEAD_SAME, last)), x, v, w, f, tq)
                q = _U(min(hstart[min(ii + _AHEAD_ROWS, i1)], last_entry))
                _prefetch(hnbr, q)
                _prefetch(hist, q)
                _prefetch(hist, _U(min(q + _U(3), _U(last_entry))))
                _prefetch(damp, q)
                _prefetch(reff, q)
                _prefetch(valid, q)
            xi0 = x[i, 0]
            xi1 = x[i, 1]
            xi2 = x[i, 2]
            ri = r[i]
            for p in range(lo, hi):
                j = _U(hnbr[p])
                d0 = x[j, 0] - xi0
                d1 = x[j, 1] - xi1
                d2 = x[j, 2] - xi2
                rs = ri + r[j]
                dd = d0 * d0 + d1 * d1 + d2 * d2
                touch = dd < rs * rs
                P[nc] = p
                J[nc] = j
                G[_D0 + nc] = d0
                G[_D1 + nc] = d1
                G[_D2 + nc] = d2
                G[_RS + nc] = rs
                nc += _U(touch)
                if rupture > 0.0:
                    PB[nb] = p
                    JB[nb] = j
                    GB[_B_D0 + nb] = d0
                    GB[_B_D1 + nb] = d1
                    GB[_B_D2 + nb] = d2
                    GB[_B_RS + nb] = rs
                    reach = rs + rupture
                    within = dd < reach * reach
                    if on_contact:
                        nb += _U(_bond_update(valid, p, touch, within)) - _U(touch)
                    else:
                        valid[p] &= np.uint8(touch)
                        nb += _U(within) - _U(touch)  # touching: with the contact
                else:
                    valid[p] &= np.uint8(touch)
            RI[nr] = i
            RE[nr] = nc
            REB[nr] = nb
            nr += _U(1)
            ii += 1
        if nr == 0:  # a row longer than a block
            _half_rows_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar,
                                kt_ratio, mu, dt, hist, valid, f, tq, maxov, ii, ii + 1, buf,
                                geo, rupture, gc, volume, on_contact)
            ii += 1
            continue
        # (2) gather
        k0 = _U(0)
        for q in range(nr):
            i = RI[q]
            for k in range(k0, RE[q]):
                p = P[k]
                j = J[k]
                G[_E0 + k] = v[i, 0] - v[j, 0]
                G[_E1 + k] = v[i, 1] - v[j, 1]
                G[_E2 + k] = v[i, 2] - v[j, 2]
                G[_WI0 + k] = w[i, 0]
                G[_WI1 + k] = w[i, 1]
                G[_WI2 + k] = w[i, 2]
                G[_WJ0 + k] = w[j, 0]
                G[_WJ1 + k] = w[j, 1]
                G[_WJ2 + k] = w[j, 2]
                G[_RI + k] = r[i]
                G[_RJ + k] = r[j]
                if valid[p] & _SPRING:
                    G[_H0 + k] = hist[p, 0]
                    G[_H1 + k] = hist[p, 1]
                    G[_H2 + k] = hist[p, 2]
                else:  # a new contact
                    G[_H0 + k] = 0.0
                    G[_H1 + k] = 0.0
                    G[_H2 + k] = 0.0
                G[_DAMP + k] = damp[p]
                G[_REFF + k] = reff[p]
                G[_INV2R + k] = max(inv2r[i], inv2r[j])
            k0 = RE[q]
        for k in range(nb):
            GB[_B_REFF + k] = reff[PB[k]]
        # (3) compute
        _block_contacts(G, nc, law, kn, estar, kt_ratio, mu, dt, gc if rupture > 0.0 else 0.0,
                        volume)
        if nb > 0:
            _block_bridges(GB, nb, gc, volume)
        # (4) scatter, row by row
        k0 = _U(0)
        kb = _U(0)
        for q in range(nr):
            i = RI[q]
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            t0 = 0.0
            t1 = 0.0
            t2 = 0.0
            for k in range(kb, REB[q]):
                j = JB[k]
                a0 = GB[_B_A0 + k]
                a1 = GB[_B_A1 + k]
                a2 = GB[_B_A2 + k]
                f0 += a0
                f1 += a1
                f2 += a2
                f[j, 0] -= a0
                f[j, 1] -= a1
                f[j, 2] -= a2
            kb = REB[q]
            mo = maxov[i]
            for k in range(k0, RE[q]):
                p = P[k]
                j = J[k]
                valid[p] |= _SPRING
                hist[p, 0] = G[_S0 + k]
                hist[p, 1] = G[_S1 + k]
                hist[p, 2] = G[_S2 + k]
                g0 = G[_G0 + k]
                g1 = G[_G1 + k]
                g2 = G[_G2 + k]
                f0 += g0
                f1 += g1
                f2 += g2
                f[j, 0] -= g0
                f[j, 1] -= g1
                f[j, 2] -= g2
                c0 = G[_C0 + k]
                c1 = G[_C1 + k]
                c2 = G[_C2 + k]
                li = G[_LI + k]
                lj = G[_LJ + k]
                t0 += li * c0
                t1 += li * c1
                t2 += li * c2
                tq[j, 0] += lj * c0
                tq[j, 1] += lj * c1
                tq[j, 2] += lj * c2
                ov = G[_OV + k]
                mo = max(mo, ov)
                maxov[j] = max(maxov[j], ov)
            k0 = RE[q]
            f[i, 0] += f0
            f[i, 1] += f1
            f[i, 2] += f2
            tq[i, 0] += t0
            tq[i, 1] += t1
            tq[i, 2] += t2
            maxov[i] = mo


@njit(**NJIT)
def _block_scratch(cap):
    """The scratch of one task of the blocked pass, in _half_rows_friction_blocked's argument
    order: (G, P, J, GB, PB, JB, RI, RE, REB, buf, geo); ``cap``: the longest row (buf, geo:
    the row kernel's, for rows longer than a block)."""
    return (np.empty(_NFIELD * _BLOCK), np.empty(_BLOCK, np.uint64),
            np.empty(_BLOCK, np.uint64), np.empty(_NFIELD_B * _BLOCK),
            np.empty(_BLOCK, np.uint64), np.empty(_BLOCK, np.uint64),
            np.empty(_BLOCK, np.uint64), np.empty(_BLOCK, np.uint64),
            np.empty(_BLOCK, np.uint64), np.empty(max(cap, 1), np.uint64),
            np.empty((max(cap, 1), 4)))


@njit(**NJIT_PARALLEL)
def _pair_forces_half_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar,
                               kt_ratio, mu, dt, chunk, groups, cap, hist, valid, f, tq,
                               maxov, rupture, gc, volume, on_contact, prefetch):
    """Normal and Cundall-Strack forces and torques from the half list (chunks and groups as
    in _pair_forces_half); f, tq and maxov are overwritten, hist (Mh, 3) and valid (Mh,)
    updated (see _half_rows_friction), in blocks (_half_rows_friction_blocked). ``rupture``
    > 0 [m]: the liquid bridges in the same pass (gamma cos(theta) = ``gc`` [N/m], bridge
    ``volume`` [m3]; ``on_contact``: bridges form on contact, see _half_rows_friction); 0:
    dry. Dry, the same results bit for bit as _pair_forces_half_friction_rows (the reference:
    row by row). ``prefetch``: software prefetch in the scan (the engine's choice; the same
    results either way)."""
    n = x.shape[0]
    for i in prange(n):
        for c in range(3):
            f[i, c] = 0.0
            tq[i, c] = 0.0
        maxov[i] = 0.0
    n_tasks = groups.shape[1] - 1
    for phase in range(2):
        for t in prange(n_tasks):
            G, P, J, GB, PB, JB, RI, RE, REB, buf, geo = _block_scratch(cap)
            for k in range(groups[phase, t], groups[phase, t + 1]):
                c = 2 * k + phase
                _half_rows_friction_blocked(
                    x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio, mu,
                    dt, hist, valid, f, tq, maxov, chunk[c], chunk[c + 1], G, P, J, GB, PB, JB,
                    RI, RE, REB, buf, geo, rupture, gc, volume, on_contact,
                    chunk[min(c + 2, chunk.shape[0] - 1)], prefetch)


@njit(**NJIT_PARALLEL)
def _pair_forces_half_friction_rows(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn,
                                    estar, kt_ratio, mu, dt, chunk, groups, cap, hist, valid,
                                    f, tq, maxov, rupture, gc, volume, on_contact):
    """The reference of _pair_forces_half_friction: the same pass row by row
    (_half_rows_friction), without blocks; f, tq and maxov are overwritten, hist (Mh, 3) and
    valid (Mh,) updated. ``rupture`` > 0 [m]: the liquid bridges in the same
    pass (gamma cos(theta) = ``gc`` [N/m], bridge ``volume`` [m3]); 0: dry."""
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
                                    chunk[c], chunk[c + 1], buf, geo, rupture, gc, volume,
                                    on_contact)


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
