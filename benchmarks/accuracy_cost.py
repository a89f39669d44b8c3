"""What accuracy costs in time: error against wall time, measured (issue 7).

Sections done so far (the DEM time step, bed size and stiffness sections of issue 7 are still
to come):

- k +/- dk: linear propagation against Monte Carlo with 1e2..1e6 draws: the error of the 68 %
  interval (its two ends, against a 4e6-draw reference) against the time it took;
- alpha_peak picking: sampling rate 5..50 kS/s (decimation), low-pass on/off, sub-sample
  refinement on/off: rms error of alpha_peak on synthetic shots (known truth) against time;
- DEM number of impacts (``--dem-run RUN_DIR``, a finished ``dem reproduce`` run): random
  subsets of its impacts refitted, error of gamma1, gamma2, beta0 and k against all of them.

Each question gets a log-log plot and a two-line reading, in reports/accuracy_cost/
(index.html, *.png, accuracy_cost.json).

    python benchmarks/accuracy_cost.py [--fast] [--dem-run RUN_DIR]
"""

from __future__ import annotations

import argparse
import base64
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from obspy.signal.filter import lowpass  # noqa: E402

from labkit.model import k_from_attenuation  # noqa: E402
from labkit.reduce import ReductionParams, reduce_samples  # noqa: E402
from labkit.synth import SynthConfig, synth_waveform  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def k_section(fast: bool) -> dict:
    """Monte Carlo draws against the interval of a very long run; linear for comparison."""
    ref = k_from_attenuation(method="montecarlo", n_draws=1_000_000 if fast else 4_000_000, seed=99)
    rows = []
    draws = [100, 1000, 10_000, 100_000] + ([] if fast else [1_000_000])
    reps = 5 if fast else 10
    for n in draws:
        errs, times = [], []
        for s in range(reps):
            t0 = time.perf_counter()
            e = k_from_attenuation(method="montecarlo", n_draws=n, seed=s)
            times.append(time.perf_counter() - t0)
            errs.append(max(abs(e.k_low - ref.k_low), abs(e.k_high - ref.k_high)))
        rows.append({"method": "montecarlo", "n_draws": n, "time_s": float(np.median(times)),
                     "interval_error": float(np.sqrt(np.mean(np.square(errs)))),
                     "interval_error_sd": float(np.std(errs))})
    t0 = time.perf_counter()
    lin = k_from_attenuation(method="linear")
    tl = time.perf_counter() - t0
    rows.append({"method": "linear", "n_draws": 0, "time_s": tl,
                 "interval_error": max(abs(lin.k_low - ref.k_low), abs(lin.k_high - ref.k_high)),
                 "interval_error_sd": 0.0})
    return {"reference": {"k_low": ref.k_low, "k_high": ref.k_high, "n_draws": ref.n_draws},
            "rows": rows}


def pick_section(fast: bool) -> dict:
    """alpha_peak error on synthetic shots against the cost of picking."""
    rng = np.random.default_rng(7)
    n_shots = 100 if fast else 400
    cfg = SynthConfig(duration_s=0.05)
    shots = []
    for _ in range(n_shots):
        A = float(rng.gamma(7.47, 1.098))
        t, x = synth_waveform(A, float(rng.uniform(5e-3, 10e-3)), cfg, rng)
        shots.append((A, x))
    rows = []
    for fs in (5e3, 1e4, 2.5e4, 5e4):
        q = int(round(5e4 / fs))
        # decimation with an anti-alias low-pass: what a slower recorder would have recorded
        # (not timed: the lab pays only the reduction of what it recorded)
        recorded = [(A, lowpass(x, 0.4 * fs, 5e4, corners=4, zerophase=True)[::q] if q > 1 else x)
                    for A, x in shots]
        for lp in (None, 0.2 * fs):
            for refine in (False, True):
                params = ReductionParams(refine_peak=refine, lowpass_hz=lp, min_snr=0)
                errs = []
                t0 = time.perf_counter()
                for A, xd in recorded:
                    r = reduce_samples(xd, fs, params=params)
                    errs.append(r.alpha_peak_mps2 / A - 1)
                dt = (time.perf_counter() - t0) / n_shots
                errs = np.array(errs)
                rows.append({"sampling_rate_hz": fs, "lowpass_hz": lp, "refine": refine,
                             "time_per_shot_s": dt, "rms_rel_error": float(np.sqrt(np.mean(errs**2))),
                             "bias_rel": float(np.mean(errs))})
    return {"n_shots": n_shots, "pulse_s": cfg.pulse_s, "noise_mps2": cfg.noise_mps2, "rows": rows}


