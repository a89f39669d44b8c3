"""The same bed in LAMMPS, impact for impact: our engine's attenuation against LAMMPS's.

From a finished ``dem reproduce`` run (its bed and the impact files at the fit speed), each of
the first ``--impacts`` impacts is rerun in LAMMPS (bench extra, PyPI ``lammps[mpi]``) from the
same bed checkpoint, with the same projectile start, law, walls, gravity, time step, duration
and the same binned probe (dem.lammps.impact_in_lammps). Then, per depth of the fit range, the
two codes' alpha~(0, z~) and beta(z~) side by side, with the scatter between impacts, and the
fitted gamma1, beta0, gamma2 of each code from the same impacts.

Targets (issue 13): the codes' ensemble means within the impact-to-impact scatter at every
fitted depth; the fitted exponents within their combined errors.

    python benchmarks/cross_code.py --run RUN_DIR [--impacts 4] [--ranks 2]

Writes reports/benchmarks/cross_code.{json,png}; the accuracy-cost report shows it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.startup import cpu_model  # noqa: E402
from dem.bed.fit import ensemble_profiles, fit_attenuation, fit_gaussian  # noqa: E402
from dem.lammps import find_lmp, impact_in_lammps  # noqa: E402
from labkit.atomic import atomic_write_text  # noqa: E402


def _impact_dict(z, max_down) -> dict:
    return {"speed_mps": float(z["speed_mps"]), "max_down": max_down,
            "r_width_m": float(z["r_width_m"]), "z_width_m": float(z["z_width_m"]),
            "axis_t": np.zeros(0), "axis_series": np.zeros((0, max_down.shape[1])),
            "impact_xy_m": np.asarray(z["impact_xy_m"]), "surface_z_m": float(z["surface_z_m"])}


def per_impact_beta(imp: dict, d: float, z_tilde, r_max: float):
    """beta(z~) of one impact's profile (a Gaussian fit at each depth, no weights)."""
    T = math.sqrt(d / 9.80665)
    a = imp["max_down"] / (imp["speed_mps"] / T)
    r = (np.arange(a.shape[0]) + 0.5) * imp["r_width_m"] / d
    out = []
    for k in range(a.shape[1]):
        try:
            out.append(fit_gaussian(r, a[:, k], np.ones(a.shape[0]), r_max)[1])
        except (ValueError, TypeError):
            out.append(np.nan)
    return np.array(out)


def compare(ours: list[dict], theirs: list[dict], d: float, z_range, r_max, speed) -> dict:
    po = ensemble_profiles(ours, d, d)[speed]
    pl = ensemble_profiles(theirs, d, d)[speed]
    z = po.z_tilde
    inside = (z > z_range[0]) & (z < z_range[1])
    T = math.sqrt(d / 9.80665)
    ax_o = np.array([i["max_down"][0] / (speed / T) for i in ours])
    ax_l = np.array([i["max_down"][0] / (speed / T) for i in theirs])
    b_o = np.array([per_impact_beta(i, d, z, r_max) for i in ours])
    b_l = np.array([per_impact_beta(i, d, z, r_max) for i in theirs])
    rows = []
    for k in np.nonzero(inside)[0]:
        sd_a = float(np.nanstd(np.concatenate([ax_o[:, k], ax_l[:, k]]), ddof=1))
        sd_b = float(np.nanstd(np.concatenate([b_o[:, k], b_l[:, k]]), ddof=1))
        da = float(po.mean[0, k] - pl.mean[0, k])
        db = float(np.nanmean(b_o[:, k]) - np.nanmean(b_l[:, k]))
        rows.append({
            "z_tilde": float(z[k]),
            "alpha_ours": float(po.mean[0, k]), "alpha_lammps": float(pl.mean[0, k]),
            "alpha_sd_impacts": sd_a, "alpha_diff_over_sd": da / sd_a if sd_a > 0 else np.nan,
            "beta_ours": float(np.nanmean(b_o[:, k])), "beta_lammps": float(np.nanmean(b_l[:, k])),
            "beta_sd_impacts": sd_b, "beta_diff_over_sd": db / sd_b if sd_b > 0 else np.nan,
            "same_impact_alpha_ratio_mean": float(np.mean(ax_o[:, k] / ax_l[:, k])),
            "same_impact_alpha_ratio_sd": float(np.std(ax_o[:, k] / ax_l[:, k], ddof=1))
            if len(ours) > 1 else np.nan})
    fits = {}
    for name, imps in (("ours", ours), ("lammps", theirs)):
        f = fit_attenuation(imps, d, d, speed, tuple(z_range), r_max)
        fits[name] = {p: {"value": float(getattr(f.law, p)), "stderr": float(f.law.stderr[p])}
                      for p in ("alpha0", "gamma1", "beta0", "gamma2")}
    fit_cmp = {}
    for p in ("gamma1", "beta0", "gamma2"):
        a, b = fits["ours"][p], fits["lammps"][p]
        comb = math.hypot(a["stderr"], b["stderr"])
        fit_cmp[p] = {"diff": a["value"] - b["value"], "combined_err": comb,
                      "diff_over_err": (a["value"] - b["value"]) / comb if comb > 0 else np.nan}
    met_depths = all(abs(r["alpha_diff_over_sd"]) <= 1 and abs(r["beta_diff_over_sd"]) <= 1
                     for r in rows)
    met_fits = all(abs(v["diff_over_err"]) <= 1 for v in fit_cmp.values())
    return {"depths": rows, "fits": fits, "fit_comparison": fit_cmp,
            "target_depths_met": bool(met_depths), "target_fits_met": bool(met_fits),
            "n_impacts": len(ours)}


