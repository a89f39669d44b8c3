"""dem.lammps: the LAMMPS input written from a scene (always), and, where the ``bench`` extra is
installed, LAMMPS itself on a head-on collision against the analytic restitution and our engine."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from dem import lammps
from dem.contact import damping_factor_hooke
from dem.engine import Simulation, State
from dem.scene import parse_scene

D, M = 0.01, 1e-3


def _scene(law="hooke", friction=None, walls=None, cohesion=None):
    c = {"law": law, "restitution": 0.9}
    c.update(stiffness_Npm=2e7) if law == "hooke" else c.update(youngs_modulus_Pa=2e9,
                                                                 poisson_ratio=0.3)
    d = {"particles": {"diameter_m": D, "mass_kg": M, "count": 2, "seed": 1}, "contact": c,
         "gravity": {"vector_mps2": [0, 0, 0]}, "walls": walls or [], "time": {"dt_s": 3e-7}}
    if friction:
        d["friction"] = friction
    if cohesion:
        d["cohesion"] = cohesion
    return parse_scene(d, json.dumps(d))


def _pair(v0=1.0):
    x = np.array([[0.0, 0.0, 0.05], [D * 1.0005, 0.0, 0.05]])
    v = np.array([[v0, 0, 0], [-v0, 0, 0]])
    return x, v, np.full(2, D / 2), np.full(2, M)


def test_input_carries_the_scene_law_walls_and_skin(tmp_path):
    walls = [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "cylinder", "radius_m": 0.2}]
    sc = _scene(walls=walls)
    x, v, r, m = _pair()
    inp = lammps.write_lammps(sc, x, v, r, m, tmp_path, 3e-7, 0.002, 10, 20)
    text = inp.read_text()
    gamma = damping_factor_hooke(0.9) * math.sqrt(2e7 / (M / 2))
    assert abs(gamma - 13407) < 1  # docs/lammps_reference.md: damping 13,407 1/s for e = 0.9, 1 g
    pair = re.search(r"pair_style gran/hooke (\S+) (\S+) (\S+) (\S+) (\S+) 1", text)
    assert float(pair[1]) == 2e7 and float(pair[3]) == pytest.approx(gamma, rel=1e-9)
    assert float(pair[5]) == 0.0  # frictionless
    assert "zplane 0 NULL" in text and "zcylinder 0.2" in text
    wall = re.search(r"wall/gran hooke \S+ \S+ (\S+)", text)
    assert float(wall[1]) == pytest.approx(gamma / math.sqrt(2), rel=1e-9)  # m* = m on a wall
    assert "neighbor 0.002 bin" in text and "timestep 3e-07" in text
    assert text.strip().endswith("run 20")
    data = (tmp_path / "bed.data").read_text()
    assert "2 atoms" in data and re.search(r"^1 1 0.01 1909.8593", data, re.M)


def test_friction_and_hertz_map_and_unsupported_cases_are_refused(tmp_path):
    x, v, r, m = _pair()
    t = lammps.write_lammps(_scene(friction={"mu_pp": 0.5, "mu_pw": 0.3}), x, v, r, m,
                            tmp_path / "f", 3e-7, 0.002, 1, 1).read_text()
    assert re.search(r"pair_style gran/hooke/history 20000000 5714285.71\d* \S+ \S+ 0.5 1", t)
    assert "wall/gran" not in t
    t = lammps.write_lammps(_scene("hertz"), x, v, r, m, tmp_path / "h", 3e-7, 0.002, 1,
                            1).read_text()
    estar = 2e9 / (2 * (1 - 0.09))
    kn = float(re.search(r"pair_style gran/hertz/history (\S+)", t)[1])
    assert kn == pytest.approx(4 / 3 * estar, rel=1e-9)
    with pytest.raises(NotImplementedError, match="cohesion"):
        lammps.write_lammps(_scene(cohesion={"surface_tension_Npm": 0.07, "contact_angle_deg": 0,
                                             "bridge_volume_m3": 1e-10}), x, v, r, m, tmp_path,
                            3e-7, 0.002, 1, 1)
    tilted = [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0.6, 0.8]}]
    with pytest.raises(NotImplementedError, match=r"walls\[0\]"):
        lammps.write_lammps(_scene(walls=tilted), x, v, r, m, tmp_path, 3e-7, 0.002, 1, 1)


def test_loop_times_are_read_from_a_log():
    log = ("LAMMPS (22 Jul 2025 - Update 4)\nLoop time of 0.5 on 1 procs for 200 steps with "
           "32769 atoms\n\nLoop time of 5.57233 on 2 procs for 1000 steps with 32769 atoms\n")
    loops = lammps.parse_loop_times(log)
    assert loops[-1] == {"wall_s": 5.57233, "procs": 2, "steps": 1000, "atoms": 32769}
    assert lammps._version(log) == "22 Jul 2025 - Update 4"


@pytest.mark.skipif(lammps.find_lmp() is None, reason="LAMMPS (the bench extra) not installed")
def test_lammps_head_on_collision_has_our_restitution(tmp_path):
    """The same head-on Hooke collision in LAMMPS and in our engine: the rebound speeds agree
    to 1e-6 relative (both are velocity Verlet on the same law) and equal e = 0.9 to 1 %."""
    sc = _scene()
    x, v, r, m = _pair()
    after = ["variable va equal vx[1]", "variable vb equal vx[2]",
             'print "FINAL ${va} ${vb}"']
    inp = lammps.write_lammps(sc, x, v, r, m, tmp_path, 3e-7, 0.002, 0, 600, after=after)
    res = lammps.run_lammps(inp, 1)
    log = (tmp_path / "log.lammps").read_text()
    va, vb = map(float, re.search(r"^FINAL (\S+) (\S+)$", log, re.M).groups())
    assert res["atoms"] == 2 and res["steps"] == 600
    sim = Simulation(sc, State.new(x.copy(), r, m, v=v.copy()), dt=3e-7)
    sim.run(600)
    ours = sim.state.v[np.argsort(sim.state.ids), 0]
    assert vb - va == pytest.approx(2 * 0.9, rel=1e-2)
    np.testing.assert_allclose([va, vb], ours, rtol=1e-6)


def test_probe_file_is_read_into_our_bins(tmp_path):
    """fix ave/chunk's format (two samples, chunks kz nr + kr + 1) into our (r, z) bins."""
    text = ("# Chunk-averaged data for fix pr_ave and group all\n# Timestep Number-of-chunks "
            "Total-count\n# Chunk Ncount v_pr_az\n5 6 10\n1 2 -10.0\n2 1 -3.0\n3 0 0\n"
            "4 3 5.0\n5 0 0\n6 4 -1.0\n10 4 9\n1 2 -20.0\n2 2 4.0\n3 1 -2.0\n4 4 1.0\n")
    p = tmp_path / "az.txt"
    p.write_text(text)
    res = lammps.read_probe(p, nr=2, nz=3)
    assert res["mean"].shape == (2, 2, 3) and list(res["steps"]) == [5, 10]
    # chunk 1 = (kr 0, kz 0), 2 = (1, 0), 3 = (0, 1), 4 = (1, 1), 6 = (1, 2)
    assert res["max_down"][0, 0] == 20.0 and res["max_down"][1, 0] == 3.0
    assert res["max_down"][0, 1] == 2.0 and res["max_up"][1, 1] == 5.0
    assert res["max_down"][1, 2] == 1.0 and res["max_down"][0, 2] == -np.inf  # never occupied