def impacts_section(run_dir: Path, subsets: int = 8) -> dict:
    """Number of impacts: refit random subsets of a finished ``dem reproduce`` run's impacts.

    Error of gamma1, gamma2, beta0 and k (lab geometry) against the fit of all impacts at the fit
    speed, against the wall time those impacts cost (median impact wall time x n)."""
    from dem.fit import fit_attenuation, load_impacts

    settings = json.loads((run_dir / "reproduce_settings.json").read_text())
    z = np.load(run_dir / "bed.npz")
    doc = json.loads(str(z["scene_toml"]))
    d = doc["particles"]["diameter_m"]
    v = settings["fit_speed_mps"]
    imps = [i for i in load_impacts(run_dir) if float(i["speed_mps"]) == v]
    kw = dict(speed_mps=v, z_range=tuple(settings["fit_z_range"]), r_max=settings["fit_r_max"])

    def quantities(sel):
        law = fit_attenuation(sel, d, d, **kw).law
        return {"gamma1": law.gamma1, "gamma2": law.gamma2, "beta0": law.beta0,
                "k": k_from_attenuation(law, method="linear").k}

    full = quantities(imps)
    t_imp = float(np.median([float(i["wall_s"]) for i in imps]))
    rng = np.random.default_rng(3)
    rows = []
    for n in sorted({1, 2, 3, 5, 7, len(imps)} - {0}):
        if n > len(imps):
            continue
        vals = []
        for _ in range(subsets if n < len(imps) else 1):
            idx = rng.choice(len(imps), n, replace=False)
            try:
                vals.append(quantities([imps[i] for i in idx]))
            except (ValueError, TypeError):
                continue
        if not vals:
            continue
        row = {"n_impacts": n, "wall_s": n * t_imp, "n_fits": len(vals)}
        for q in ("gamma1", "gamma2", "beta0", "k"):
            e = np.array([x[q] - full[q] for x in vals])
            row[f"{q}_rms_error"] = float(np.sqrt(np.mean(e**2)))
            row[f"{q}_rel_rms_error"] = float(np.sqrt(np.mean(e**2)) / abs(full[q]))
        rows.append(row)
    return {"run_dir": str(run_dir), "speed_mps": v, "n_available": len(imps),
            "impact_wall_s": t_imp, "full": full, "rows": rows}


