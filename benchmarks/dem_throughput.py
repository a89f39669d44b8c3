"""DEM throughput on the paper's bed, for each effect switched on against the bare scene.

The bed: 32,768 spheres, d = 10 mm, 1 g, in a roofless cylinder of radius 20 d, prepared as
the ``paper`` preset prepares it (dem.reproduce.prepare_bed: poured with a soft linear spring,
relaxed with the stiff law k_n = 2e7 N/m, e = 0.9, and viscous drag, then run free; DEM_NOTES:
a bed settled with soft springs pops when switched to stiff ones). The bed is cached in
``benchmarks/.cache/`` (bulk data, not committed).

Timed: the impact phase (a 1 g sphere at 40 m/s onto the bed centre), ``--steps`` steps
after 200 warm-up steps, dt = 3e-7 s, for each case and 1 and 2 threads; particle-steps per
second per case, and the ratio to the bare Hooke scene. Writes
reports/benchmarks/dem_throughput.{json,csv,png}.

    python benchmarks/dem_throughput.py [--steps 2000] [--count 32768]
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numba
import numpy as np

from dem import __version__
from dem.engine import Simulation, load_checkpoint
from dem.reproduce import load_preset, prepare_bed
from dem.scene import ImpactStage, parse_scene

ROOT = Path(__file__).resolve().parents[1]
D = 0.01

#: LAMMPS (22 Jul 2025, gran/hooke, same scene) on this kind of machine, from
#: shared/DEM_NOTES.md: reference points, not our measurement.
LAMMPS_REFERENCE = {"hooke_1": (10.4e6, 13.7e6), "hooke_2": (15e6, 23e6),
                    "hertz_1": (4.5e6, 5.3e6), "hertz_2": (8.3e6, 8.8e6)}


def doc(count, law="hooke", kn=2e7, friction=False, cohesion=False, probes=False, e=0.9):
    c = {"law": law, "restitution": e}
    if law == "hooke":
        c["stiffness_Npm"] = kn
    else:
        # E chosen so that the largest overlap at 40 m/s matches the Hooke bed's (~2 % d)
        c.update(youngs_modulus_Pa=2.0e9, poisson_ratio=0.3)
    d = {"particles": {"diameter_m": D, "mass_kg": 1e-3, "count": count, "seed": 1},
         "contact": c, "gravity": {"vector_mps2": [0, 0, -9.80665]},
         "walls": [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]},
                   {"type": "cylinder", "radius_m": 20 * D}],
         "domain": {"top_m": 2.0}, "time": {"dt_s": 3e-7}}
    if friction:
        d["friction"] = {"mu_pp": 0.5, "mu_pw": 0.5}
    if cohesion:
        d["cohesion"] = {"surface_tension_Npm": 0.072, "contact_angle_deg": 0.0,
                         "bridge_volume_m3": 1e-10}
    if probes:
        d["probes"] = {"binned_peak": {"every": 10, "r_bins": 20, "z_bins": 11},
                       "energy": {"every": 100}}
    return d


def make_bed(count: int, cache: Path, progress=True) -> Path:
    """The paper preset's bed preparation (dem.reproduce.prepare_bed) on this benchmark's scene."""
    _, rep, _ = load_preset("paper")
    path, info = prepare_bed(doc(count), rep, cache / f"bed_{count}", progress)
    if info:
        print(f"bed of {count}: pour {info['pour']['wall_s']:.0f} s, relax and free run, "
              f"{info['wall_s']:.0f} s in all")
    return path


CASES = {
    "hooke": {},
    "hertz": {"law": "hertz"},
    "hooke+friction": {"friction": True},
    "hooke+cohesion": {"cohesion": True},
    "hooke+probes": {"probes": True},
    "hooke+friction+cohesion": {"friction": True, "cohesion": True},
}


def time_case(bed: Path, count: int, name: str, threads: int, steps: int) -> dict:
    d = doc(count, **CASES[name])
    sc = parse_scene(d, json.dumps(d))
    base = parse_scene(doc(count), json.dumps(doc(count)))
    z = np.load(bed)
    sim0 = load_checkpoint(bed, base)
    sim = Simulation(sc, sim0.state, dt=3e-7, threads=threads)
    from dem.engine import add_projectile, run_with_probes

    # the impact: a 1 g sphere at 40 m/s on the centre; 200 warm-up steps (compiles, and the
    # projectile enters the bed), then the timed steps with the scene's probes, if any
    stage = ImpactStage(diameter_m=D, mass_kg=1e-3, position_m=(0.0, 0.0, "surface+0.05d"),
                        velocity_mps=(0.0, 0.0, -40.0), duration_s=1.0)
    pos, zs = add_projectile(sim, stage)
    run_with_probes(sim, 200, pos[:2], zs)
    n0 = sim.n_rebuilds
    info, _ = run_with_probes(sim, steps, pos[:2], zs)
    wall = info["wall_s"]
    n = sim.state.n
    return {"case": name, "threads": threads, "particles": n, "steps": steps, "wall_s": wall,
            "particle_steps_per_s": n * steps / wall, "rebuilds": sim.n_rebuilds - n0,
            "entries_per_particle": float(np.mean(np.diff(sim.start))), "bed_file": bed.name,
            "bed_particles": int(len(z["r"]))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=32768)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    bed = make_bed(a.count, ROOT / "benchmarks" / ".cache")
    rows = []
    for name in a.cases.split(","):
        for threads in (1, 2):
            r = time_case(bed, a.count, name, threads, a.steps)
            rows.append(r)
            print(f"{name:26s} {threads} thread(s): {r['particle_steps_per_s'] / 1e6:6.2f} M "
                  f"particle-steps/s ({r['wall_s']:.2f} s, {r['rebuilds']} rebuilds, "
                  f"{r['entries_per_particle']:.1f} list entries per particle)")
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    bare = {r["threads"]: r["particle_steps_per_s"] for r in rows if r["case"] == "hooke"}
    for r in rows:
        r["relative_to_bare_hooke"] = r["particle_steps_per_s"] / bare.get(r["threads"], np.nan)
        ref = LAMMPS_REFERENCE.get(f"{r['case']}_{r['threads']}")
        r["lammps_reference_per_s"] = ref
        if ref:
            r["ratio_to_lammps_reference_mid"] = r["particle_steps_per_s"] / (0.5 * sum(ref))
    out = {"dem": __version__, "numba": numba.__version__, "python": platform.python_version(),
           "machine": platform.machine(), "cores": numba.config.NUMBA_NUM_THREADS,
           "dt_s": 3e-7, "rows": rows,
           "lammps_reference_note": "LAMMPS figures are from shared/DEM_NOTES.md (same scene, "
           "this kind of machine), not rerun here"}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "dem_throughput.json").write_text(json.dumps(out, indent=2, default=float) + "\n")
    import csv

    with open(a.out / "dem_throughput.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "lammps_reference_per_s"])
        w.writeheader()
        for r in rows:
            w.writerow({k: v for k, v in r.items() if k != "lammps_reference_per_s"})
    _plot(rows, a.out / "dem_throughput.png")
    print(f"written: {a.out / 'dem_throughput.json'}")


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, ax = plt.subplots(figsize=(8, 4))
    w = 0.38
    for k, th in enumerate((1, 2)):
        vals = [next((r["particle_steps_per_s"] / 1e6 for r in rows
                      if r["case"] == c and r["threads"] == th), 0) for c in cases]
        ax.bar(np.arange(len(cases)) + (k - 0.5) * w, vals, w, label=f"{th} thread(s)")
    for key, (lo, hi) in LAMMPS_REFERENCE.items():
        case, th = key.rsplit("_", 1)
        if case in cases:
            xk = cases.index(case) + (int(th) - 1.5) * w
            ax.plot([xk - w / 2, xk + w / 2], [(lo + hi) / 2e6] * 2, "k--", lw=1)
    ax.set_xticks(range(len(cases)), cases, rotation=20, fontsize=8)
    ax.set_ylabel("M particle-steps / s")
    ax.set_title("Impact phase, 32,768-sphere bed (dashed: LAMMPS reference, DEM_NOTES)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
