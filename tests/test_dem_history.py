"""What a run keeps when something is added to it or it is restarted (issue 21, item 0).

A shot must not touch the layer before its projectile does: the projectile is added to a
running simulation with every tangential spring, bridge state and force of the others kept
(before, the engine's arrays were rebuilt from scratch, emptying the contact history: a
wet layer lost ~95 % of its bridges and slid). A restart from any stage's checkpoint continues
the straight run bit for bit, gravity (turned by a tilt) and the engine's settings included.
The energy probe counts the bridges' potential energy, so that a conservative bridge books no
dissipation; the pour's settling test counts the moving particles only; a tilt reaches its
max_deg.
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from dem.checkpoint import load_checkpoint, save_checkpoint
from dem.cli import main as dem_main
from dem.contact import capillary_energy, capillary_energy_wall, capillary_force, capillary_force_wall, rupture_distance
from dem.scene import PourStage, TiltStage, parse_scene
from dem.simulation import Simulation
from dem.stages import run_pour, run_tilt, run_with_probes, tilted_gravity
from dem.state import FIXED, PROJECTILE, State

D = 0.01
RHO = 1909.86
G = 9.80665


def _scene(cohesion=None, friction=True, g=(2.0, 0.0, -9.6), e=0.5, kn=2e5, walls=None,
           probes=None, rough=None, extra=None):
    doc = {"particles": {"diameter_m": D, "density_kgpm3": RHO, "count": 2},
           "contact": {"law": "hooke", "stiffness_Npm": kn, "restitution": e},
           "gravity": {"vector_mps2": list(g)},
           "walls": walls if walls is not None else
           [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]}],
           "time": {"dt_fraction": 0.02, "max_speed_mps": 1.0}}
    if friction:
        doc["friction"] = {"mu_pp": 0.5, "mu_pw": 0.5}
    if cohesion:
        doc["cohesion"] = cohesion
    if probes:
        doc["probes"] = probes
    if rough:
        doc["rough_base"] = rough
    doc.update(extra or {})
    return parse_scene(doc, repr(doc))


WET = {"surface_tension_Npm": 0.072, "contact_angle_deg": 10.0, "bridge_volume_m3": 2e-9,
       "formation": "contact"}


def _packing(tmp_path_factory, sc, name):
    rng = np.random.default_rng(3)
    n = 300
    g = np.stack(np.meshgrid(*[np.arange(7)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    x = (g + 0.5) * D + rng.uniform(-0.02, 0.02, (n, 3)) * D
    r = D / 2 * (1 - 0.15 * rng.uniform(0, 1, n))
    m = RHO * 4 / 3 * math.pi * r**3
    sim = Simulation(sc, State.new(x, r, m, v=rng.normal(0, 0.3, (n, 3))), skin=0.05 * D)
    sim.run(20000)
    path = save_checkpoint(tmp_path_factory.mktemp("pk") / f"{name}.npz", sim)
    return path, sc


@pytest.fixture(scope="module")
def sheared_packing(tmp_path_factory):
    """300 polydisperse frictional grains with bridges that form on contact, sheared along a
    floor by gravity tilted 12 deg: springs, bridges and rebuilds all active (a hard case: the
    grains move at ~0.8 m/s). Returns its checkpoint and scene."""
    return _packing(tmp_path_factory, _scene(WET), "wet")


def test_adding_a_distant_particle_to_a_frictionless_run_changes_nothing_of_it(tmp_path_factory):
    """The fused frictionless step (pair forces, walls and the second kick in one pass): the
    forces of the last step are kept, not recomputed with v(t) where the run used v(t - dt/2)
    (which moved a run by ~5e-6 m over 2000 steps)."""
    path, sc = _packing(tmp_path_factory, _scene(friction=False, e=0.9), "dry")
    a, b = load_checkpoint(path, sc), load_checkpoint(path, sc)
    assert a.fused
    n0 = a.state.n
    b.add_particle([3 * D, 3 * D, float(b.state.x[:, 2].max()) + 10 * D], [0, 0, 0], 1.5 * D,
                   1e-3, PROJECTILE)
    a.run(2000)
    b.run(2000)
    assert a.n_rebuilds > 1
    (xa, va, _), (xb, vb, _) = _by_id(a, n0), _by_id(b, n0)
    np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vb, va, rtol=0, atol=1e-12)


def _by_id(sim, n0):
    o = np.argsort(sim.state.ids)[:n0]
    return sim.state.x[o], sim.state.v[o], sim.state.w[o]


def _springs_by_pair(sim):
    rows = sim.state.ids[np.repeat(np.arange(sim.state.n), np.diff(sim.start))]
    keys = zip(rows, sim.state.ids[sim.nbr], strict=True)
    hist, br = sim.history_full(), sim.bridges_full()
    return {k: (tuple(h), int(b)) for k, h, b in zip(keys, hist, br, strict=True)
            if b or np.any(h)}


@pytest.mark.parametrize("radius", [0.45 * D, 1.5 * D], ids=["grain-size", "projectile-size"])
def test_adding_a_distant_particle_keeps_every_spring_bridge_and_force(sheared_packing, radius):
    path, sc = sheared_packing
    a = load_checkpoint(path, sc)
    b = load_checkpoint(path, sc)
    n0 = a.state.n
    before = _springs_by_pair(b)
    assert sum(h != (0.0, 0.0, 0.0) for h, _ in before.values()) > 30  # springs in play
    assert sum(br for _, br in before.values()) > 600  # and bridges
    top = float(b.state.x[:, 2].max())
    idx = b.add_particle([3 * D, 3 * D, top + 10 * D], [0, 0, 0], radius, 1e-3, PROJECTILE)
    assert b.state.ids[idx] == n0 and b.state.kind[idx] == PROJECTILE
    # right after: every spring and bridge of the pairs that exist, bit for bit; the forces of
    # the last step kept (not recomputed with v(t) for v(t - dt/2)); the new one's zero
    assert _springs_by_pair(b) == before
    o = np.argsort(b.state.ids)
    np.testing.assert_array_equal(b.f[o][:n0], a.f[np.argsort(a.state.ids)])
    np.testing.assert_array_equal(b.f[idx], 0.0)
    # 1000 steps on, through rebuilds: the original grains as without it, to rounding. The
    # tolerance: the grains shear at ~0.8 m/s, and a difference of summation order (the list
    # is rebuilt on another cell grid) grows ~10x per 1000 steps here (measured: x 3.5e-18 m
    # and v 2e-14 m/s after 1000 steps, 1e-11 m after 6000)
    rb = a.n_rebuilds
    a.run(1000)
    b.run(1000)
    assert a.n_rebuilds > rb + 1
    (xa, va, wa), (xb, vb, wb) = _by_id(a, n0), _by_id(b, n0)
    np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-12)  # [m]
    np.testing.assert_allclose(vb, va, rtol=0, atol=1e-12)  # [m/s]
    np.testing.assert_allclose(wb * D / 2, wa * D / 2, rtol=0, atol=1e-12)  # surface speed


def test_the_old_reset_loses_the_bridges_and_moves_the_grains(sheared_packing):
    """The negative control of the test above: what the shots did before (the engine's arrays
    allocated anew, as at construction) empties the history and moves the grains by ~1e-5 m
    in 1000 steps, so that test can fail."""
    path, sc = sheared_packing
    a = load_checkpoint(path, sc)
    b = load_checkpoint(path, sc)
    n0 = a.state.n
    bridges = int(b.bridges_full().sum())
    b.state.append([3 * D, 3 * D, float(b.state.x[:, 2].max()) + 10 * D], [0, 0, 0], 1.5 * D,
                   1e-3, PROJECTILE)
    b._alloc()
    assert b.bridges_full().sum() < 0.2 * bridges
    a.run(1000)
    b.run(1000)
    assert np.abs(_by_id(a, n0)[0] - _by_id(b, n0)[0]).max() > 1e-7


def _tilt_scene_text(tmp_path):
    """A small wet frictional layer poured on a rough base, tilted, then hit."""
    text = f"""