def dt_section(run_dir: Path, fractions=(10, 25, 50, 100, 200)) -> dict:
    """Time step: the impacts at the fit speed of a finished ``dem reproduce`` run, rerun from
    its bed with dt = t_c / N; gamma1, gamma2, beta0 and k against the finest dt, against wall
    time."""
    import time as _time

    from dem.engine import contact_time
    from dem.ensemble import plan_impacts, run_ensemble
    from dem.fit import fit_attenuation, load_impacts
    from dem.scene import parse_scene

    settings = json.loads((run_dir / "reproduce_settings.json").read_text())
    z = np.load(run_dir / "bed.npz")
    doc = json.loads(str(z["scene_toml"]))
    scene = parse_scene(doc, json.dumps(doc))
    tc = contact_time(scene)
    d = doc["particles"]["diameter_m"]
    v = settings["fit_speed_mps"]
    n_imp = min(settings["impacts_per_speed"], 4)
    kw = dict(speed_mps=v, z_range=tuple(settings["fit_z_range"]), r_max=settings["fit_r_max"])
    rows = []
    for frac in fractions:
        sub = run_dir / "dt_study" / f"tc_over_{frac}"
        sub.mkdir(parents=True, exist_ok=True)
        specs = plan_impacts(sub, [v], n_imp, settings["impact_radius_m"], doc["particles"]["seed"])
        t0 = _time.perf_counter()
        res = run_ensemble(run_dir / "bed.npz", json.dumps(doc), specs, settings["duration_s"],
                           progress=False, dt_s=tc / frac)
        wall = sum(float(np.load(sp.path)["wall_s"]) for sp in specs)
        law = fit_attenuation(load_impacts(sub), d, d, **kw).law
        rows.append({"dt_over_tc": 1 / frac, "dt_s": tc / frac, "impacts": n_imp,
                     "wall_s_one_core": wall, "elapsed_s": _time.perf_counter() - t0,
                     "failed": len(res["failed"]), "gamma1": law.gamma1, "gamma2": law.gamma2,
                     "beta0": law.beta0, "k": k_from_attenuation(law, method="linear").k,
                     "stderr": law.stderr})
    ref = rows[-1]
    for r in rows:
        for q in ("gamma1", "gamma2", "beta0", "k"):
            r[f"{q}_rel_error"] = abs(r[q] - ref[q]) / abs(ref[q])
    return {"run_dir": str(run_dir), "contact_time_s": tc, "speed_mps": v, "rows": rows}


