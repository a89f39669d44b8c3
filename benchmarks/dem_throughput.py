"""DEM throughput on the paper's bed, for each effect switched on against the bare scene.

The bed: 32,768 spheres, d = 10 mm, 1 g, in a roofless cylinder of radius 20 d, prepared as
the ``paper`` preset prepares it (dem.bed.prepare.prepare_bed: poured with a soft linear spring,
relaxed with the stiff law k_n = 2e7 N/m, e = 0.9, and viscous drag, then run free; docs/lammps_reference.md:
a bed settled with soft springs pops when switched to stiff ones). The bed is cached in
``benchmarks/.cache/`` (bulk data, not committed).

Timed: the impact phase (a 1 g sphere at 40 m/s onto the bed centre), ``--steps`` steps
after 200 warm-up steps, dt = 3e-7 s, for each case and 1 and 2 threads; particle-steps per
second per case, and the ratio to the bare Hooke scene. Cohesion: bridges within reach (the
scene default), and in "+cohesion/contact" bridges that form on contact (the wet presets').

With the ``bench`` extra (PyPI ``lammps[mpi]``), the same scene, bed and projectile are written
as a LAMMPS input by dem.lammps and run on 1 and 2 MPI ranks in the same benchmark (same warm-up
and timed steps), round by round after ours; the ratio ours/LAMMPS is printed for each case
LAMMPS can run (no capillary cohesion in its GRANULAR package, and our probes are not
written), best against best and round by round. ``--no-lammps`` skips it. Writes
reports/benchmarks/dem_throughput.{json,csv,png}.

    pip install -e ".[bench]"
    python benchmarks/dem_throughput.py [--steps 2000] [--count 32768] [--no-lammps]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

from dem import __version__, lammps
from dem.bed.prepare import prepare_bed
from dem.bed.reproduce import load_preset
from dem.engine import Simulation, add_projectile, load_checkpoint, run_with_probes
from dem.scene import ImpactStage, parse_scene

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
D = 0.01

#: LAMMPS (22 Jul 2025, gran/hooke, same scene) on "this kind of machine", from
#: docs/lammps_reference.md: reference points, not our measurement (the measured LAMMPS figures of
#: this benchmark, where the extra is installed, are beside them in the output).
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
        if cohesion == "contact":
            d["cohesion"]["formation"] = "contact"
    if probes:
        d["probes"] = {"binned_peak": {"every": 10, "r_bins": 20, "z_bins": 11},
                       "energy": {"every": 100}}
    return d


def make_bed(count: int, cache: Path, progress=True) -> Path:
    """The paper preset's bed preparation (dem.bed.prepare.prepare_bed) on this benchmark's scene."""
    _, rep, _ = load_preset("paper")
    cached = (cache / f"bed_{count}" / "bed.npz").exists()
    path, info = prepare_bed(doc(count), rep, cache / f"bed_{count}", progress)
    if cached:
        print(f"bed of {count}: {path} (cached)")
    elif info:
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
    # the same, with bridges that form on contact (the wet campaign presets' rule): only the
    # pairs that touched hold one
    "hooke+friction+cohesion/contact": {"friction": True, "cohesion": "contact"},
}


WARMUP = 200


def impact_start(bed: Path, count: int, name: str, threads: int = 1):
    """The case's scene on the bed with the projectile added: (scene, sim, position, surface)."""
    d = doc(count, **CASES[name])
    sc = parse_scene(d, json.dumps(d))
    base = parse_scene(doc(count), json.dumps(doc(count)))
    sim = Simulation(sc, load_checkpoint(bed, base).state, dt=3e-7, threads=threads)
    # the impact: a 1 g sphere at 40 m/s on the centre
    stage = ImpactStage(diameter_m=D, mass_kg=1e-3, position_m=(0.0, 0.0, "surface+0.05d"),
                        velocity_mps=(0.0, 0.0, -40.0), duration_s=1.0)
    pos, zs = add_projectile(sim, stage)
    return sc, sim, pos, zs


def time_case(bed: Path, count: int, name: str, threads: int, steps: int,
              warmup: int = WARMUP) -> dict:
    """One timed run from the start: the case's scene on the bed with the projectile,
    ``warmup`` steps (compiles, and the projectile enters the bed), then ``steps`` timed steps
    with the scene's probes, if any."""
    _, sim, pos, zs = impact_start(bed, count, name, threads)
    if warmup:
        run_with_probes(sim, warmup, pos[:2], zs)
    n0 = sim.n_rebuilds
    wall = run_with_probes(sim, steps, pos[:2], zs)[0]["wall_s"]
    return {"wall_s": wall, "particles": sim.state.n, "rebuilds": sim.n_rebuilds - n0,
            "entries_per_particle": float(np.mean(np.diff(sim.start)))}


