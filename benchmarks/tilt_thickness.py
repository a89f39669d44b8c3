"""theta_m against the layer's thickness: tilt tests of wet layers of several thicknesses at one
Bond number, against the Mohr-Coulomb slab (a cohesive layer slipping on its base).

A cohesive slab of thickness h on an incline slips when its weight's downslope part beats the
base's friction and cohesion c: rho g h sin(theta) = mu rho g h cos(theta) + c, i.e.

    sin(theta_m) = mu cos(theta_m) + C d / h,   C = c / (rho_layer g d)

(Halsey & Levine 1998, PRL 80, 3141; Nowak, Samadani & Kudrolli 2005, Nature Phys. 1, 50:
theta_m of a wet pile depends on its size). At a fixed Bond number C is a constant of the
bridges and the packing, so theta_m falls with h towards the dry friction angle. This is why
the DEM's layer cannot keep the lab's Bond number (Bo = 110 with 70 grains of depth) at 6 grains
of depth, and what the ``slab`` scaling of dem.wetlayer.layer (Bo d / h kept) assumes.

The layers: dem.wetlayer.layer.LayerSpec's (16 x 12 grains of 10 mm on a base 40 long, W = 0.0069,
bridges on contact, Bond number 8.0: the wet campaign preset's) at nominal thicknesses
``--thicknesses`` [d], two seeds each; each is prepared and tilted from 20 deg at 10 deg/s as
the campaign does (so the preset's own thickness reproduces the campaign's tilt tests), ``--jobs``
at a time. (mu, C) are fitted by least squares over the layers that slipped, whether as a block
or at the surface (the slab law holds for any plane through a Mohr-Coulomb layer; a thick layer
fails within itself, above its base: each row says which); a layer that never slipped below
``--max-deg`` is a lower bound, drawn and listed as such, not fitted.

    python benchmarks/tilt_thickness.py [--thicknesses 5,6,8,10] [--seeds 1,2] [--jobs 2]

Prints a table and writes reports/benchmarks/tilt_thickness.{json,png} (with the CPU model).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one(job):
    import numba

    from dem.wetlayer.layer import LayerSpec, prepare_layer, tilt_test

    numba.set_num_threads(1)
    h, seed, W, bond, start, rate, max_deg, work = job
    spec = LayerSpec(W=W, seed=seed, thickness_d=h, bond=bond, bridge_formation="contact")
    t0 = time.perf_counter()
    layer = Path(work) / f"layer_h{h:g}_s{seed}.npz"
    info = prepare_layer(spec, layer, threads=1)
    t1 = time.perf_counter()
    meta = tilt_test(spec, layer, Path(work) / f"tilt_h{h:g}_s{seed}.npz", rate, start,
                     max_deg, threads=1)
    return {"thickness_nominal_d": h, "seed": seed, "thickness_d": info["thickness_d"],
            "grains": info["grains"], "packing_fraction": info["packing_fraction"],
            "slipped": bool(meta["slipped"]), "theta_slip_deg": meta["theta_slip_deg"],
            "mode": meta["mode"], "prepare_wall_s": t1 - t0,
            "tilt_wall_s": time.perf_counter() - t1}


def fit_slab(theta_deg, thickness_d):
    """Least squares of sin(theta) = mu cos(theta) + C / (h/d) over the layers: (mu, C), their
    standard errors (from the residuals, n - 2 degrees of freedom) and the residuals in
    sin(theta) [-]."""
    th = np.radians(np.asarray(theta_deg, float))
    h = np.asarray(thickness_d, float)
    A = np.column_stack([np.cos(th), 1.0 / h])
    y = np.sin(th)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    dof = len(y) - 2
    if dof > 0:
        s2 = float(res @ res) / dof
        err = np.sqrt(np.diag(s2 * np.linalg.inv(A.T @ A)))
    else:
        err = np.full(2, np.nan)
    return {"mu": float(coef[0]), "mu_err": float(err[0]), "C": float(coef[1]),
            "C_err": float(err[1]), "dof": dof, "residuals": res.tolist()}


def slab_angle_deg(mu: float, C: float, h_d: float) -> float:
    """theta with sin(theta) = mu cos(theta) + C / h [deg]; 90 where the slab hangs at any angle
    (C / h >= 1: its cohesion alone carries its weight)."""
    if C / h_d >= 1.0:
        return 90.0
    # sin(t) - mu cos(t) = sqrt(1 + mu^2) sin(t - atan(mu))
    return math.degrees(math.asin(C / h_d / math.sqrt(1 + mu * mu)) + math.atan(mu))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thicknesses", default="5,6,8,10", help="nominal thicknesses [d]")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--W", type=float, default=0.0069)
    ap.add_argument("--bond", type=float, default=8.0)
    ap.add_argument("--start", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--max-deg", type=float, default=89.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/tilt_thickness"))
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    ap.add_argument("--name", default="tilt_thickness")
    a = ap.parse_args(argv)
    from benchmarks.startup import cpu_model

    a.work.mkdir(parents=True, exist_ok=True)
    hs = [float(x) for x in a.thicknesses.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    jobs = [(h, s, a.W, a.bond, a.start, a.rate, a.max_deg, str(a.work))
            for h in sorted(hs, reverse=True) for s in seeds]  # the longest first
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as ex:
        rows = sorted(ex.map(_one, jobs), key=lambda r: (r["thickness_nominal_d"], r["seed"]))
    wall = time.perf_counter() - t0
    slips = [r for r in rows if r["slipped"]]
    fit = fit_slab([r["theta_slip_deg"] for r in slips], [r["thickness_d"] for r in slips]) \
        if len(slips) >= 2 else None
    print(f"{'h nominal':>9} {'seed':>4} {'h [d]':>6} {'grains':>6} {'theta_m':>8} {'mode':>8} "
          f"{'slab fit':>8} {'wall [s]':>8}")
    for r in rows:
        pred = slab_angle_deg(fit["mu"], fit["C"], r["thickness_d"]) if fit else float("nan")
        r["slab_fit_deg"] = pred
        ang = f"{r['theta_slip_deg']:8.2f}" if r["slipped"] else f">{a.max_deg:7g}"
        print(f"{r['thickness_nominal_d']:9g} {r['seed']:4d} {r['thickness_d']:6.2f} "
              f"{r['grains']:6d} {ang} {r['mode'] or '-':>8} {pred:8.2f} "
              f"{r['prepare_wall_s'] + r['tilt_wall_s']:8.1f}")
    left = [r for r in rows if r not in slips]
    if left:
        print("not fitted (" + "; ".join(
            f"h {r['thickness_d']:.2f} d seed {r['seed']}: never slipped below the largest "
            "angle: theta_m above it" for r in left) + ")")
    if fit:
        print(f"Mohr-Coulomb slab, sin(theta) = mu cos(theta) + C d / h, over {len(slips)} "
              f"layers: mu = {fit['mu']:.3f} +/- {fit['mu_err']:.3f} (friction angle "
              f"{math.degrees(math.atan(fit['mu'])):.1f} deg), C = {fit['C']:.3f} +/- "
              f"{fit['C_err']:.3f}; residuals in sin(theta) up to "
              f"{max(abs(x) for x in fit['residuals']):.3f}")
    print(f"CPU: {cpu_model()}, {a.jobs} layers at a time, {wall:.0f} s")
    out = {"cpu": cpu_model(), "jobs": a.jobs, "wall_s": wall, "W": a.W, "bond_number": a.bond,
           "bridge_formation": "contact", "start_deg": a.start, "rate_deg_per_s": a.rate,
           "max_deg": a.max_deg, "rows": rows, "slab_fit": fit,
           "model": "sin(theta_m) = mu cos(theta_m) + C d / h (Mohr-Coulomb slab on its base; "
                    "Halsey & Levine 1998, Nowak et al. 2005); fitted over every layer that "
                    "slipped (block and surface modes alike)"}
    a.out.mkdir(parents=True, exist_ok=True)
    from labkit.atomic import atomic_write_text

    atomic_write_text(a.out / f"{a.name}.json", json.dumps(out, indent=1))
    _plot(rows, fit, a.max_deg, a.out / f"{a.name}.png")


def _plot(rows, fit, max_deg, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    bound = [r for r in rows if not r["slipped"]]
    for mode, mk in (("block", "o"), ("surface", "s")):
        sel = [r for r in rows if r["slipped"] and r["mode"] == mode]
        if sel:
            ax.plot([r["thickness_d"] for r in sel], [r["theta_slip_deg"] for r in sel], mk,
                    label=f"tilt test, each layer: slipped {'as a block' if mode == 'block' else 'at its surface'}")
    if bound:
        ax.plot([r["thickness_d"] for r in bound], [max_deg] * len(bound), "^",
                label=f"never slipped below {max_deg:g} deg (a lower bound)")
    if fit:
        h = np.linspace(min(r["thickness_d"] for r in rows) * 0.9,
                        max(r["thickness_d"] for r in rows) * 1.1, 200)
        ax.plot(h, [slab_angle_deg(fit["mu"], fit["C"], x) for x in h], "-",
                label=f"slab: sin = mu cos + C d/h (mu {fit['mu']:.2f}, C {fit['C']:.2f})")
        ax.axhline(math.degrees(math.atan(fit["mu"])), ls=":", c="grey",
                   label="its friction angle (h -> infinity)")
    ax.axhline(68.4, ls="--", c="k", lw=0.8, label="paper's plateau (lab: 70 grains deep)")
    ax.set(xlabel="layer thickness h [grain diameters]", ylabel=r"slip angle $\theta_m$ [deg]")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
