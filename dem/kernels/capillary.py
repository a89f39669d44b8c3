"""Liquid bridges (the force of :func:`dem.contact.capillary_force`): full-list and half-list
kernels.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U, _collect
from .laws import _capillary_pair, _capillary_plane
from .walls import _wall_contact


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
            fc = _capillary_pair(dist - rs, 2.0 * r[i] * r[j] / rs, gamma * cos_theta, volume)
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
            fc = _capillary_pair(dist - rs, 2.0 * ri * r[j] / rs, gamma * cos_theta, volume)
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


@njit(**NJIT)
def _capillary_wall_one(i, x, r, planes, radii, gc, volume, rupture, f):
    """Add the sphere-wall liquid bridges of particle i to f[i] (``gc`` = gamma cos(theta)
    [N/m]; see _capillary_walls)."""
    nw = planes.shape[0] + radii.shape[0]
    for k in range(nw):
        delta, n0, n1, n2 = _wall_contact(x[i, 0], x[i, 1], x[i, 2], r[i], planes, k, radii)
        s = -delta
        if s >= rupture:
            continue
        fc = _capillary_plane(s, r[i], gc, volume)
        f[i, 0] += fc * n0
        f[i, 1] += fc * n1
        f[i, 2] += fc * n2


@njit(**NJIT_PARALLEL)
def _capillary_walls(x, r, cand, planes, radii, gamma, cos_theta, volume, rupture, f):
    """Add the sphere-wall liquid bridges (dem.contact.capillary_force_wall) of the wall
    candidates ``cand``: planes, and cylinders as the plane tangent at the nearest point (their
    radius is many grain radii); each wall within the rupture distance pulls the particle
    towards it."""
    gc = gamma * cos_theta
    for q in prange(cand.shape[0]):
        _capillary_wall_one(_U(cand[q]), x, r, planes, radii, gc, volume, rupture, f)
