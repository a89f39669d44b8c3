"""Contact laws as pure functions of one pair: the reference the kernels are tested against.

Conventions: n is the unit vector from particle i to particle j, delta = R_i + R_j - ``|x_j - x_i|``
the overlap [m] (> 0 in contact), v_n = (v_j - v_i) . n the normal relative velocity [m/s]
(< 0 approaching). The normal force on i is -f n, on j +f n, with

- hooke: f = k_n delta - eta v_n, eta = c_e sqrt(m* k_n), c_e = -2 ln e / sqrt(pi^2 + ln^2 e),
  so that a collision lasts t_c = pi / sqrt(k_n / m* - (eta / 2 m*)^2) and rebounds with
  restitution e exactly (the force is not clamped at zero, as in LAMMPS gran/hooke);
- hertz: f = 4/3 E* sqrt(R*) delta^(3/2) - eta v_n, eta = d_e sqrt(S_n m*),
  S_n = 2 E* sqrt(R* delta), d_e = -2 sqrt(5/6) ln e / sqrt(pi^2 + ln^2 e) (Tsuji et al. 1992,
  as in LIGGGHTS); elastic contact time t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (Hertz 1882).

Particle-wall contacts use R* = R_i, m* = m_i; walls are of the particles' material, so
E* = E / (2 (1 - nu^2)) for both pair kinds.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["damping_factor_hooke", "damping_factor_hertz", "effective_modulus",
           "hooke_contact_time", "hertz_contact_time", "hooke_force", "hertz_force",
           "capillary_force", "capillary_force_wall", "capillary_energy", "capillary_energy_wall",
           "rupture_distance", "HOOKE", "HERTZ"]

HOOKE = 0
HERTZ = 1


def damping_factor_hooke(restitution: float) -> float:
    """c_e in eta = c_e sqrt(m* k_n) [-] for restitution e in (0, 1]."""
    le = math.log(restitution)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)


def damping_factor_hertz(restitution: float) -> float:
    """d_e in eta = d_e sqrt(S_n m*) [-] (Tsuji et al. 1992)."""
    le = math.log(restitution)
    return -2.0 * math.sqrt(5.0 / 6.0) * le / math.sqrt(math.pi**2 + le * le)


def effective_modulus(youngs_modulus_Pa: float, poisson_ratio: float) -> float:
    """E* = E / (2 (1 - nu^2)) for two bodies of one material [Pa]."""
    return youngs_modulus_Pa / (2.0 * (1.0 - poisson_ratio**2))


def hooke_contact_time(k_n: float, m_eff: float, restitution: float) -> float:
    """Duration of a damped linear-spring collision [s]: pi / sqrt(k/m* - (eta/(2 m*))^2)."""
    eta = damping_factor_hooke(restitution) * math.sqrt(m_eff * k_n)
    return math.pi / math.sqrt(k_n / m_eff - (eta / (2.0 * m_eff)) ** 2)


def hertz_contact_time(e_star: float, r_eff: float, m_eff: float, speed: float) -> float:
    """Elastic Hertz collision time [s] at impact speed ``speed`` [m/s]."""
    return 2.868265699 * (m_eff**2 / (r_eff * e_star**2 * speed)) ** 0.2


def hooke_force(delta: float, v_n: float, k_n: float, m_eff: float, c_e: float) -> float:
    """Magnitude of the repulsive normal force [N] (negative means attractive)."""
    return k_n * delta - c_e * math.sqrt(m_eff * k_n) * v_n


def hertz_force(delta: float, v_n: float, e_star: float, r_eff: float, m_eff: float,
                d_e: float) -> float:
    """Magnitude of the repulsive Hertz force with Tsuji damping [N]."""
    sq = math.sqrt(r_eff * delta)
    s_n = 2.0 * e_star * sq
    return (4.0 / 3.0) * e_star * sq * delta - d_e * math.sqrt(s_n * m_eff) * v_n


def rupture_distance(volume_m3: float, contact_angle_rad: float) -> float:
    """Separation at which a liquid bridge breaks [m]: (1 + theta/2) V^(1/3) (Lian et al. 1993;
    the leading term of Willett et al. 2000, Eq. 15, which adds 0.1 V*^(2/3) R: 2 % at
    V/R^3 = 0.01)."""
    return (1.0 + 0.5 * contact_angle_rad) * volume_m3 ** (1.0 / 3.0)


def capillary_force(separation_m: float, r_i: float, r_j: float, surface_tension: float,
                    cos_theta: float, volume_m3: float, rupture_m: float) -> float:
    """Attractive force of a liquid bridge between two spheres [N] (Willett et al. 2000,
    Langmuir 16, 9396, closed form, Eqs. 12-13).

    F = 2 pi R gamma cos(theta) / (1 + 2.1 S+ + 10 S+^2), S+ = (s / 2) sqrt(R / V), with s the
    full separation of the surfaces (Willett's variable is built on the half separation s/2;
    with the full one the denominator reads 1 + 1.05 S + 2.5 S^2, S = s sqrt(R / V), as in
    Herminghaus 2005, Adv. Phys. 54, 221) and R = 2 r_i r_j / (r_i + r_j). s <= 0 (in contact)
    gives the maximum 2 pi R gamma cos(theta); 0 from the rupture distance on.

    Against Willett's own numerical (Laplace-Young) fit, from their appendix, the closed form
    is within +13 % / -21 % for V / R^3 = 1e-3..1e-2 over 0.01-0.9 of the rupture distance
    (tests/test_capillary.py).
    """
    if separation_m >= rupture_m:
        return 0.0
    R = 2.0 * r_i * r_j / (r_i + r_j)
    S = 0.5 * max(separation_m, 0.0) * math.sqrt(R / volume_m3)
    return 2.0 * math.pi * R * surface_tension * cos_theta / (1.0 + 2.1 * S + 10.0 * S * S)


def capillary_force_wall(separation_m: float, r_i: float, surface_tension: float,
                         cos_theta: float, volume_m3: float, rupture_m: float) -> float:
    """Attractive force of a liquid bridge between a sphere and a plane wall [N].

    F = 4 pi R gamma cos(theta) / (1 + s / d), d = -s + sqrt(s^2 + V / (pi R)), the immersion
    depth of the sphere at separation s for a bridge of volume V (the sphere-plate form of
    Rabinovich et al. 2005, Langmuir 21, 10992, in the notation of Butt & Kappl 2009, Adv.
    Colloid Interface Sci. 146, 48, Eq. 27; wall and sphere of the same contact angle). At
    contact 4 pi R gamma cos(theta), twice the force between two equal spheres; 0 from the
    rupture distance on.
    """
    if separation_m >= rupture_m:
        return 0.0
    s = max(separation_m, 0.0)
    if s == 0.0:
        return 4.0 * math.pi * r_i * surface_tension * cos_theta
    d = -s + math.sqrt(s * s + volume_m3 / (math.pi * r_i))
    return 4.0 * math.pi * r_i * surface_tension * cos_theta / (1.0 + s / d)


#: sqrt(4 b - a^2) / sqrt(R / V) for the denominator 1 + a s + b s^2 of capillary_force
#: (a = 1.05 sqrt(R / V), b = 2.5 R / V): sqrt(10 - 1.05^2) [-]
_WILLETT_Q = math.sqrt(10.0 - 1.05**2)


def _scalar_or_array(u):
    return float(u) if np.ndim(u) == 0 else u


def capillary_energy(separation_m, r_i, r_j, surface_tension: float, cos_theta: float,
                     volume_m3: float, rupture_m: float):
    """Potential energy of a liquid bridge between two spheres [J] (<= 0): minus the work
    :func:`capillary_force` does from ``separation_m`` out to the rupture distance, where
    the bridge breaks (0 from there on, so a bridge that breaks conserves energy).
    Separations and radii [m] may be arrays (the engine's energies() sums it over its list).

    With a = 1.05 sqrt(R/V), b = 2.5 R/V and q = sqrt(4 b - a^2) = sqrt(8.8975 R/V):
    U(s) = -F0 (2/q) [arctan((2 b s_r + a)/q) - arctan((2 b s + a)/q)], F0 = 2 pi R gamma
    cos(theta), for 0 <= s < s_r; in contact (s < 0) the force is F0: U(s) = U(0) + F0 s.
    """
    sep = np.asarray(separation_m, float)
    R = 2.0 * np.asarray(r_i, float) * r_j / (np.asarray(r_i, float) + r_j)
    f0 = 2.0 * math.pi * R * surface_tension * cos_theta
    k = np.sqrt(R / volume_m3)
    a, b, q = 1.05 * k, 2.5 * k * k, _WILLETT_Q * k
    s = np.maximum(sep, 0.0)
    u = -f0 * 2.0 / q * (np.arctan((2 * b * rupture_m + a) / q) - np.arctan((2 * b * s + a) / q))
    u = u + f0 * np.minimum(sep, 0.0)
    return _scalar_or_array(np.where(sep >= rupture_m, 0.0, u))


def capillary_energy_wall(separation_m, r_i, surface_tension: float, cos_theta: float,
                          volume_m3: float, rupture_m: float):
    """Potential energy of a sphere-wall liquid bridge [J] (<= 0): minus the work of
    :func:`capillary_force_wall` out to the rupture distance (arrays as in
    :func:`capillary_energy`). With c = V / (pi R) the force is F0 (1 - s / sqrt(s^2 + c)),
    F0 = 4 pi R gamma cos(theta), so U(s) = -F0 [(s_r - sqrt(s_r^2 + c)) - (s - sqrt(s^2 +
    c))] for 0 <= s < s_r, and U(0) + F0 s in contact."""
    sep = np.asarray(separation_m, float)
    r = np.asarray(r_i, float)
    f0 = 4.0 * math.pi * r * surface_tension * cos_theta
    c = volume_m3 / (math.pi * r)
    s = np.maximum(sep, 0.0)
    u = -f0 * ((rupture_m - np.sqrt(rupture_m**2 + c)) - (s - np.sqrt(s * s + c)))
    u = u + f0 * np.minimum(sep, 0.0)
    return _scalar_or_array(np.where(sep >= rupture_m, 0.0, u))
