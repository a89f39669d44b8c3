"""Coulomb friction with Cundall-Strack springs (contact history): half-list and full-list
kernels (forces and torques).

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U, _geo_normal, _pair_geometry
from .laws import _capillary_pair, _half_normal, _normal_force, _normal_stiffness, _tangential


@njit(**NJIT)
def _half_rows_friction(x, v, w, r, inv2r, hstart, hnbr, damp, reff, law, kn, estar, kt_ratio,
                        mu, dt, hist, valid, f, tq, maxov, i0, i1, buf, geo, rupture, gc,
                        volume):
    """Rows i0..i1-1 of the half list with Cundall-Strack friction (the pair terms of
    _pair_forces_friction, computed once: j gets -F and the torque l_j (n x F_t), n from i to
    j). hist: (Mh, 3), i relative to j, holds an entry's spring where valid[p] (uint8) is 1;
    an entry out of contact becomes invalid (its spring is zero), so that the springs of the
    many entries out of contact are neither read nor written (a reset pass over all of them
    cost a fifth of the kernel's time). buf, geo: scratch as in _half_rows.

    With liquid bridges (``rupture`` > 0 [m]; ``gc`` = gamma cos(theta) [N/m], ``volume``
    [m3]) the entries within the rupture distance are collected too and get the bridge force
    of _half_rows_capillary in the same pass (the contact and friction terms only where the
    spheres touch); ``rupture`` = 0: dry, the entries in contact only, as before."""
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
            valid[p] &= np.uint8(touch)
            buf[c] = p
            geo[c, 0] = d0
            geo[c, 1] = d1
            geo[c, 2] = d2
            geo[c, 3] = rs
            reach = rs + rupture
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
                               maxov, rupture, gc, volume):
    """Normal and Cundall-Strack forces and torques from the half list (chunks and groups as
    in _pair_forces_half); f, tq and maxov are overwritten, hist (Mh, 3) and valid (Mh,)
    updated (see _half_rows_friction). ``rupture`` > 0 [m]: the liquid bridges in the same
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
                                    chunk[c], chunk[c + 1], buf, geo, rupture, gc, volume)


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