def time_lammps(bed: Path, count: int, name: str, ranks: int, steps: int, work: Path,
                warmup: int = WARMUP) -> dict:
    """The same run in LAMMPS (dem.lammps): same bed, projectile, dt, skin, warm-up, steps."""
    sc, sim, _, _ = impact_start(bed, count, name)
    s = sim.state
    a = s.active
    inp = lammps.write_lammps(sc, s.x[a], s.v[a], s.r[a], s.m[a], work / name, sim.dt, sim.skin,
                              warmup, steps)
    res = lammps.run_lammps(inp, ranks)
    return {"wall_s": res["wall_s"], "particles": res["atoms"], "lammps": res["lammps_version"]}


def _summary(name, steps, runs) -> dict:
    """Best and median of repeated runs of the same work. Runs repeat from the same start
    because the work changes along an impact (on the paper bed the contacts fall from ~76k
    to ~4k within 2000 steps as the wave shakes the bed loose): consecutive blocks would time
    different work. The best is the figure (another tenant on this machine only ever slows a
    run down); 1 and 2 threads (ranks) alternate, so that a slow spell hits both."""
    walls = [r["wall_s"] for r in runs]
    return {"case": name, "particles": runs[0]["particles"], "steps": steps,
            "wall_s": min(walls), "wall_s_repeats": walls,
            "particle_steps_per_s": runs[0]["particles"] * steps / min(walls),
            "particle_steps_per_s_median": runs[0]["particles"] * steps / float(np.median(walls)),
            **{k: runs[0][k] for k in ("rebuilds", "entries_per_particle", "lammps")
               if k in runs[0]}}


def _section(bed: Path, a, cases, steps: int, warmup: int, run_lmp: bool):
    """For each case, ``a.repeats`` rounds of: ours on 1 and 2 threads, then LAMMPS on 1 and
    2 ranks where it has the case (side by side: a slow spell of the machine falls on both
    codes, not on one); returns (rows, lammps_rows), ours with the ratio to LAMMPS, best
    against best, and round by round (``ratio_to_lammps_rounds``: its median and range)."""
    rows, lmp_rows = [], []
    numba_threads = numba.config.NUMBA_NUM_THREADS
    with tempfile.TemporaryDirectory() as tmp:
        for name in cases:
            # no capillary bridge in LAMMPS' GRANULAR package; our probes have no LAMMPS
            # counterpart here (the hooke row is that scene without them)
            lmp_case = run_lmp and "cohesion" not in name and "probes" not in name
            runs = {1: [], 2: []}
            lruns = {1: [], 2: []}
            for _ in range(a.repeats):
                for threads in (1, 2):
                    runs[threads].append(time_case(bed, a.count, name, threads, steps, warmup))
                numba.set_num_threads(numba_threads)
                for ranks in (1, 2) if lmp_case else ():
                    lruns[ranks].append(time_lammps(bed, a.count, name, ranks, steps,
                                                    Path(tmp), warmup))
            for threads in (1, 2):
                r = {**_summary(name, steps, runs[threads]), "threads": threads}
                rows.append(r)
                print(f"{name:26s} {threads} thread(s): {r['particle_steps_per_s'] / 1e6:6.2f} M "
                      f"particle-steps/s (best of {a.repeats}; median "
                      f"{r['particle_steps_per_s_median'] / 1e6:.2f}; {r['wall_s']:.2f} s, "
                      f"{r['rebuilds']} rebuilds, "
                      f"{r['entries_per_particle']:.1f} list entries per particle)")
            for ranks in (1, 2) if lmp_case else ():
                lr = {**_summary(name, steps, lruns[ranks]), "ranks": ranks}
                lmp_rows.append(lr)
                ours = next(o for o in rows if o["case"] == name and o["threads"] == ranks)
                ours["lammps_measured_per_s"] = lr["particle_steps_per_s"]
                ours["ratio_to_lammps_measured"] = ours["particle_steps_per_s"] / \
                    lr["particle_steps_per_s"]
                # round by round: rate over rate (the same steps; wall times of one round)
                per = ours["particles"] / lr["particles"]
                rounds = [per * lw / ow for ow, lw in zip(ours["wall_s_repeats"],
                                                          lr["wall_s_repeats"], strict=True)]
                ours["ratio_to_lammps_rounds"] = rounds
                print(f"LAMMPS {name:19s} {ranks} rank(s): "
                      f"{lr['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s "
                      f"(best of {a.repeats}; median "
                      f"{lr['particle_steps_per_s_median'] / 1e6:.2f}); ours/LAMMPS = "
                      f"{ours['ratio_to_lammps_measured']:.2f} best against best, "
                      f"{np.median(rounds):.2f} round by round (median; "
                      f"{min(rounds):.2f}-{max(rounds):.2f})")
    numba.set_num_threads(numba_threads)
    return rows, lmp_rows
    with tempfile.TemporaryDirectory() as tmp:
        for name in cases:
            if "cohesion" in name or "probes" in name:
                continue  # no capillary bridge in LAMMPS' GRANULAR package; our probes
                # have no LAMMPS counterpart here (the hooke row is that scene without them)
            runs = {1: [], 2: []}
            for _ in range(a.repeats):
                for ranks in (1, 2):
                    runs[ranks].append(time_lammps(bed, a.count, name, ranks, steps, Path(tmp),
                                                   warmup))
            for ranks in (1, 2):
                r = {**_summary(name, steps, runs[ranks]), "ranks": ranks}
                lmp_rows.append(r)
                ours = next(o for o in rows if o["case"] == name and o["threads"] == ranks)
                ours["lammps_measured_per_s"] = r["particle_steps_per_s"]
                ours["ratio_to_lammps_measured"] = ours["particle_steps_per_s"] / \
                    r["particle_steps_per_s"]
                print(f"LAMMPS {name:19s} {ranks} rank(s): "
                      f"{r['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s "
                      f"(best of {a.repeats}; median "
                      f"{r['particle_steps_per_s_median'] / 1e6:.2f}); ours/LAMMPS = "
                      f"{ours['ratio_to_lammps_measured']:.2f}")
    return rows, lmp_rows


