"""Liquid bridges against numbers published in the papers, not against our own functions.

- Willett, Adams, Johnson & Seville 2000, Langmuir 16, 9396: the numerical (Laplace-Young)
  force between two equal spheres, given in their appendix as ln F* = f1 - f2 exp(f3 ln S+ +
  f4 ln^2 S+) with published polynomial coefficients in ln V* (V* = V / R^3, S+ = (s / 2)
  sqrt(R / V)), reproduced below; the closed form of their Eqs. 12-13; the rupture distance of
  their Eq. 15, S_c* = (1 + theta / 2)(V*^(1/3) + 0.1 V*^(2/3)).
- Herminghaus 2005, Adv. Phys. 54, 221: the same closed form written with the full
  separation, 1 + 1.05 S + 2.5 S^2.
- The contact values 2 pi R gamma cos(theta) (two equal spheres) and 4 pi R gamma cos(theta)
  (sphere and plate), e.g. Israelachvili, Intermolecular and Surface Forces, 3rd ed., Ch. 17.
- The Derjaguin approximation: a sphere of radius R against a plate at gap s feels about the
  force between two spheres of radius 2R at the same gap and bridge volume (Willett et al.
  2000 found it accurate for small bridges away from contact and rupture).
"""

import math

import numpy as np
import pytest

from dem.contact import capillary_force, capillary_force_wall, rupture_distance
from dem.scene import parse_scene
from dem.simulation import Simulation
from dem.state import State

GAMMA = 0.072


def willett_numeric(R, V, s, theta=0.0):
    """Willett et al. 2000, appendix: the fit to their numerical Laplace-Young solutions [N]
    per unit surface tension (theta in rad)."""
    lv = math.log(V / R**3)
    t1, t2 = theta, theta**2
    f1 = ((-0.44507 + 0.050832 * t1 - 1.1466 * t2) + (-0.1119 - 0.000411 * t1 - 0.1490 * t2) * lv
          + (-0.012101 - 0.0036456 * t1 - 0.01255 * t2) * lv**2
          + (-0.0005 - 0.0003505 * t1 - 0.00029076 * t2) * lv**3)
    f2 = ((1.9222 - 0.57473 * t1 - 1.2918 * t2) + (-0.0668 - 0.1201 * t1 - 0.22574 * t2) * lv
          + (-0.0013375 - 0.0068988 * t1 - 0.01137 * t2) * lv**2)
    f3 = ((1.268 - 0.01396 * t1 - 0.23566 * t2) + (0.198 + 0.092 * t1 - 0.06418 * t2) * lv
          + (0.02232 + 0.02238 * t1 - 0.009853 * t2) * lv**2
          + (0.0008585 + 0.001318 * t1 - 0.00053 * t2) * lv**3)
    f4 = ((-0.010703 + 0.073776 * t1 - 0.34742 * t2) + (0.03345 + 0.04543 * t1 - 0.09056 * t2) * lv
          + (0.0018574 + 0.004456 * t1 - 0.006257 * t2) * lv**2)
    sp = (s / 2) / math.sqrt(V / R)
    return 2 * math.pi * R * math.exp(f1 - f2 * math.exp(f3 * math.log(sp) + f4 * math.log(sp) ** 2))


def full_separation_form(R, V, s):
    """The engine's form before the fix: S = s sqrt(R / V) in Willett's 1 + 2.1 S + 10 S^2."""
    S = s * math.sqrt(R / V)
    return 2 * math.pi * R / (1 + 2.1 * S + 10 * S * S)


R = 5e-3  # grain radius [m]
V_STARS = (1e-3, 5e-3, 1e-2)  # bridge volume / R^3 (W = 0.0069 maps to ~0.02 V_g = 0.02 R^3 4 pi/3)
FRACTIONS = (0.1, 0.3, 0.5, 0.7, 0.9)  # separation / rupture distance


#: The engine's closed form (Willett's Eq. 12) over Willett's fit to their numerics, per
#: bridge volume (rows, V_STARS) and separation (columns, FRACTIONS): the closed form's own
#: departure, from +7 % near contact to -21 % near rupture (measured; issue 22 asked for
#: per-point bounds instead of one flat 25 %).
WILLETT_RATIO = {1e-3: (1.0176, 0.9226, 0.8668, 0.8364, 0.8124),
                 5e-3: (1.0502, 0.9357, 0.8569, 0.8182, 0.8004),
                 1e-2: (1.0698, 0.9454, 0.8560, 0.8113, 0.7929)}


