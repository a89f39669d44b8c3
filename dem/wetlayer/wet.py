"""The wet layer's liquid: water content to bridge volume, and the scaling to the lab's Bond number.

One rule, used by every scene: :func:`bridge_volume`. The lab's grains are 0.4 mm glass beads;
a DEM that runs on a laptop uses larger grains, so :func:`scaled_surface_tension` keeps the
ratio of the bridge force to the grain weight (the Bond number) instead of the surface tension.

What the scaling keeps and what it does not:

- kept: the Bond number Bo = F_cap / (m g) (~110 for 0.4 mm glass beads and water), so the
  cohesion relative to gravity, hence the angles a cohesive layer stands at; the bridge's
  range relative to the grain, s_c / d ~ (V_b / V_g)^(1/3), because V_b is set as a fraction
  of the grain volume; the contact angle;
- not kept: the ratio of the bridge force to the impact's inertial forces (the projectile's
  momentum is scaled with the grain's), the liquid's viscosity (no viscous bridge force at all
  here), the absolute time of capillary rearrangement, and the redistribution of liquid
  between bridges (each bridge keeps its volume).

References: Willett et al. 2000 (Langmuir 16, 9396) for the force; Scheel et al. 2008 (Nature
Materials 7, 189) for where the pendular regime ends (bridges merge above V_b / V_g ~
0.02-0.03).
"""

from __future__ import annotations

import math

from scipy.constants import g as STANDARD_GRAVITY_MPS2

__all__ = ["bridge_volume", "pendular_limit", "bond_number", "scaled_surface_tension",
           "LAB_GRAIN_DIAMETER_M", "LAB_DENSITY_KGPM3", "WATER_SURFACE_TENSION_NPM",
           "LAB_PACKING_FRACTION", "COORDINATION", "PENDULAR_MAX_VB_OVER_VG"]

#: The lab's glass beads: diameter [m], true density [kg/m3] (Takizawa et al., Sec. 2).
LAB_GRAIN_DIAMETER_M = 0.4e-3
LAB_DENSITY_KGPM3 = 2.5e3
#: Water at room temperature [N/m]; its contact angle on clean glass is ~0.
WATER_SURFACE_TENSION_NPM = 0.072
#: The lab layer's packing fraction [-] (Takizawa et al.: phi ~ 0.49).
LAB_PACKING_FRACTION = 0.49
#: Contacts per grain in a random packing [-]: each grain shares its water among Z_c / 2 bridges.
COORDINATION = 6.0
#: Bridge volume per grain volume beyond which bridges merge (Scheel et al. 2008: 0.02-0.03).
PENDULAR_MAX_VB_OVER_VG = 0.025


def bridge_volume(W: float, grain_diameter_m: float, packing_fraction: float = LAB_PACKING_FRACTION,
                  coordination: float = COORDINATION) -> float:
    """Volume of one liquid bridge [m3] for water content W (pendular regime).

    W = water volume / layer volume, so each grain carries V_w = W V_g / phi; every bridge
    joins two grains and a grain has Z_c contacts, so it takes part in Z_c bridges holding
    half of each: V_b = 2 V_w / Z_c = 2 W V_g / (phi Z_c). For the lab (phi = 0.49, Z_c = 6)
    V_b = 0.68 W V_g: 0.0047 V_g at W = 0.0069.

    Parameters
    ----------
    W : float
        Water content [-], >= 0.
    grain_diameter_m : float
        Grain diameter d [m] (V_g = pi d^3 / 6).
    packing_fraction : float
        phi of the layer the water content refers to [-].
    coordination : float
        Contacts per grain Z_c [-].

    Raises
    ------
    ValueError
        For W < 0, or a W beyond the pendular regime (V_b / V_g > 0.025, where bridges merge
        and a pair force no longer describes the liquid: Scheel et al. 2008).
    """
    if not W >= 0:
        raise ValueError(f"W: expected >= 0, got {W!r}")
    if not (grain_diameter_m > 0 and 0 < packing_fraction < 1 and coordination > 0):
        raise ValueError("grain_diameter_m > 0, 0 < packing_fraction < 1, coordination > 0")
    vg = math.pi / 6.0 * grain_diameter_m**3
    vb = 2.0 * W * vg / (packing_fraction * coordination)
    if vb / vg > PENDULAR_MAX_VB_OVER_VG:
        raise ValueError(f"W = {W:g} gives V_b / V_g = {vb / vg:.3g}, beyond the pendular regime "
                         f"(bridges merge above ~{PENDULAR_MAX_VB_OVER_VG}; W <= "
                         f"{pendular_limit(packing_fraction, coordination):.3g} here)")
    return vb


def pendular_limit(packing_fraction: float = LAB_PACKING_FRACTION,
                   coordination: float = COORDINATION) -> float:
    """The largest water content [-] still in the pendular regime under :func:`bridge_volume`."""
    return PENDULAR_MAX_VB_OVER_VG * packing_fraction * coordination / 2.0


def bond_number(surface_tension_Npm: float, grain_diameter_m: float, density_kgpm3: float,
                contact_angle_deg: float = 0.0, gravity_mps2: float = STANDARD_GRAVITY_MPS2) -> float:
    """Bo = F_cap / (m g) [-], F_cap = 2 pi R gamma cos(theta) with R = d / 2 the grain radius
    (two equal spheres in contact; Willett et al. 2000), m = rho pi d^3 / 6. The lab's 0.4 mm
    glass beads in water: 9.0e-5 N / 8.2e-7 N = 110."""
    f = 2.0 * math.pi * 0.5 * grain_diameter_m * surface_tension_Npm * math.cos(
        math.radians(contact_angle_deg))
    w = density_kgpm3 * math.pi / 6.0 * grain_diameter_m**3 * gravity_mps2
    return f / w


def scaled_surface_tension(grain_diameter_m: float, density_kgpm3: float,
                           bond: float | None = None, contact_angle_deg: float = 0.0,
                           gravity_mps2: float = STANDARD_GRAVITY_MPS2) -> float:
    """The surface tension [N/m] that gives grains of this size and density the lab's Bond
    number (``bond``: default that of 0.4 mm glass beads in water, ~110): for d = 10 mm and
    1 g, ~34 N/m."""
    if bond is None:
        bond = bond_number(WATER_SURFACE_TENSION_NPM, LAB_GRAIN_DIAMETER_M, LAB_DENSITY_KGPM3,
                           0.0, gravity_mps2)
    w = density_kgpm3 * math.pi / 6.0 * grain_diameter_m**3 * gravity_mps2
    return bond * w / (2.0 * math.pi * 0.5 * grain_diameter_m
                       * math.cos(math.radians(contact_angle_deg)))
