"""Velocity Verlet: the half-kicks (translation, rotation), the drift with the Verlet-skin
criterion, and the periodic scan for instabilities, wall breaches and the open top.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

from numba import njit, prange

from ..config import NJIT, NJIT_PARALLEL
from .cells import _U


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


@njit(**NJIT)
def _kick_rot_one(i, w, tq, inv_I, half_dt):
    for c in range(3):
        w[i, c] += half_dt * tq[i, c] * inv_I[i]


@njit(**NJIT_PARALLEL)
def _kick_rot(w, tq, inv_I, half_dt, active):
    """w += half_dt tq / I (spheres: no orientation to track)."""
    for ii in prange(w.shape[0]):
        i = _U(ii)
        if not active[i]:
            continue
        _kick_rot_one(i, w, tq, inv_I, half_dt)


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