def figure(res: dict, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["depths"]
    z = np.array([r["z_tilde"] for r in rows])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for key, lab, mk, dz in (("ours", "dem (ours)", "o", -0.12), ("lammps", "LAMMPS", "s", 0.12)):
        a1.errorbar(z + dz, [r[f"alpha_{key}"] for r in rows],
                    yerr=[r["alpha_sd_impacts"] for r in rows], fmt=mk, mfc="none", capsize=3,
                    label=lab)
        a2.errorbar(z + dz, [r[f"beta_{key}"] for r in rows],
                    yerr=[r["beta_sd_impacts"] for r in rows], fmt=mk, mfc="none", capsize=3,
                    label=lab)
    a1.set_yscale("log")
    a2.set_yscale("log")
    a1.set_xlabel(r"$\tilde z$")
    a2.set_xlabel(r"$\tilde z$")
    a1.set_ylabel(r"$\tilde\alpha_{peak}(\tilde r = 0)$ (error bars: sd between impacts)")
    a2.set_ylabel(r"$\beta(\tilde z)$ (error bars: sd between impacts)")
    n = res["n_impacts"]
    a1.set_title(f"the same bed and {n} impacts, both codes", fontsize=9)
    for ax in (a1, a2):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a finished dem reproduce run folder")
    ap.add_argument("--bed", default=None, help="bed folder inside the run (default: bed_00 or "
                                                "the run itself)")
    ap.add_argument("--impacts", type=int, default=4)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/cross_code"))
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    if find_lmp() is None:
        sys.exit("no lmp: pip install -e '.[bench]'")
    run = a.run
    bed_dir = run / a.bed if a.bed else (run / "bed_00" if (run / "bed_00").is_dir() else run)
    rep = json.loads((run / "reproduce_settings.json").read_text())
    speed = float(rep["fit_speed_mps"])
    files = sorted(bed_dir.glob(f"impact_v{speed:g}_*.npz"))[: a.impacts]
    if len(files) < 2:
        sys.exit(f"{bed_dir}: fewer than 2 impacts at {speed:g} m/s")
    with np.load(bed_dir / "bed.npz") as z:
        doc = json.loads(str(z["scene_toml"]))
    d = doc["particles"]["diameter_m"]
    ours, theirs, timing = [], [], []
    t0 = time.perf_counter()
    for f in files:
        with np.load(f) as z:
            zz = {k: z[k] for k in z.files}
        lm = impact_in_lammps(bed_dir / "bed.npz", f, a.work / f.stem, ranks=a.ranks)
        ours.append(_impact_dict(zz, zz["max_down"]))
        theirs.append(_impact_dict(zz, lm["max_down"]))
        timing.append({"impact": f.name, "lammps_wall_s": lm["wall_s"],
                       "lammps_particle_steps_per_s": lm["particle_steps_per_s"],
                       "ours_wall_s_1_thread": float(zz["wall_s"])})
        print(f"{f.name}: LAMMPS {lm['wall_s']:.0f} s on {a.ranks} ranks", flush=True)
    res = compare(ours, theirs, d, rep["fit_z_range"], rep["fit_r_max"], speed)
    res.update(run=str(run), bed=bed_dir.name, speed_mps=speed, ranks=a.ranks, timing=timing,
               lammps=lm.get("lammps_version"), cpu=cpu_model(), wall_s=time.perf_counter() - t0)
    print(f"{'z~':>5} {'alpha ours':>11} {'LAMMPS':>9} {'diff/sd':>8} {'beta ours':>10} "
          f"{'LAMMPS':>9} {'diff/sd':>8} {'same-impact ratio':>18}")
    for r in res["depths"]:
        print(f"{r['z_tilde']:5g} {r['alpha_ours']:11.4g} {r['alpha_lammps']:9.4g} "
              f"{r['alpha_diff_over_sd']:+8.2f} {r['beta_ours']:10.4g} {r['beta_lammps']:9.4g} "
              f"{r['beta_diff_over_sd']:+8.2f} {r['same_impact_alpha_ratio_mean']:10.3f} +/- "
              f"{r['same_impact_alpha_ratio_sd']:.3f}")
    for p, v in res["fit_comparison"].items():
        o, lm_ = res["fits"]["ours"][p], res["fits"]["lammps"][p]
        print(f"{p}: ours {o['value']:.4g} +/- {o['stderr']:.2g}, LAMMPS {lm_['value']:.4g} +/- "
              f"{lm_['stderr']:.2g}: {v['diff_over_err']:+.2f} combined errors")
    print(f"depths within the impact scatter: {res['target_depths_met']}; fits within their "
          f"combined errors: {res['target_fits_met']}")
    a.out.mkdir(parents=True, exist_ok=True)
    figure(res, a.out / "cross_code.png")
    atomic_write_text(a.out / "cross_code.json", json.dumps(res, indent=2, default=float) + "\n")
    print(f"written: {a.out / 'cross_code.json'}")
    return res


if __name__ == "__main__":
    main()
