"""What a tilt test's slip angle costs: theta_m of one wet layer against the tilt rate and the
time step, with the wall time of each test (accuracy against run time).

The quasi-static limit is what the lab measures (it tilts slowly); a DEM tilt is a ramp of
gravity's direction at a rate, and a faster ramp overshoots. The layer: dem.wetlayer.layer.LayerSpec's
default (16 x 12 grains, 6.4 thick, W = 0.0069, seed 1; Bond number
8.0 and bridges that form on contact, the ``wet`` campaign preset's), prepared once; each test starts from it at
``--start`` deg. Tests run as separate processes, ``--jobs`` at a time (2: both cores of the
machine this ran on busy, as a campaign keeps them).

    python benchmarks/tilt_convergence.py [--rates 20,10,5,2.5] [--dts 0.1,0.05,0.025]
        [--bond 8.0] [--formation contact|reach] [--name tilt_convergence]

Prints a table and writes reports/benchmarks/NAME.{json,png} (with the CPU model).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one(job):
    import numba

    from dem.wetlayer.layer import LayerSpec, prepare_layer, tilt_test

    numba.set_num_threads(1)
    W, seed, rate, dtf, start, work, bond, prep_dt, formation = job
    spec = LayerSpec(W=W, seed=seed, dt_fraction=prep_dt, bond=bond, bridge_formation=formation)
    layer = Path(work) / f"layer_dt{prep_dt:g}.npz"
    if not layer.exists():
        prepare_layer(spec, layer, threads=1)
    t0 = time.perf_counter()
    meta = tilt_test(spec, layer, Path(work) / f"tilt_r{rate:g}_dt{dtf:g}_L{prep_dt:g}.npz",
                     rate, start, threads=1, dt_fraction=dtf)
    return {"rate_deg_per_s": rate, "dt_fraction": dtf, "layer_dt_fraction": prep_dt,
            "slipped": meta["slipped"], "theta_slip_deg": meta["theta_slip_deg"],
            "mode": meta["mode"], "wall_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--W", type=float, default=0.0069)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rates", default="20,10,5,2.5")
    ap.add_argument("--dts", default="0.1,0.05,0.025", help="dt as a fraction of the contact time")
    ap.add_argument("--base-dt", type=float, default=0.05, help="dt fraction of the rate series")
    ap.add_argument("--base-rate", type=float, default=10.0, help="rate of the dt series")
    ap.add_argument("--start", type=float, default=50.0)
    ap.add_argument("--bond", default="8.0",
                    help="Bond number, or 'slab' (default: the wet campaign preset's 8.0)")
    ap.add_argument("--formation", default="contact", choices=("contact", "reach"),
                    help="how bridges form (default: the wet preset's, on contact)")
    ap.add_argument("--name", default="tilt_convergence", help="name of the output files")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/tilt_convergence"))
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    from benchmarks.startup import cpu_model
    from dem.wetlayer.layer import LayerSpec

    a.work = a.work / f"{a.formation}_bo{a.bond}_W{a.W:g}_s{a.seed}"  # layers cached per kind
    a.work.mkdir(parents=True, exist_ok=True)
    bond = a.bond if a.bond in ("slab", "grain") else float(a.bond)
    rates = [float(x) for x in a.rates.split(",")]
    dts = [float(x) for x in a.dts.split(",")]
    # the rate series on one layer; the dt series twice: on that same layer (the integration
    # error alone) and on a layer prepared with that dt (another packing: a realisation)
    f = a.formation
    jobs = [(a.W, a.seed, r, a.base_dt, a.start, str(a.work), bond, a.base_dt, f) for r in rates]
    jobs += [(a.W, a.seed, a.base_rate, d, a.start, str(a.work), bond, p, f) for d in dts
             if d != a.base_dt for p in (a.base_dt, d)]
    # the layers first (one per dt), so that parallel tests do not prepare the same one twice
    with ProcessPoolExecutor(a.jobs) as ex:
        list(ex.map(_prep, [(a.W, a.seed, d, str(a.work), bond, f)
                            for d in sorted(set(dts + [a.base_dt]))]))
        rows = list(ex.map(_one, jobs))
    slowest = min(rates)
    ref = next(r["theta_slip_deg"] for r in rows
               if r["rate_deg_per_s"] == slowest and r["dt_fraction"] == a.base_dt)
    for r in rows:
        r["minus_slowest_deg"] = r["theta_slip_deg"] - ref
    out = {"cpu": cpu_model(), "jobs": a.jobs, "W": a.W, "seed": a.seed, "start_deg": a.start,
           "bond_number": LayerSpec(W=a.W, bond=bond).bond_number, "bridge_formation": f,
           "layer": "dem.wetlayer.layer.LayerSpec default (16 x 12 x 6.4 d, d = 10 mm)", "rows": rows,
           "note": "the rate series shares one layer (prepared with the base dt); the dt series "
                   "runs on that layer and on a layer prepared with its own dt (another "
                   "packing: the difference is a realisation's, not the integrator's)"}
    print(f"{'rate [deg/s]':>12} {'dt frac':>8} {'theta_slip':>10} {'- slowest':>9} "
          f"{'mode':>8} {'wall [s]':>8}  layer prepared with")
    for r in rows:
        print(f"{r['rate_deg_per_s']:12g} {r['dt_fraction']:8g} {r['theta_slip_deg']:10.2f} "
              f"{r['minus_slowest_deg']:9.2f} {r['mode']:>8} {r['wall_s']:8.1f}  "
              f"dt {r['layer_dt_fraction']:g} t_c")
    print(f"CPU: {out['cpu']}, {a.jobs} tests at a time")
    a.out.mkdir(parents=True, exist_ok=True)
    from labkit.atomic import atomic_write_text

    atomic_write_text(a.out / f"{a.name}.json", json.dumps(out, indent=1))
    _plot(rows, a.base_dt, a.out / f"{a.name}.png")


def _prep(job):
    import numba

    from dem.wetlayer.layer import LayerSpec, prepare_layer

    numba.set_num_threads(1)
    W, seed, dtf, work, bond, formation = job
    layer = Path(work) / f"layer_dt{dtf:g}.npz"
    if not layer.exists():
        prepare_layer(LayerSpec(W=W, seed=seed, dt_fraction=dtf, bond=bond,
                                bridge_formation=formation), layer, threads=1)


def _plot(rows, base_dt, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    rs = [r for r in rows if r["dt_fraction"] == base_dt]
    ds = [r for r in rows if r not in rs]
    ax.plot([r["wall_s"] for r in rs], [r["theta_slip_deg"] for r in rs], "o-",
            label=f"tilt rate (dt = {base_dt:g} t_c)")
    for r in rs:
        ax.annotate(f"{r['rate_deg_per_s']:g} deg/s", (r["wall_s"], r["theta_slip_deg"]),
                    fontsize=7, xytext=(4, 4), textcoords="offset points")
    same = [r for r in ds if r["layer_dt_fraction"] == base_dt]
    own = [r for r in ds if r not in same]
    for sel, mk, lab in ((same, "s", "other dt, the same layer"),
                         (own, "^", "other dt, a layer prepared with it")):
        ax.plot([r["wall_s"] for r in sel], [r["theta_slip_deg"] for r in sel], mk, label=lab)
        for r in sel:
            ax.annotate(f"dt {r['dt_fraction']:g} t_c", (r["wall_s"], r["theta_slip_deg"]),
                        fontsize=7, xytext=(4, -10), textcoords="offset points")
    ax.set(xscale="log", xlabel="wall time of the tilt test [s]",
           ylabel=r"slip angle $\theta_m$ [deg]")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