def _plots(res, out: Path):
    figs = {}
    k = res["k"]["rows"]
    mc = [r for r in k if r["method"] == "montecarlo"]
    lin = next(r for r in k if r["method"] == "linear")
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.errorbar([r["time_s"] for r in mc], [r["interval_error"] for r in mc],
                yerr=[r["interval_error_sd"] for r in mc], fmt="o-", label="Monte Carlo")
    for r in mc:
        ax.annotate(f"{r['n_draws']:.0e}", (r["time_s"], r["interval_error"]), fontsize=7)
    ax.plot([lin["time_s"]], [lin["interval_error"]], "rs", label="linear (symmetric)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("error of the 68 % interval ends [-]")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "k_draws.png", dpi=130)
    plt.close(fig)
    figs["k"] = out / "k_draws.png"
    p = res["pick"]["rows"]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for lp in (False, True):
        for refine in (False, True):
            sel = [r for r in p if (r["lowpass_hz"] is not None) == lp and r["refine"] == refine]
            ax.plot([r["time_per_shot_s"] for r in sel], [r["rms_rel_error"] for r in sel], "o-",
                    label=f"low-pass {'on' if lp else 'off'}, refine {'on' if refine else 'off'}")
            for r in sel:
                ax.annotate(f"{r['sampling_rate_hz'] / 1e3:g}k", (r["time_per_shot_s"],
                                                                 r["rms_rel_error"]), fontsize=6)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per shot [s]")
    ax.set_ylabel("rms relative error of alpha_peak [-]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "picking.png", dpi=130)
    plt.close(fig)
    figs["pick"] = out / "picking.png"
    if res.get("impacts"):
        rows = [r for r in res["impacts"]["rows"] if r["n_impacts"] < res["impacts"]["n_available"]]
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for q in ("gamma1", "gamma2", "beta0", "k"):
            ax.plot([r["wall_s"] for r in rows], [r[f"{q}_rel_rms_error"] for r in rows], "o-",
                    label=q)
        for r in rows:
            ax.annotate(str(r["n_impacts"]), (r["wall_s"], r["k_rel_rms_error"]), fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the impacts [s] (2 cores: halve)")
        ax.set_ylabel(f"relative rms error against all {res['impacts']['n_available']} impacts [-]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, which="both")
        fig.tight_layout()
        fig.savefig(out / "dem_impacts.png", dpi=130)
        plt.close(fig)
        figs["impacts"] = out / "dem_impacts.png"
    if res.get("dt"):
        rows = res["dt"]["rows"][:-1]
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for q in ("gamma1", "gamma2", "beta0", "k"):
            ax.plot([r["wall_s_one_core"] for r in rows], [max(r[f"{q}_rel_error"], 1e-6) for r in rows],
                    "o-", label=q)
        for r in rows:
            ax.annotate(f"tc/{round(1 / r['dt_over_tc'])}", (r["wall_s_one_core"], max(r["k_rel_error"], 1e-6)),
                        fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the impacts, one core [s]")
        ax.set_ylabel("relative difference from dt = t_c/200 [-]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, which="both")
        fig.tight_layout()
        fig.savefig(out / "dem_dt.png", dpi=130)
        plt.close(fig)
        figs["dt"] = out / "dem_dt.png"
    return figs


def _reading(res) -> dict:
    mc = [r for r in res["k"]["rows"] if r["method"] == "montecarlo"]
    lin = next(r for r in res["k"]["rows"] if r["method"] == "linear")
    good = next((r for r in mc if r["interval_error"] < 1e-4), mc[-1])
    p = res["pick"]["rows"]
    best = min(p, key=lambda r: r["rms_rel_error"])
    ok = [r for r in p if r["rms_rel_error"] < 2 * best["rms_rel_error"]]
    cheap = min(ok, key=lambda r: r["time_per_shot_s"])
    raw5 = next(r for r in p if r["sampling_rate_hz"] == 5e3 and not r["refine"]
                and r["lowpass_hz"] is None)
    out = {}
    if res.get("dt"):
        rows = res["dt"]["rows"]
        parts = [f"t_c/{round(1 / r['dt_over_tc'])}: k {r['k_rel_error']:.1%}, gamma1 "
                 f"{r['gamma1_rel_error']:.1%} ({r['wall_s_one_core']:.0f} s)" for r in rows[:-1]]
        st = rows[-1]["stderr"]
        out["dt"] = ("Difference from t_c/200 with the same impact points: " + "; ".join(parts)
                     + f". For scale, the fit's own 1-sigma error of gamma1 is {st['gamma1']:.2g} "
                     f"(of {rows[-1]['gamma1']:.3g}). Where the differences do not fall steadily "
                     "with dt, the impact's chaotic dynamics make another dt act like another "
                     "realisation: read them against the scatter between impacts (next section).")
    if res.get("impacts"):
        im = res["impacts"]
        rows = [r for r in im["rows"] if r["n_impacts"] < im["n_available"]]
        def fmt(r):
            return (f"{r['n_impacts']} impacts ({r['wall_s']:.0f} s of one core): gamma1 "
                    f"{r['gamma1_rel_rms_error']:.0%}, gamma2 {r['gamma2_rel_rms_error']:.0%}, "
                    f"beta0 {r['beta0_rel_rms_error']:.0%}, k {r['k_rel_rms_error']:.0%}")
        out["impacts"] = (
            f"Relative rms scatter against all {im['n_available']} impacts: "
            + "; ".join(fmt(r) for r in rows if r["n_impacts"] in (3, 5))
            + ". With 1-2 impacts k scatters by "
            + ", ".join(f"{r['k_rel_rms_error']:.0%}" for r in rows if r["n_impacts"] <= 2)
            + ". Subsets come from the same "
              f"{im['n_available']} impacts, so sizes close to it understate the scatter.")
    return out | {
        "k": f"Linear propagation takes {lin['time_s'] * 1e3:.1f} ms but misplaces the skewed "
             f"interval by {lin['interval_error']:.4f}; Monte Carlo reaches 1e-4 on the interval "
             f"ends at {good['n_draws']:.0e} draws ({good['time_s']:.2f} s). Use Monte Carlo with "
             f">= {good['n_draws']:.0e} draws when the interval is reported; linear for a quick look.",
        "pick": f"Best: {best['sampling_rate_hz'] / 1e3:g} kS/s, low-pass "
                f"{'on' if best['lowpass_hz'] else 'off'}, refine {'on' if best['refine'] else 'off'}: "
                f"rms {best['rms_rel_error']:.2%}. Within 2x of it for the least time: "
                f"{cheap['sampling_rate_hz'] / 1e3:g} kS/s, refine {'on' if cheap['refine'] else 'off'} "
                f"({cheap['rms_rel_error']:.2%}, {cheap['time_per_shot_s'] * 1e3:.2f} ms/shot); "
                f"5 kS/s without refinement misses the peak by {raw5['rms_rel_error']:.1%} rms.",
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "accuracy_cost")
    ap.add_argument("--dem-run", type=Path, default=None,
                    help="a finished `dem reproduce` run folder: refit subsets of its impacts")
    ap.add_argument("--dem-dt-run", type=Path, default=None,
                    help="a finished `dem reproduce` run folder: rerun its impacts at dt = t_c/10..t_c/200")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    res = {"k": k_section(a.fast), "pick": pick_section(a.fast), "fast": a.fast}
    if a.dem_run is not None:
        res["impacts"] = impacts_section(a.dem_run, 4 if a.fast else 8)
    if a.dem_dt_run is not None:
        res["dt"] = dt_section(a.dem_dt_run)
    res["reading"] = _reading(res)
    figs = _plots(res, a.out)
    (a.out / "accuracy_cost.json").write_text(json.dumps(res, indent=2, default=float) + "\n")
    img = {k: base64.b64encode(v.read_bytes()).decode() for k, v in figs.items()}
    imp_html = ""
    if "dt" in img:
        imp_html += (f"<h2>DEM: time step</h2><img src='data:image/png;base64,{img['dt']}'>"
                     f"<p>{res['reading']['dt']}</p><p>Run folder {res['dt']['run_dir']}: the "
                     "impacts at the fit speed rerun from its bed at each dt, same impact points.</p>")
    if "impacts" in img:
        im = res["impacts"]
        imp_html += (f"<h2>DEM: number of impacts</h2><img src='data:image/png;base64,{img['impacts']}'>"
                    f"<p>{res['reading']['impacts']}</p><p>Random subsets of the "
                    f"{im['n_available']} impacts at {im['speed_mps']:g} m/s of {im['run_dir']} "
                    f"refitted; one impact costs {im['impact_wall_s']:.0f} s on one core.</p>")
    html = f"""<!doctype html><html><head><meta charset="utf-8"><title>What accuracy costs in
time</title><style>body{{font-family:sans-serif;max-width:900px;margin:2em auto}}img{{width:70%}}
</style></head><body><h1>What accuracy costs in time</h1>
<h2>k +/- dk: linear against Monte Carlo</h2><img src="data:image/png;base64,{img['k']}">
<p>{res['reading']['k']}</p>
<h2>alpha_peak picking: sampling rate, low-pass, refinement</h2>
<img src="data:image/png;base64,{img['pick']}"><p>{res['reading']['pick']}</p>
<p>Synthetic shots: {res['pick']['n_shots']} impulses of {res['pick']['pulse_s'] * 1e3:g} ms,
noise {res['pick']['noise_mps2'] * 1e3:g} mm/s2; decimation from 50 kS/s with a zero-phase
anti-alias low-pass at 0.4 fs (not timed); the time is that of the reduction of each record.</p>
{imp_html}
<p>Still to come (issue 7): DEM bed size and stiffness against the fitted exponents and k, and
the time step on the paper-size bed.</p></body></html>"""
    (a.out / "index.html").write_text(html)
    for k, v in res["reading"].items():
        print(f"{k}: {v}")
    print(f"written: {a.out / 'index.html'}")


if __name__ == "__main__":
    main()