def _case_list(ap, flag: str, text: str) -> list[str]:
    """The comma-separated case names of ``flag`` (empty: none), each one of CASES."""
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CASES]
    if bad:
        ap.error(f"{flag}: unknown case(s) {bad}; expected some of {list(CASES)}")
    return names


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=32768)
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per repeat")
    ap.add_argument("--repeats", type=int, default=3,
                    help="repeats of each case from the same start (best and median)")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--window-steps", type=int, default=5000,
                    help="also time the whole impact window from the projectile's start, as "
                         "the paper preset runs it (5000 steps = 1.5 ms at dt = 3e-7 s); 0: skip")
    ap.add_argument("--window-cases", default="hooke,hertz")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    ap.add_argument("--no-lammps", action="store_true", help="skip the LAMMPS runs")
    ap.add_argument("--render-only", action="store_true",
                    help="rewrite the plot and the HTML page from the existing JSON")
    a = ap.parse_args(argv)
    cases, window_cases = _case_list(ap, "--cases", a.cases), _case_list(ap, "--window-cases",
                                                                        a.window_cases)
    if a.render_only:
        out = json.loads((a.out / "dem_throughput.json").read_text())
        _plot_out(out, a.out)
        _html(out, a.out)
        print(f"written: {a.out / 'dem_throughput.html'}")
        return
    bed = make_bed(a.count, ROOT / "benchmarks" / ".cache")
    run_lmp = not a.no_lammps and lammps.find_lmp() is not None
    if not a.no_lammps and not run_lmp:
        print("LAMMPS not run: no lmp executable (pip install -e '.[bench]')")
    print(f"-- impact phase: {WARMUP} warm-up steps, then {a.steps} timed")
    rows, lmp_rows = _section(bed, a, cases, a.steps, WARMUP, run_lmp)
    win_rows, win_lmp = [], []
    if a.window_steps and window_cases:
        print(f"-- whole impact window: {a.window_steps} steps from the projectile's start")
        win_rows, win_lmp = _section(bed, a, window_cases, a.window_steps, 0,
                                     run_lmp)
    bare = {r["threads"]: r["particle_steps_per_s"] for r in rows if r["case"] == "hooke"}
    for r in rows:
        r["phase"] = "impact"
        r["relative_to_bare_hooke"] = r["particle_steps_per_s"] / bare.get(r["threads"], np.nan)
    for r in win_rows:
        r["phase"] = "window"
    for r in rows + win_rows:
        ref = LAMMPS_REFERENCE.get(f"{r['case']}_{r['threads']}")
        r["lammps_reference_per_s"] = ref
        if ref:
            r["ratio_to_lammps_reference_mid"] = r["particle_steps_per_s"] / (0.5 * sum(ref))
    from benchmarks.startup import cpu_model

    out = {"dem": __version__, "numba": numba.__version__, "python": platform.python_version(),
           "machine": platform.machine(), "cpu": cpu_model(), "cores": numba.config.NUMBA_NUM_THREADS,
           "dt_s": 3e-7, "warmup_steps": WARMUP, "repeats": a.repeats, "rows": rows,
           "lammps_rows": lmp_rows, "window_steps": a.window_steps, "window_rows": win_rows,
           "window_lammps_rows": win_lmp,
           "lammps_reference_note": "lammps_reference_per_s: from docs/lammps_reference.md (same "
           "scene, 'this kind of machine'), not rerun; lammps_rows / lammps_measured_per_s: "
           "run here, in this benchmark, on the same bed (dem.lammps)"}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "dem_throughput.json").write_text(json.dumps(out, indent=2, default=float) + "\n")
    import csv

    with open(a.out / "dem_throughput.csv", "w", newline="") as fh:
        keys = list(dict.fromkeys(k for r in rows + win_rows for k in r
                                  if k not in ("lammps_reference_per_s", "wall_s_repeats")))
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows + win_rows:
            w.writerow({k: v for k, v in r.items() if k != "lammps_reference_per_s"})
    _plot_out(out, a.out)
    _html(out, a.out)
    print(f"written: {a.out / 'dem_throughput.json'}, {a.out / 'dem_throughput.html'}")


