"""Liquid bridges (the force of :func:`dem.contact.capillary_force`): full-list and half-list
kernels.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U, _collect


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