[particles]
diameter_m = {D}
density_kgpm3 = {RHO}
count = 120
seed = 5
dispersion = 0.1
[contact]
law = "hooke"
stiffness_Npm = 2e4
restitution = 0.5
[friction]
mu_pp = 0.5
mu_pw = 0.5
[cohesion]
surface_tension_Npm = 0.02
contact_angle_deg = 0.0
bridge_volume_m3 = 1e-9
formation = "contact"
walls = false
[rough_base]
diameter_m = {D}
[[walls]]
type = "box"
lower_m = [0.0, 0.0, 0.0]
upper_m = [0.06, 0.05, 0.4]
[time]
dt_fraction = 0.05
max_speed_mps = 1.0
[[stages]]
kind = "pour"
max_time_s = 0.12
min_time_s = 0.12
relax_damping_kgps = 0.02
[[stages]]
kind = "tilt"
start_deg = 0.0
rate_deg_per_s = 200.0
max_deg = 25.0
[[stages]]
kind = "impact"
diameter_m = 0.02
mass_kg = 0.008
position_m = [0.03, 0.025, "surface+0.5d"]
velocity_mps = [0.0, 0.0, -0.5]
duration_s = 0.01
"""
    p = tmp_path / "tilted.toml"
    p.write_text(text)
    return p


def test_a_restart_after_a_tilt_continues_the_straight_run_bit_for_bit(tmp_path):
    """dem run --from the tilt stage's checkpoint: the impact runs at the tilt's last gravity
    (saved with the checkpoint, as are the skin and the stability settings), as in one run."""
    scene = _tilt_scene_text(tmp_path)
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert dem_main(["run", str(scene), "--out", str(straight), "--quiet"]) == 0
    z_tilt = np.load(straight / "stage_01_tilt.npz")
    meta = json.loads(str(z_tilt["meta"]))
    # the tilt never slipped this box: it ran to its max_deg, not rate x every_s short of it
    summary = json.loads((straight / "run.json").read_text())
    tilt = summary["stages"][1]
    assert not tilt["slipped"] and tilt["theta_end_deg"] == 25.0
    np.testing.assert_allclose(meta["engine"]["gravity_mps2"], tilted_gravity(G, 25.0),
                               rtol=1e-15)
    assert meta["engine"]["skin_m"] == pytest.approx(0.2 * D)
    assert dem_main(["run", str(scene), "--out", str(resumed), "--quiet", "--from",
                     str(straight / "stage_01_tilt.npz")]) == 0
    a = np.load(straight / "stage_02_impact.npz")
    b = np.load(resumed / "stage_02_impact.npz")
    for k in ("x", "v", "w", "ids"):
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
    # the check that can fail: the same restart with the scene's (untilted) gravity
    sim = load_checkpoint(straight / "stage_01_tilt.npz",
                          parse_scene(__import__("tomllib").loads(scene.read_text()),
                                      scene.read_text()))
    np.testing.assert_array_equal(sim.g, meta["engine"]["gravity_mps2"])


def test_settings_a_caller_chose_survive_a_checkpoint(tmp_path, sheared_packing):
    path, sc = sheared_packing
    sim = load_checkpoint(path, sc, skin=0.1 * D, max_overlap=0.3, check_every=7)
    sim.g[:] = (1.0, 2.0, -3.0)
    sim.drag = 0.01
    p = save_checkpoint(tmp_path / "c.npz", sim)
    back = load_checkpoint(p, sc)
    assert (back.skin, back.max_overlap, back.check_every, back.drag) == (0.1 * D, 0.3, 7, 0.01)
    np.testing.assert_array_equal(back.g, [1.0, 2.0, -3.0])
    assert load_checkpoint(p, sc, skin=0.2 * D).skin == 0.2 * D  # a keyword overrides


def test_the_pours_settling_test_counts_moving_grains_only():
    """On a rough base the glued beads (never moving) outnumber nothing of the kinetic energy:
    KE per particle is per moving grain (before, the beads diluted it and a pour ended early)."""
    sc = _scene(friction=True, g=(0, 0, -G), rough={"diameter_m": D},
                walls=[{"type": "box", "lower_m": [0, 0, 0], "upper_m": [0.05, 0.05, 0.3]}],
                extra={"particles": {"diameter_m": D, "density_kgpm3": RHO, "count": 40,
                                     "seed": 2}})
    from dem.run import initial_state

    st = initial_state(sc)
    n_fixed = int(np.sum(st.kind == FIXED))
    assert n_fixed >= 16
    sim = Simulation(sc, st)
    check = round(2e-3 / sim.dt)  # run_pour tests every 2 ms: end on a test
    t_end = (10 * check - 0.5) * sim.dt
    info = run_pour(sim, PourStage(ke_threshold_J=1e-30, max_time_s=t_end, min_time_s=t_end))
    assert sim.state.step == 10 * check
    ke = sim.energies()["kinetic_J"]
    assert info["ke_per_particle_J"] == pytest.approx(ke / 40, rel=1e-12)


def test_capillary_energy_is_minus_the_work_of_the_force_to_rupture():
    """The closed forms against scipy's quadrature of the force laws themselves."""
    r_i, r_j, V = 0.005, 0.004, 8e-9 * 0.02
    rup = rupture_distance(V, math.radians(20))
    for s in (-2e-5, 0.0, 0.1 * rup, 0.5 * rup, 0.999 * rup):
        ref = -quad(capillary_force, s, rup, args=(r_i, r_j, 0.07, 0.9, V, rup),
                    points=[0.0] if s < 0 else None, epsabs=0, epsrel=1e-12)[0]
        assert capillary_energy(s, r_i, r_j, 0.07, 0.9, V, rup) == pytest.approx(ref, rel=1e-9)
        ref = -quad(capillary_force_wall, s, rup, args=(r_i, 0.07, 0.9, V, rup),
                    points=[0.0] if s < 0 else None, epsabs=0, epsrel=1e-12)[0]
        assert capillary_energy_wall(s, r_i, 0.07, 0.9, V, rup) == pytest.approx(ref, rel=1e-9)
    assert capillary_energy(rup, r_i, r_j, 0.07, 0.9, V, rup) == 0.0


