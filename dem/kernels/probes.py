"""Probes on the state: the binned vertical contact acceleration and the stored elastic energy.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .walls import _wall_contact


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