@pytest.mark.parametrize("v_star", V_STARS)
@pytest.mark.parametrize("frac", FRACTIONS)
def test_pair_force_follows_willetts_numerical_solution(v_star, frac):
    """Where the closed form departs from the numerics, it departs as it does (each point
    within 0.005 of its ratio: a 1 % change of the force, a constant or the separation's
    scaling, fails); the full-separation form the engine had is 0.22-0.47 of the numerics at
    0.3 of the rupture distance and beyond, and fails this check."""
    V = v_star * R**3
    s = frac * rupture_distance(V, 0.0)
    ref = willett_numeric(R, V, s) * GAMMA
    ours = capillary_force(s, R, R, GAMMA, 1.0, V, rupture_distance(V, 0.0))
    want = WILLETT_RATIO[v_star][FRACTIONS.index(frac)]
    assert ours / ref == pytest.approx(want, abs=5e-3)
    assert abs(ours / ref - 1) < 0.25  # and within the closed form's stated accuracy
    if frac >= 0.3:
        assert full_separation_form(R, V, s) * GAMMA / ref < 0.5


# Herminghaus 2005 (Adv. Phys. 54, 221), Willett's closed form for equal spheres with the
# full separation s: F / (2 pi R gamma) = 1 / (1 + 1.05 S + 2.5 S^2), S = s sqrt(R / V); its
# values by hand at S = 0, 0.05, 0.2, 0.5, 1: 1, 1 / 1.05875, 1 / 1.31, 1 / 2.15, 1 / 4.55
HERMINGHAUS_RATIO = {0.0: 1.0, 0.05: 0.9445100, 0.2: 0.7633588, 0.5: 0.4651163,
                     1.0: 0.2197802}


@pytest.mark.parametrize("s_over_rv", sorted(HERMINGHAUS_RATIO))
def test_pair_force_is_herminghaus_form_with_the_full_separation(s_over_rv):
    V = 5e-3 * R**3
    s = s_over_rv * math.sqrt(V / R)
    want = HERMINGHAUS_RATIO[s_over_rv] * 2 * math.pi * R * GAMMA
    assert capillary_force(s, R, R, GAMMA, 1.0, V, 1.0) == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize("theta_deg", [0.0, 20.0, 40.0])
def test_contact_values_sphere_sphere_and_sphere_plate(theta_deg):
    c = math.cos(math.radians(theta_deg))
    V = 5e-3 * R**3
    assert capillary_force(0.0, R, R, GAMMA, c, V, 1.0) == pytest.approx(2 * math.pi * R * GAMMA * c)
    assert capillary_force_wall(0.0, R, GAMMA, c, V, 1.0) == pytest.approx(
        4 * math.pi * R * GAMMA * c)
    # unequal spheres: Willett's R = 2 r1 r2 / (r1 + r2), the Derjaguin radius times 2
    assert capillary_force(0.0, R, 3 * R, GAMMA, c, V, 1.0) == pytest.approx(
        2 * math.pi * (1.5 * R) * GAMMA * c)


@pytest.mark.parametrize("v_star", V_STARS)
def test_rupture_distance_against_willetts_eq_15(v_star):
    V = v_star * R**3
    willett = (v_star ** (1 / 3) + 0.1 * v_star ** (2 / 3)) * R
    assert rupture_distance(V, 0.0) == pytest.approx(willett, rel=0.03)
    assert rupture_distance(V, 0.0) < willett  # Lian's is its leading term


