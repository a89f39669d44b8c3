"""Slow, obviously-correct reference code for the DEM kernels (O(N^2), pure Python)."""

import math

import numpy as np

from dem.contact import capillary_force, hertz_force, hooke_force


def naive_forces(x, v, r, m, law, kn=0.0, ce=0.0, estar=0.0, de=0.0, cohesion=None):
    """Normal contact (+ capillary) force on every particle by looping over all pairs."""
    n = len(r)
    f = np.zeros((n, 3))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            d = x[j] - x[i]
            dist = math.sqrt(d @ d)
            nv = d / dist
            delta = r[i] + r[j] - dist
            if delta > 0:
                vn = (v[j] - v[i]) @ nv
                m_eff = m[i] * m[j] / (m[i] + m[j])
                if law == 0:
                    fn = hooke_force(delta, vn, kn, m_eff, ce)
                else:
                    fn = hertz_force(delta, vn, estar, r[i] * r[j] / (r[i] + r[j]), m_eff, de)
                f[i] -= fn * nv
            if cohesion is not None:
                gam, cos_t, vol, rup = cohesion
                f[i] += capillary_force(-delta, r[i], r[j], gam, cos_t, vol, rup) * nv
    return f
