"""Per-contact laws on scalars: the normal force (hooke, hertz) and its stiffness, with the
per-pair constants of the half list, and the Cundall-Strack tangential spring (equations in
:mod:`dem.contact`).

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import math

from numba import njit

from ..config import NJIT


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
def _capillary_pair(s, R, gamma_cos, volume):
    """Liquid-bridge force between two spheres at separation s [m] (dem.contact.capillary_force,
    Willett et al. 2000 with the half separation): 2 pi R gamma cos(theta) / (1 + 2.1 S+ +
    10 S+^2), S+ = (s / 2) sqrt(R / V); s <= 0 gives the contact value. The caller checks the
    rupture distance."""
    S = 0.5 * max(s, 0.0) * math.sqrt(R / volume)
    return 2.0 * math.pi * R * gamma_cos / (1.0 + 2.1 * S + 10.0 * S * S)


@njit(**NJIT)
def _capillary_plane(s, r, gamma_cos, volume):
    """Liquid-bridge force between a sphere of radius r and a plane at separation s [m]
    (dem.contact.capillary_force_wall): 4 pi r gamma cos(theta) / (1 + s / d),
    d = -s + sqrt(s^2 + V / (pi r)). The caller checks the rupture distance."""
    if s <= 0.0:
        return 4.0 * math.pi * r * gamma_cos
    d = -s + math.sqrt(s * s + volume / (math.pi * r))
    return 4.0 * math.pi * r * gamma_cos / (1.0 + s / d)