@pytest.mark.slow
@pytest.mark.skipif(lammps.find_lmp() is None, reason="LAMMPS (the bench extra) not installed")
def test_the_same_impact_in_lammps_gives_our_binned_peaks(tmp_path):
    """A small bed (700 spheres, cylinder of 5 d), one impact at 40 m/s, rerun in LAMMPS from
    the same checkpoint: the downward peaks on the axis agree to 10 % bin by bin (on the 2,000-
    sphere quick bed they agreed to 1-4 %; the codes' rounding diverges the trajectories)."""
    from dem.bed.reproduce import reproduce

    text = (Path(__file__).resolve().parents[1] / "dem" / "presets" / "quick.toml").read_text()
    text = (text.replace("count = 2000", "count = 700").replace("radius_m = 0.08", "radius_m = 0.05")
            .replace("impacts_per_speed = 2", "impacts_per_speed = 1")
            .replace("speeds_mps = [40.0, 25.0]", "speeds_mps = [40.0]")
            .replace("duration_s = 1.5e-3", "duration_s = 0.6e-3")
            .replace("r_bins = 8", "r_bins = 5").replace("fit_r_max = 6.0", "fit_r_max = 4.0"))
    preset = tmp_path / "small.toml"
    preset.write_text(text)
    run = tmp_path / "run"
    try:
        reproduce(preset, run, n_workers=1, progress=False, report_dir=tmp_path / "rep")
    except ValueError:  # one impact cannot be fitted; the impact file is what matters here
        pass
    imp = run / "impact_v40_00.npz"
    res = lammps.impact_in_lammps(run / "bed.npz", imp, tmp_path / "lmp", ranks=1)
    ours = np.load(imp)["max_down"]
    assert res["max_down"].shape == ours.shape
    np.testing.assert_allclose(res["max_down"][0, :4], ours[0, :4], rtol=0.10)