def _plot_out(out: dict, folder: Path):
    w = out.get("window_steps") or 0
    _plot(out["rows"], out.get("lammps_rows", []), folder / "dem_throughput.png",
          out.get("window_rows", []), out.get("window_lammps_rows", []), w * out["dt_s"] * 1e3,
          machine=f"{out.get('cpu', 'CPU not recorded')}, {out['cores']} cores")


def _table(rows, lmp_rows, bare: bool) -> str:
    """One HTML table: ours (best, median), LAMMPS measured here, the ratio, the quoted figure."""
    lmp = {(r["case"], r["ranks"]): r for r in lmp_rows}
    head = ["case", "threads / ranks", "dem [M particle-steps/s]", "dem, median repeat"] + \
        (["dem / bare hooke"] if bare else []) + \
        ["LAMMPS here [M/s]", "dem / LAMMPS", "dem / LAMMPS, round by round (median, range)",
         "LAMMPS quoted in docs/lammps_reference.md [M/s]"]
    body = ""
    for r in rows:
        lr = lmp.get((r["case"], r["threads"]))
        ref = LAMMPS_REFERENCE.get(f"{r['case']}_{r['threads']}")
        med = r.get("particle_steps_per_s_median")
        cells = [r["case"], r["threads"], f"{r['particle_steps_per_s'] / 1e6:.2f}",
                 f"{med / 1e6:.2f}" if med else "-"]
        if bare:
            cells.append(f"{r['relative_to_bare_hooke']:.2f}")
        cells += [f"{lr['particle_steps_per_s'] / 1e6:.2f}" if lr else "-",
                  f"{r['ratio_to_lammps_measured']:.2f}" if lr else "-",
                  (f"{np.median(rr):.2f} ({min(rr):.2f}-{max(rr):.2f})"
                   if (rr := r.get("ratio_to_lammps_rounds")) else "-"),
                  f"{ref[0] / 1e6:.1f}-{ref[1] / 1e6:.1f}" if ref else "-"]
        body += "<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"
    return ('<table border=1 style="border-collapse:collapse"><tr>'
            + "".join(f"<th>{h}</th>" for h in head) + f"</tr>{body}</table>")