@pytest.mark.parametrize("v_star", V_STARS)
@pytest.mark.parametrize("frac", FRACTIONS)
def test_wall_bridge_matches_willetts_numerics_for_spheres_of_twice_the_radius(v_star, frac):
    """Derjaguin: sphere R on a plate ~ two spheres 2R at the same gap and volume. Against
    Willett's numerics for 2R within 2 % near contact and 24 % up to 0.7 of the rupture
    distance (measured: -23 % there; the circular-meniscus form underestimates the stretched
    bridge, -29 % at 0.9), and within 13 % of Willett's closed form for 2R."""
    V = v_star * R**3
    rup = rupture_distance(V, 0.0)
    s = frac * rup
    wall = capillary_force_wall(s, R, GAMMA, 1.0, V, rup)
    ratio = wall / (willett_numeric(2 * R, V, s) * GAMMA)
    tol = {0.1: 0.025, 0.3: 0.11, 0.5: 0.18, 0.7: 0.24, 0.9: 0.30}[frac]
    assert abs(ratio - 1) < tol
    assert wall == pytest.approx(capillary_force(s, 2 * R, 2 * R, GAMMA, 1.0, V, rup), rel=0.13)


def _wet_scene(walls, to_walls=True):
    doc = {"particles": {"diameter_m": 2 * R, "density_kgpm3": 1909.86, "count": 2},
           "contact": {"law": "hooke", "stiffness_Npm": 2e5, "restitution": 0.5},
           "gravity": {"vector_mps2": [0, 0, 0]},
           "cohesion": {"surface_tension_Npm": GAMMA, "bridge_volume_m3": 1e-2 * R**3,
                        "walls": to_walls},
           "walls": walls, "time": {"dt_fraction": 0.02, "max_speed_mps": 1.0}}
    return parse_scene(doc, str(doc))


@pytest.mark.parametrize("gap_frac", [0.0, 0.2, 0.6, 0.95, 1.05])
def test_engine_wall_bridge_is_the_sphere_plate_force(gap_frac):
    sc = _wet_scene([{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]}])
    rup = sc.cohesion.rupture_distance_m
    s = gap_frac * rup
    st = State.new(np.array([[0.0, 0.0, R + s]]), np.array([R]), np.array([1e-3]))
    sim = Simulation(sc, st)
    want = capillary_force_wall(s, R, GAMMA, 1.0, sc.cohesion.bridge_volume_m3, rup)
    assert sim.effects_plan()["kernels"][-1] == "_capillary_walls"
    assert sim.f[0, 2] == pytest.approx(-want, rel=1e-12, abs=1e-18)  # towards the wall
    off = Simulation(_wet_scene([{"type": "plane"}], to_walls=False), st)
    assert off.f[0, 2] == 0.0 and "_capillary_walls" not in off.effects_plan()["kernels"]


# ------------------------------------------------------------ water content and scaling
def test_bridge_volume_rule_and_its_limits():
    from dem.wetlayer import wet

    d = 0.4e-3
    vg = math.pi / 6 * d**3
    # the lab: phi = 0.49, 6 contacts, W = 0.0069 -> V_b ~ 0.005 V_g (the paper's set-up)
    # the documented rule V_b = 2 W V_g / (phi Z_c), by hand: 0.0138 / 2.94 = 0.0046939
    assert wet.bridge_volume(0.0069, d) / vg == pytest.approx(0.0046939, rel=1e-4)
    assert 0.004 < wet.bridge_volume(0.0069, d) / vg < 0.005
    assert wet.bridge_volume(0.0, d) == 0.0
    assert wet.bridge_volume(0.020, d) / vg == pytest.approx(0.0136, rel=1e-2)
    with pytest.raises(ValueError, match="pendular"):
        wet.bridge_volume(0.05, d)
    with pytest.raises(ValueError, match="W"):
        wet.bridge_volume(-0.001, d)


def test_bond_number_of_the_lab_and_the_scaled_surface_tension():
    from dem.wetlayer import wet

    # 0.4 mm glass beads in water: F_cap = 2 pi (0.2 mm) 0.072 N/m = 9.05e-5 N, weight 8.2e-7 N
    bo = wet.bond_number(0.072, 0.4e-3, 2500.0)
    assert bo == pytest.approx(9.048e-5 / 8.214e-7, rel=2e-3)
    gamma = wet.scaled_surface_tension(0.01, 1909.86)  # 10 mm, 1 g
    # by hand: Bo m g / (2 pi R) = 110.16 x 1e-3 kg x 9.80665 m/s2 / (2 pi 5 mm) = 34.39 N/m
    assert gamma == pytest.approx(34.39, rel=1e-3)