@pytest.mark.parametrize("walls", [False, True], ids=["pair", "pair-and-wall"])
def test_a_conservative_bridge_books_no_dissipation(walls):
    """Two elastic (e = 1), frictionless spheres bridged within reach, one thrown off the
    other slower than the bridge lets go, on a floor with a wall bridge too: energy passes
    between motion and the bridges and back, none is lost. The energy probe's dissipation stays
    at the integrator's error; without the bridges' potential it would swing by their
    energy."""
    coh = {"surface_tension_Npm": 0.072, "contact_angle_deg": 0.0, "bridge_volume_m3": 2e-9,
           "walls": walls}
    floor = [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]}]
    sc = _scene(coh, friction=False, g=(0, 0, 0), e=1.0, kn=2e5, walls=floor,
                probes={"energy": {"every": 10}})
    z = D / 2 + 1e-4 * D
    x = np.array([[0.0, 0.0, z], [D + 1e-4 * D, 0.0, z]])
    m = np.full(2, RHO * math.pi / 6 * D**3)
    # speed: kinetic energy of the pair's relative motion half the bridge's well
    u0 = -capillary_energy(0.0, D / 2, D / 2, 0.072, 1.0, 2e-9, sc.cohesion.rupture_distance_m)
    v = math.sqrt(2 * 0.5 * u0 / (m[0] / 2))
    sim = Simulation(sc, State.new(x, np.full(2, D / 2), m, v=np.array([[0, 0, 0], [v, 0, 0]])))
    info, probes = run_with_probes(sim, 20000, (0, 0), 0.0)
    cap = np.array([e["capillary_J"] for e in probes.energy])
    diss = np.array([e["dissipated_J"] for e in probes.energy])
    assert cap.max() - cap.min() > 0.3 * u0  # the bridge stretched and came back
    assert np.abs(diss).max() < 1e-3 * u0
    # the pair stayed bridged: the sphere came back (it did not escape)
    assert np.linalg.norm(sim.state.x[1] - sim.state.x[0]) < D + sc.cohesion.rupture_distance_m


@pytest.mark.slow
def test_a_tilt_ends_at_its_max_deg():
    """A grain against the downslope wall cannot slip: the tilt runs to max_deg exactly
    (before, it stopped up to rate x every_s short of it: 24.983 of 25 deg)."""
    walls = [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "plane", "point_m": [D, 0, 0], "normal": [-1, 0, 0]}]
    sc = _scene(friction=True, g=(0, 0, -G), walls=walls)
    sim = Simulation(sc, State.new(np.array([[D / 2, 0.0, D / 2]]), np.array([D / 2]),
                                   np.array([1e-3])))
    for rate, every in ((10.0, 1e-3), (7.0, 3e-3)):
        sim.g[:] = (0, 0, -G)
        info = run_tilt(sim, TiltStage(start_deg=20.0, rate_deg_per_s=rate, max_deg=25.0,
                                       every_s=every))
        assert not info["slipped"] and info["theta_end_deg"] == 25.0
        np.testing.assert_allclose(sim.g, tilted_gravity(G, 25.0), rtol=1e-15)