def _html(out: dict, folder: Path):
    """The tables and the bar charts as one page (reports/benchmarks/dem_throughput.html)."""
    import base64

    img = base64.b64encode((folder / "dem_throughput.png").read_bytes()).decode()
    lmp_all = out.get("lammps_rows", []) + out.get("window_lammps_rows", [])
    ver = lmp_all[0]["lammps"] if lmp_all else "not run"
    window = ""
    if out.get("window_rows"):
        win_ms = out["window_steps"] * out["dt_s"] * 1e3
        window = f"""<h2>The whole impact window ({out['window_steps']} steps, {win_ms:.3g} ms)</h2>
<p>From the projectile's start 0.05 d above the surface, as the paper preset runs each impact
(no warm-up: the kernels were compiled by the runs above). This averages the dense phase above
and the loose phase after it, where far fewer pairs touch.</p>
{_table(out['window_rows'], out.get('window_lammps_rows', []), bare=False)}"""
    html = f"""<!doctype html><html><head><meta charset="utf-8"><title>DEM throughput</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto}}img{{width:100%}}
td,th{{padding:3px 8px;text-align:right}}</style></head><body>
<h1>DEM throughput: the paper's bed, impact phase</h1>
<p>{out['rows'][0]['particles']} spheres, dt = {out['dt_s']:g} s; after
{out.get('warmup_steps', 200)} warm-up steps, {out['rows'][0]['steps']} timed steps, repeated
{out.get('repeats', 1)} times from the same start (the work changes along an impact: on this
bed the contacts fall from ~76k to ~4k within 2000 steps as the wave shakes the bed loose); the
best repeat is the figure (another tenant on the machine only slows a run down), the median
beside it; dem {out['dem']}, numba {out['numba']}, on
<b>{out.get('cpu', 'a CPU not recorded')}</b>, {out['cores']} cores. LAMMPS ({ver}) on the
same bed, projectile, contact law, walls, skin and steps (dem/lammps.py), 1 and 2 MPI ranks, in the same run of
<code>python benchmarks/dem_throughput.py</code>, repeated as ours: each round runs ours and then
LAMMPS, so that the ratio round by round compares runs minutes apart, not a case's runs against
the other code's a quarter of an hour later.</p>
<img src="data:image/png;base64,{img}">
<h2>Impact phase (the dense part: steps {out.get('warmup_steps', 200)} to
{out.get('warmup_steps', 200) + out['rows'][0]['steps']} after the start)</h2>
{_table(out['rows'], out.get('lammps_rows', []), bare=True)}
<p>No LAMMPS row for cohesion (no capillary bridge in its GRANULAR package) nor for our probes.
</p>{window}</body></html>"""
    (folder / "dem_throughput.html").write_text(html)


def _bars(ax, rows, lmp_rows, title):
    cases = list(dict.fromkeys(r["case"] for r in rows))
    series = [("dem", 1), ("dem", 2)] + ([("LAMMPS", 1), ("LAMMPS", 2)] if lmp_rows else [])
    w = 0.8 / len(series)
    colors = {("dem", 1): "C0", ("dem", 2): "C1", ("LAMMPS", 1): "0.55", ("LAMMPS", 2): "0.3"}
    for k, (code, n) in enumerate(series):
        src, key = (rows, "threads") if code == "dem" else (lmp_rows, "ranks")
        vals = [next((r["particle_steps_per_s"] / 1e6 for r in src
                      if r["case"] == c and r[key] == n), np.nan) for c in cases]
        lab = f"dem, {n} thread(s)" if code == "dem" else f"LAMMPS (measured here), {n} rank(s)"
        ax.bar(np.arange(len(cases)) + (k - (len(series) - 1) / 2) * w, vals, w, label=lab,
               color=colors[(code, n)])
    for key, (lo, hi) in LAMMPS_REFERENCE.items():
        case, th = key.rsplit("_", 1)
        if case in cases:
            xk = cases.index(case) + (int(th) - 1 - (len(series) - 1) / 2) * w
            ax.plot([xk - w / 2, xk + w / 2], [(lo + hi) / 2e6] * 2, "k--", lw=1)
    ax.set_xticks(range(len(cases)), cases, rotation=20, fontsize=8)
    ax.set_ylabel("M particle-steps / s")
    ax.set_title(title, fontsize=10)


def _plot(rows, lmp_rows, path, win_rows=(), win_lmp=(), window_ms=None, machine=""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if win_rows:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.4),
                                      gridspec_kw={"width_ratios": [3, 1]}, sharey=True)
        _bars(ax2, list(win_rows), list(win_lmp), f"Whole {window_ms:.3g} ms impact window")
    else:
        fig, ax = plt.subplots(figsize=(9, 4.2))
    _bars(ax, rows, lmp_rows, f"Impact phase, {rows[0]['particles'] - 1:,}-sphere bed (dashed: "
          "LAMMPS figures quoted in docs/lammps_reference.md)")
    ax.legend(fontsize=8, loc="upper right")
    if machine:
        fig.suptitle(machine, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
