"""Particle-wall contacts: planes and vertical cylinders, frictionless or with Cundall-Strack
friction (the particle's own law, R* = r_i, m* = m_i).

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U
from .laws import _normal_force, _normal_stiffness, _tangential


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


@njit(**NJIT)
def _wall_friction_one(i, x, v, w, r, m, planes, radii, law, kn, ce, estar, de, kt_ratio, mu,
                       dt, hist_w, f, tq, maxov):
    """Add the wall contacts of particle i with Cundall-Strack friction to f[i] and tq[i]
    (springs hist_w[i]; a wall out of contact zeroes its spring); the overlap to maxov[i]."""
    nw = planes.shape[0] + radii.shape[0]
    for k in range(nw):
        delta, n0, n1, n2 = _wall_contact(x[i, 0], x[i, 1], x[i, 2], r[i], planes, k, radii)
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


@njit(**NJIT_PARALLEL)
def _wall_forces_friction(x, v, w, r, m, cand, planes, radii, law, kn, ce, estar, de,
                          kt_ratio, mu, dt, hist_w, f, tq, maxov):
    """Wall contacts with Cundall-Strack friction for the candidates; hist_w (N, n_walls, 3)
    (a particle that leaves the candidate list is out of reach: its springs are zero)."""
    for q in prange(cand.shape[0]):
        _wall_friction_one(_U(cand[q]), x, v, w, r, m, planes, radii, law, kn, ce, estar, de,
                           kt_ratio, mu, dt, hist_w, f, tq, maxov)
