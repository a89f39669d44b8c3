"""What accuracy costs in time: error against wall time, measured (issue 7).

Sections:

- k +/- dk: linear propagation against Monte Carlo with 1e2..1e6 draws: the error of the 68 %
  interval (its two ends, against a 4e6-draw reference) against the time it took;
- alpha_peak picking: sampling rate 5..50 kS/s (decimation), low-pass on/off, sub-sample
  refinement on/off: rms error of alpha_peak on synthetic shots (known truth) against time;
- DEM number of impacts (``--dem-run RUN_DIR``, a finished ``dem reproduce`` run): random
  subsets of its impacts refitted, error of gamma1, gamma2, beta0 and k against all of them;
- DEM time step (``--dem-dt-run RUN_DIR``): its impacts rerun at dt = t_c/10..t_c/200;
- DEM bed size (``--dem-size-run PAPER_RUN``): the paper scene in cylinders of 8, 12, 16 d,
  against the paper run (20 d);
- DEM stiffness (``--dem-stiffness-run PAPER_RUN``): largest overlap 0.5 %, 1 %, 2 % (the
  paper run), 5 % of d, against the stiffest;
- DEM bed realisation (``--dem-bed-runs RUN RUN [RUN ...]``): the same preset on several beds.

Each question gets a log-log plot and a two-line reading, in reports/accuracy_cost/
(index.html, *.png, accuracy_cost.json). The DEM sections take minutes to an hour; a section
not asked for this time is kept from the previous accuracy_cost.json (its run folder is named).

    python benchmarks/accuracy_cost.py [--fast] [--dem-run RUN] [--dem-dt-run RUN]
        [--dem-size-run PAPER_RUN] [--dem-stiffness-run PAPER_RUN] [--n-impacts 6]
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
#: what the DEM sections compare: the fitted exponents and width, and k for the lab geometry
QUANTITIES = ("gamma1", "gamma2", "beta0", "k")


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
    from dem.bed.fit import fit_attenuation, load_impacts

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
        for q in QUANTITIES:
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

    from dem.bed.ensemble import plan_impacts, run_ensemble
    from dem.bed.fit import fit_attenuation, load_impacts
    from dem.engine import contact_time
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
        k = k_from_attenuation(law, method="linear")
        rows.append({"dt_over_tc": 1 / frac, "dt_s": tc / frac, "impacts": n_imp,
                     "wall_s_one_core": wall, "elapsed_s": _time.perf_counter() - t0,
                     "failed": len(res["failed"]), "gamma1": law.gamma1, "gamma2": law.gamma2,
                     "beta0": law.beta0, "k": k.k, "stderr": law.stderr,
                     "gamma1_err": law.stderr["gamma1"], "gamma2_err": law.stderr["gamma2"],
                     "beta0_err": law.stderr["beta0"], "k_err": k.k_err})
    ref = rows[-1]
    for r in rows:
        for q in QUANTITIES:
            r[f"{q}_rel_error"] = abs(r[q] - ref[q]) / abs(ref[q])
            # the same bed and impact points at every dt: the fits are not independent, so the
            # error bar is the fit's own 1-sigma error at that dt, not a combination
            r[f"{q}_rel_error_bar"] = r[f"{q}_err"] / abs(ref[q])
    return {"run_dir": str(run_dir), "contact_time_s": tc, "speed_mps": v, "rows": rows}



def _fit_setting(run_dir: Path, n_imp: int | None = None) -> dict:
    """gamma1, gamma2, beta0 (fit values and 1-sigma errors) and k +/- dk (linear, lab
    geometry) from the impacts at the fit speed stored in a run folder (the first n_imp)."""
    from dem.bed.fit import fit_attenuation, load_impacts

    settings = json.loads((run_dir / "reproduce_settings.json").read_text()) \
        if (run_dir / "reproduce_settings.json").exists() else None
    z = np.load(run_dir / "bed.npz")
    meta = json.loads(str(z["meta"]))
    rep = settings or meta["reproduce"]
    doc = json.loads(str(z["scene_toml"]))
    d = doc["particles"]["diameter_m"]
    v = rep["fit_speed_mps"]
    imps = sorted((i for i in load_impacts(run_dir) if float(i["speed_mps"]) == v),
                  key=lambda i: str(i.get("path", "")))
    imps = imps[:n_imp] if n_imp else imps
    law = fit_attenuation(imps, d, d, v, tuple(rep["fit_z_range"]), rep["fit_r_max"]).law
    k = k_from_attenuation(law, method="linear")
    out = {"n_impacts": len(imps), "impact_wall_s": float(sum(float(i["wall_s"]) for i in imps)),
           "bed_wall_s": float(meta.get("bed", {}).get("wall_s", np.nan)),
           "particles": int(len(z["r"])), "k": k.k, "k_err": k.k_err}
    for q in ("gamma1", "gamma2", "beta0"):
        out[q] = getattr(law, q)
        out[f"{q}_err"] = law.stderr[q]
    # a fit that ran away (e.g. a radial profile wider than the container) is not a number to
    # compare: flagged, and shown as failed
    out["fit_ok"] = bool(all(np.isfinite([out[q], out[f"{q}_err"]]).all()
                             for q in ("gamma1", "gamma2", "beta0"))
                         and 0 < out["beta0"] < 10 and 0 < out["gamma2"] < 5
                         and 0 < out["gamma1"] < 10)
    return out


def _run_setting(run_dir: Path, doc: dict, rep: dict, n_imp: int, bed_from=None,
                 bed_copy=None) -> dict:
    """Bed (poured; carried over from ``bed_from``'s state to this scene's law; or ``bed_copy``
    as it is), n_imp impacts at the fit speed, the fit. Resumable: what is on disk is reused."""
    import shutil

    from dem.bed.ensemble import plan_impacts, run_ensemble
    from dem.bed.prepare import prepare_bed, relax_bed
    from dem.engine import load_checkpoint
    from dem.scene import parse_scene

    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "bed.npz").exists():
        if bed_copy is not None:
            shutil.copy(bed_copy, run_dir / "bed.npz")
        elif bed_from is None:
            prepare_bed(doc, rep, run_dir, progress=False)
        else:
            z = np.load(bed_from)
            src = json.loads(str(z["scene_toml"]))
            state = load_checkpoint(bed_from, parse_scene(src, json.dumps(src))).state
            relax_bed(state, doc, rep, run_dir, progress=False)
    (run_dir / "reproduce_settings.json").write_text(json.dumps(rep, indent=2))
    specs = plan_impacts(run_dir, [rep["fit_speed_mps"]], n_imp, rep["impact_radius_m"],
                         doc["particles"]["seed"])
    res = run_ensemble(run_dir / "bed.npz", json.dumps(doc), specs, rep["duration_s"],
                       progress=False)
    if res["failed"]:
        raise RuntimeError(f"{run_dir}: impacts failed: {res['failed']}")
    return _fit_setting(run_dir, n_imp)


def _differences(rows, ref):
    """Each quantity's difference from the reference setting, relative, with a 1-sigma error
    bar from both fits' errors (the impacts of different settings are independent)."""
    for r in rows:
        for q in QUANTITIES:
            if not r.get("fit_ok", True):
                r[f"{q}_rel_diff"] = r[f"{q}_rel_diff_err"] = r[f"{q}_diff_sigmas"] = np.nan
                continue
            diff = r[q] - ref[q]
            err = np.hypot(r[f"{q}_err"], ref[f"{q}_err"]) if r is not ref else r[f"{q}_err"]
            r[f"{q}_rel_diff"] = abs(diff) / abs(ref[q])
            r[f"{q}_rel_diff_err"] = float(err / abs(ref[q]))
            r[f"{q}_diff_sigmas"] = float(abs(diff) / err) if r is not ref and err > 0 else 0.0
        r["is_reference"] = r is ref


def _reference(paper_run: Path, doc0: dict, rep: dict, n_imp: int) -> dict:
    """The paper scene on the paper run's own bed, n_imp impacts run now (the same engine and
    impact points as the other settings; shared by the size and stiffness sections)."""
    return _run_setting(paper_run / "study_reference", doc0, rep, n_imp,
                        bed_copy=paper_run / "bed.npz")


def size_section(paper_run: Path, radii_d=(8, 12, 16), n_imp: int = 6) -> dict:
    """Bed size: the paper scene in cylinders of radius 8, 12, 16 d (same bed thickness: the
    count scales with R^2), each poured and relaxed as the paper preset does, n_imp impacts at
    the fit speed; against the paper bed itself (R = 20 d), n_imp impacts run now."""
    from dem.bed.reproduce import load_preset

    doc0, rep, _ = load_preset("paper")
    d = doc0["particles"]["diameter_m"]
    r0 = next(w["radius_m"] for w in doc0["walls"] if w["type"] == "cylinder")
    ref = _reference(paper_run, doc0, rep, n_imp) | {"radius_d": r0 / d}
    rows = []
    for rd in radii_d:
        doc = json.loads(json.dumps(doc0))
        for w in doc["walls"]:
            if w["type"] == "cylinder":
                w["radius_m"] = rd * d
        doc["particles"]["count"] = int(round(doc0["particles"]["count"] * (rd * d / r0) ** 2))
        t0 = time.perf_counter()
        row = _run_setting(paper_run / "size_study" / f"R_{rd}d", doc, rep, n_imp)
        rows.append(row | {"radius_d": rd, "elapsed_s": time.perf_counter() - t0})
    rows.append(ref)
    _differences(rows, ref)
    return {"paper_run": str(paper_run), "rows": rows, "reference": "radius 20 d (the paper bed)"}


def stiffness_section(paper_run: Path, overlaps=(0.005, 0.01, 0.05), n_imp: int = 6) -> dict:
    """Stiffness: k_n set so that the largest overlap at the fit speed, V sqrt(m*/k_n) for a
    sphere onto one at rest, is 0.5 %, 1 %, 2 % (the paper run) or 5 % of d; dt = t_c / 52 at
    each (as the paper preset); the paper bed carried over to each law (relaxed with it, then
    run free); against the stiffest."""
    from dem.bed.reproduce import load_preset

    doc0, rep, _ = load_preset("paper")
    d = doc0["particles"]["diameter_m"]
    m_eff = doc0["particles"]["mass_kg"] / 2.0
    v = rep["fit_speed_mps"]
    kn0 = doc0["contact"]["stiffness_Npm"]
    rows = []
    for ov in sorted(set(overlaps) | {v * np.sqrt(m_eff / kn0) / d}):
        kn = m_eff * (v / (ov * d)) ** 2
        if abs(kn / kn0 - 1) < 1e-6:
            rows.append(_reference(paper_run, doc0, rep, n_imp) | {
                "overlap": ov, "stiffness_Npm": kn0, "dt_s": doc0["time"]["dt_s"]})
            continue
        doc = json.loads(json.dumps(doc0))
        doc["contact"]["stiffness_Npm"] = float(kn)
        doc["time"] = {"dt_s": doc0["time"]["dt_s"] * float(np.sqrt(kn0 / kn))}
        t0 = time.perf_counter()
        row = _run_setting(paper_run / "stiffness_study" / f"overlap_{ov:g}", doc, rep, n_imp,
                           bed_from=paper_run / "bed.npz")
        rows.append(row | {"overlap": ov, "stiffness_Npm": float(kn), "dt_s": doc["time"]["dt_s"],
                           "elapsed_s": time.perf_counter() - t0})
    ref = rows[0]
    _differences(rows, ref)
    return {"paper_run": str(paper_run), "rows": rows,
            "reference": f"largest overlap {ref['overlap']:.1%} of d"}


def beds_section(runs) -> dict:
    """Bed realisation: finished ``dem reproduce --preset paper`` runs of the same preset whose
    beds differ only by the rounding of their pours (other engine versions: another order of
    summation): the fitted numbers of each, all impacts at the fit speed, with their 1-sigma
    errors."""
    rows = []
    for run in runs:
        run = Path(run)
        r = _fit_setting(run)
        summ = json.loads((run / "reproduce.json").read_text()) \
            if (run / "reproduce.json").exists() else {}
        rows.append(r | {"run_dir": str(run), "dem": summ.get("dem", "?"),
                         "reproduce_wall_s": summ.get("wall_s", np.nan)})
    out = {"rows": rows}
    if len(rows) >= 2:
        # the largest difference between two beds, in sigmas of both fits; the scatter between
        # beds (sample standard deviation) against the beds' mean fit error
        out["sigmas"] = {q: max(float(abs(a[q] - b[q]) / np.hypot(a[f"{q}_err"], b[f"{q}_err"]))
                                for k, a in enumerate(rows) for b in rows[k + 1:])
                         for q in QUANTITIES}
        out["spread"] = {q: float(np.std([r[q] for r in rows], ddof=1)) for q in QUANTITIES}
        out["mean_err"] = {q: float(np.mean([r[f"{q}_err"] for r in rows])) for q in QUANTITIES}
    return out


def pour_section(beds, labels) -> dict:
    """Bed preparation: packing-fraction profiles of beds poured with different settings (the
    same seed), within 18 d of the axis, in slabs of d/4, with each bed's surface and times."""
    from dem.geometry import bed_surface, packing_profile

    rows = []
    for path, label in zip(beds, labels, strict=True):
        path = Path(path)
        with np.load(path) as z:
            x, r, kind = z["x"], z["r"], z["kind"]
        b = kind == 0
        d = 2 * float(np.mean(r[b]))
        mid, phi, _, _ = packing_profile(x[b], r[b], radius=18 * d)
        surf = bed_surface(x[b], r[b], radius=16 * d)
        info = json.loads((path.parent / "bed.json").read_text()) \
            if (path.parent / "bed.json").exists() else {}
        bulk = float(np.median(phi[(mid > 5 * d) & (mid < 15 * d)]))
        rows.append({"bed": str(path), "label": label, "z_d": (mid / d).tolist(), "phi": phi.tolist(),
                     "surface_d": surf / d, "bulk_phi": bulk,
                     "pour_wall_s": info.get("pour", {}).get("wall_s"),
                     "pour_steps": info.get("pour", {}).get("steps"),
                     "bed_wall_s": info.get("wall_s")})
    out = {"rows": rows}
    if len(rows) >= 2:
        a, b = rows[0], rows[1]
        n = min(len(a["phi"]), len(b["phi"]))
        za = np.array(a["z_d"][:n])
        keep = (za > 1.0) & (za < min(a["surface_d"], b["surface_d"]) - 1.0)
        # compared in slabs of one diameter (4 of the d/4 slabs)
        pa = np.array(a["phi"][:n])[keep]
        pb = np.array(b["phi"][:n])[keep]
        m = (len(pa) // 4) * 4
        diff = (pa[:m].reshape(-1, 4).mean(1) - pb[:m].reshape(-1, 4).mean(1))
        out["max_abs_diff_per_d"] = float(np.max(np.abs(diff)))
        out["surface_diff_d"] = float(a["surface_d"] - b["surface_d"])
    return out


def _finish_loglog(fig, ax, path: Path, xlabel: str, ylabel: str, legend_fontsize=None,
                   title: str | None = None, title_fontsize: float = 9) -> Path:
    """Log-log axes, labels, legend and grid; save at 130 dpi and close."""
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=title_fontsize)
    ax.legend(fontsize=legend_fontsize)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _dem_setting_plot(sec, key, label, fmt, out, name, title):
    rows = sec["rows"]
    ref = next(r for r in rows if r["is_reference"])
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for r in rows:
        if not r.get("fit_ok", True):
            ax.axvline(r["impact_wall_s"] / r["n_impacts"], color="r", ls="--", lw=1)
            ax.annotate(f"{fmt(r[key])}: fit failed", (r["impact_wall_s"] / r["n_impacts"], 0.3),
                        fontsize=7, color="r", rotation=90, va="center")
    for k, q in enumerate(QUANTITIES):
        sel = [r for r in rows if not r["is_reference"] and r.get("fit_ok", True)]
        t = [(r["impact_wall_s"] / r["n_impacts"]) * (1 + 0.03 * (k - 1.5)) for r in sel]
        y = np.maximum([r[f"{q}_rel_diff"] for r in sel], 1e-3)
        e = [r[f"{q}_rel_diff_err"] for r in sel]
        ax.errorbar(t, y, yerr=[np.minimum(e, y - 1e-3 * 0.999), e], fmt="o-", capsize=3,
                    label=q)
    for r in rows:
        if not r["is_reference"] and r.get("fit_ok", True):
            ax.annotate(fmt(r[key]), (r["impact_wall_s"] / r["n_impacts"], r["k_rel_diff"] + 1e-3),
                        fontsize=7)
    ax.axvline(ref["impact_wall_s"] / ref["n_impacts"], color="0.6", ls=":")
    ax.annotate(f"reference: {fmt(ref[key])}", (ref["impact_wall_s"] / ref["n_impacts"], 1.2e-3),
                fontsize=7, rotation=90, va="bottom")
    return _finish_loglog(fig, ax, out / name, "wall time of one impact, one core [s]",
                          f"|relative difference| from the reference {label} [-]", 8, title)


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
    figs["k"] = _finish_loglog(fig, ax, out / "k_draws.png", "wall time [s]",
                               "error of the 68 % interval ends [-]")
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
    figs["pick"] = _finish_loglog(fig, ax, out / "picking.png", "wall time per shot [s]",
                                  "rms relative error of alpha_peak [-]", 7)
    if res.get("impacts"):
        rows = [r for r in res["impacts"]["rows"] if r["n_impacts"] < res["impacts"]["n_available"]]
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for q in QUANTITIES:
            ax.plot([r["wall_s"] for r in rows], [r[f"{q}_rel_rms_error"] for r in rows], "o-",
                    label=q)
        for r in rows:
            ax.annotate(str(r["n_impacts"]), (r["wall_s"], r["k_rel_rms_error"]), fontsize=7)
        figs["impacts"] = _finish_loglog(
            fig, ax, out / "dem_impacts.png", "wall time of the impacts [s] (2 cores: halve)",
            f"relative rms error against all {res['impacts']['n_available']} impacts [-]", 8)
    if res.get("dt"):
        rows = res["dt"]["rows"][:-1]
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for k, q in enumerate(QUANTITIES):
            t = [r["wall_s_one_core"] * (1 + 0.03 * (k - 1.5)) for r in rows]
            y = np.array([max(r[f"{q}_rel_error"], 1e-4) for r in rows])
            if all(f"{q}_rel_error_bar" in r for r in rows):
                e = np.array([r[f"{q}_rel_error_bar"] for r in rows])
                ax.errorbar(t, y, yerr=[np.minimum(e, y * 0.999), e], fmt="o-", capsize=3,
                            label=q)
            else:
                ax.plot(t, y, "o-", label=q)
        for r in rows:
            ax.annotate(f"tc/{round(1 / r['dt_over_tc'])}", (r["wall_s_one_core"], max(r["k_rel_error"], 1e-4)),
                        fontsize=7)
        figs["dt"] = _finish_loglog(
            fig, ax, out / "dem_dt.png", "wall time of the impacts, one core [s]",
            "relative difference from dt = t_c/200 [-]", 8,
            "error bars: the fit's 1-sigma error at that dt (same impacts)", 8)
    if res.get("size"):
        figs["size"] = _dem_setting_plot(
            res["size"], "radius_d", "(R = 20 d)", lambda v: f"R={v:g}d", out, "dem_size.png",
            "Bed size: error bars 1 sigma (both fits)")
    if res.get("stiffness"):
        figs["stiffness"] = _dem_setting_plot(
            res["stiffness"], "overlap", "(stiffest)", lambda v: f"{v:.1%}", out,
            "dem_stiffness.png", "Stiffness (largest overlap / d): error bars 1 sigma")
    if res.get("pour"):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for r, st in zip(res["pour"]["rows"], ("k-", "r--"), strict=False):
            ax.plot(r["phi"], r["z_d"], st, lw=1, label=f"{r['label']}: surface {r['surface_d']:.2f} d")
        ax.set_xlabel("packing fraction (within 18 d of the axis, slabs of d/4)")
        ax.set_ylabel("height above the floor [d]")
        ax.set_xlim(0, 0.8)
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(alpha=0.3)
        ax.set_title("the paper bed poured two ways (one seed)", fontsize=9)
        fig.tight_layout()
        p = out / "dem_pour.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        figs["pour"] = p
    cross = out.parent / "benchmarks" / "cross_code.png"
    if res.get("cross_code") and cross.exists():
        figs["cross"] = cross
    return figs


def _setting_table(sec, key) -> str:
    head = "".join(f"<th>{q}</th>" for q in QUANTITIES)
    body = ""
    for r in sec["rows"]:
        cells = "".join(f"<td>{r[q]:.3g} &plusmn; {r[f'{q}_err']:.2g}</td>" for q in QUANTITIES)
        cells += "<td>yes</td>" if r.get("fit_ok", True) else "<td><b>failed</b></td>"
        body += (f"<tr><td>{r[key]:g}</td><td>{r['particles']}</td><td>{r['n_impacts']}</td>"
                 f"{cells}<td>{r['impact_wall_s'] / r['n_impacts']:.0f}</td></tr>")
    return (f"<table border=1 cellpadding=3><tr><th>{key}</th><th>particles</th><th>impacts</th>"
            f"{head}<th>fit</th><th>s per impact (1 core)</th></tr>{body}</table>")


def _setting_reading(sec, key, fmt) -> str:
    rows = [r for r in sec["rows"] if not r["is_reference"]]
    parts = []
    for r in rows:
        if not r.get("fit_ok", True):
            parts.append(f"{fmt(r[key])}: the fit fails (gamma2 {r['gamma2']:.3g}, beta0 "
                         f"{r['beta0']:.3g}): the radial profile is cut by the wall")
            continue
        qs = ", ".join(f"{q} {r[f'{q}_rel_diff']:.0%} ({r[f'{q}_diff_sigmas']:.1f} sigma)"
                       for q in QUANTITIES)
        parts.append(f"{fmt(r[key])}: {qs}; one impact {r['impact_wall_s'] / r['n_impacts']:.0f} "
                     f"s, bed {r['bed_wall_s']:.0f} s")
    return (f"Against {sec['reference']}: " + "; ".join(parts) + ". A difference under ~2 sigma "
            "is within the scatter of the impacts: more impacts, not another setting, would "
            "resolve it.")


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
    if res.get("pour") and "max_abs_diff_per_d" in res["pour"]:
        po = res["pour"]
        a, b = po["rows"][0], po["rows"][1]
        out["pour"] = (f"The paper bed poured at dt = t_c/10 takes {b['pour_wall_s']:.0f} s against "
                       f"{a['pour_wall_s']:.0f} s at t_c/33 ({b['bed_wall_s']:.0f} s against "
                       f"{a['bed_wall_s']:.0f} s with the relaxation and the free run), with the "
                       f"same packing profile: within {po['max_abs_diff_per_d']:.3f} in every "
                       f"diameter-thick slab between the floor and the surface, bulk "
                       f"{b['bulk_phi']:.4f} against {a['bulk_phi']:.4f}, surfaces "
                       f"{abs(po['surface_diff_d']):.2f} d apart.")
    if res.get("cross_code"):
        cc = res["cross_code"]
        worst_a = max(abs(r["alpha_diff_over_sd"]) for r in cc["depths"])
        worst_b = max(abs(r["beta_diff_over_sd"]) for r in cc["depths"])
        ratios = [r["same_impact_alpha_ratio_mean"] for r in cc["depths"]]
        fc = cc["fit_comparison"]
        out["cross_code"] = (
            f"{cc['n_impacts']} impacts of the paper preset at {cc['speed_mps']:g} m/s on our bed "
            f"({cc['bed']}), each rerun in LAMMPS ({cc.get('lammps', '?')}) from the same "
            "checkpoint, projectile start, law, walls and dt, with our bins: per fitted depth the "
            f"two codes' means differ by at most {worst_a:.2f} (axis alpha~) and {worst_b:.2f} "
            "(beta) impact-to-impact standard deviations; impact for impact, ours / LAMMPS on the "
            f"axis is {min(ratios):.3f}-{max(ratios):.3f}. Fitted from the same impacts: "
            + "; ".join(f"{p} {v['diff_over_err']:+.2f} combined errors" for p, v in fc.items())
            + (". Targets met." if cc["target_depths_met"] and cc["target_fits_met"] else
               ". Targets NOT all met."))
    if res.get("beds") and res["beds"].get("sigmas"):
        b = res["beds"]
        n = len(b["rows"])
        sd = b.get("spread")
        parts = [f"{q} " + " / ".join(f"{r[q]:.3g} +/- {r[f'{q}_err']:.2g}" for r in b["rows"])
                 + (f" (largest pair {b['sigmas'][q]:.1f} sigma apart" if n > 2 else
                    f" ({b['sigmas'][q]:.1f} sigma apart")
                 + (f"; scatter between beds {sd[q]:.2g} against a mean fit error "
                    f"{b['mean_err'][q]:.2g})" if sd else ")") for q in QUANTITIES]
        words = {2: "Two", 3: "Three", 4: "Four"}.get(n, str(n))
        out["beds"] = (f"{words} beds of the same preset, all impacts of each: " + "; ".join(parts)
                       + ". Where beds differ by more than ~2 sigma, or scatter more than one "
                       "fit's error, one bed's fit error understates the uncertainty: average "
                       "over beds, not only over impacts.")
    if res.get("size"):
        rows = res["size"]["rows"]
        bad = [r for r in rows if not r.get("fit_ok", True) or r["k_rel_diff"] > 0.5
               or r["gamma2_diff_sigmas"] > 3]
        out["size"] = _setting_reading(res["size"], "radius_d", lambda v: f"R = {v:g} d") + (
            " The radial profile's width at the deepest fitted depths (beta ~ 0.33 x 20^1.36 = "
            "20 d at z~ = 20 in the paper's law) reaches the wall in narrower beds: "
            + ", ".join(f"R = {r['radius_d']:g} d" for r in bad)
            + " give a distorted gamma2, beta0 and k. Keep R >= 20 d; no wider bed was run, so "
              "R = 20 d itself is not shown converged." if bad else "")
    if res.get("stiffness"):
        rows = res["stiffness"]["rows"]
        worst_k = max(rows, key=lambda r: r["k_rel_diff"])
        soft = max(rows, key=lambda r: r["overlap"])
        out["stiffness"] = _setting_reading(res["stiffness"], "overlap",
                                            lambda v: f"overlap {v:.1%}") + (
            f" k moves by at most {worst_k['k_rel_diff']:.0%} ({worst_k['k_diff_sigmas']:.1f} "
            f"sigma), while one impact at {soft['overlap']:.0%} overlap costs "
            f"{rows[0]['impact_wall_s'] / soft['impact_wall_s']:.1f}x less than at "
            f"{rows[0]['overlap']:.1%}. Bed times: relaxation of the paper bed carried over to "
            "each law (the paper run's row: its full preparation).")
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
    ap.add_argument("--dem-size-run", type=Path, default=None,
                    help="a finished `dem reproduce --preset paper` run: beds of R = 8, 12, 16 d against it")
    ap.add_argument("--dem-stiffness-run", type=Path, default=None,
                    help="a finished `dem reproduce --preset paper` run: overlaps 0.5 %%..5 %% of d")
    ap.add_argument("--dem-bed-runs", type=Path, nargs="+", default=None,
                    help="finished runs of one preset on different beds: bed-to-bed scatter")
    ap.add_argument("--dem-pour-beds", type=Path, nargs=2, default=None,
                    metavar=("REFERENCE_BED", "FAST_BED"),
                    help="two bed.npz of one seed poured at dt = t_c/33 and t_c/10: profiles")
    ap.add_argument("--n-impacts", type=int, default=6,
                    help="impacts per setting in the size and stiffness sections")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    old_path = a.out / "accuracy_cost.json"
    old = json.loads(old_path.read_text()) if old_path.exists() else {}
    res = {"k": k_section(a.fast), "pick": pick_section(a.fast), "fast": a.fast}
    if a.dem_run is not None:
        res["impacts"] = impacts_section(a.dem_run, 4 if a.fast else 8)
    if a.dem_dt_run is not None:
        res["dt"] = dt_section(a.dem_dt_run)
    if a.dem_size_run is not None:
        res["size"] = size_section(a.dem_size_run, n_imp=a.n_impacts)
    if a.dem_stiffness_run is not None:
        res["stiffness"] = stiffness_section(a.dem_stiffness_run, n_imp=a.n_impacts)
    if a.dem_bed_runs:
        res["beds"] = beds_section(a.dem_bed_runs)
    cc = ROOT / "reports" / "benchmarks" / "cross_code.json"
    if cc.exists():  # benchmarks/cross_code.py's latest figures
        res["cross_code"] = json.loads(cc.read_text())
    if a.dem_pour_beds:
        res["pour"] = pour_section(a.dem_pour_beds, ["pour dt = t_c/33 (before)",
                                                     "pour dt = t_c/10 (the presets now)"])
    kept = [k for k in ("impacts", "dt", "size", "stiffness", "beds", "pour") if k not in res
            and old.get(k)]
    for k in kept:  # long DEM sections from the previous run of this script
        res[k] = old[k]
    res["kept_from_previous_run"] = kept
    res["reading"] = _reading(res)
    figs = _plots(res, a.out)
    (a.out / "accuracy_cost.json").write_text(json.dumps(res, indent=2, default=float) + "\n")
    img = {k: base64.b64encode(v.read_bytes()).decode() for k, v in figs.items()}
    imp_html = ""
    if "dt" in img:
        imp_html += (f"<h2>DEM: time step</h2><img src='data:image/png;base64,{img['dt']}'>"
                     f"<p>{res['reading']['dt']}</p><p>Run folder {res['dt']['run_dir']}: the "
                     "impacts at the fit speed rerun from its bed at each dt, same impact points.</p>")
    for key, col, title in (("size", "radius_d", "DEM: bed size"),
                            ("stiffness", "overlap", "DEM: stiffness")):
        if key in img:
            sec = res[key]
            imp_html += (f"<h2>{title}</h2><img src='data:image/png;base64,{img[key]}'>"
                         f"<p>{res['reading'][key]}</p>{_setting_table(sec, col)}"
                         f"<p>Run folders under {sec['paper_run']}; each setting's impacts at the "
                         "fit speed at the same seeded impact points; differences relative to "
                         "the reference value, error bars from both fits' 1-sigma errors.</p>")
    if res.get("beds") and res["reading"].get("beds"):
        rows = res["beds"]["rows"]
        body = "".join(f"<tr><td>{r['run_dir']}</td><td>{r['n_impacts']}</td>" + "".join(
            f"<td>{r[q]:.3g} &plusmn; {r[f'{q}_err']:.2g}</td>" for q in QUANTITIES)
            + f"<td>{r['reproduce_wall_s']:.0f}</td></tr>" for r in rows)
        imp_html += ("<h2>DEM: bed realisation</h2><p>" + res["reading"]["beds"] + "</p>"
                     "<table border=1 cellpadding=3><tr><th>run</th><th>impacts</th>"
                     + "".join(f"<th>{q}</th>" for q in QUANTITIES)
                     + f"<th>reproduce wall [s]</th></tr>{body}</table>")
    if res.get("pour"):
        po = res["pour"]
        rows = po["rows"]
        body = "".join(f"<tr><td>{r['label']}</td><td>{r['pour_steps']}</td>"
                       f"<td>{r['pour_wall_s']:.0f}</td><td>{r['bed_wall_s']:.0f}</td>"
                       f"<td>{r['surface_d']:.2f}</td><td>{r['bulk_phi']:.4f}</td></tr>"
                       for r in rows)
        imp_html += ("<h2>DEM: bed preparation</h2>"
                     + (f"<img src='data:image/png;base64,{img['pour']}'>" if "pour" in img else "")
                     + "<p>" + res["reading"].get("pour", "") + "</p>"
                     "<table border=1 cellpadding=3><tr><th>pour</th><th>steps</th><th>pour [s]"
                     "</th><th>pour + relaxation + free run [s]</th><th>surface [d]</th>"
                     f"<th>bulk packing fraction</th></tr>{body}</table>")
    if "cross" in img:
        cc = res["cross_code"]
        rows_cc = "".join(
            f"<tr><td>{r['z_tilde']:g}</td><td>{r['alpha_ours']:.4g}</td><td>{r['alpha_lammps']:.4g}"
            f"</td><td>{r['alpha_sd_impacts']:.3g}</td><td>{r['alpha_diff_over_sd']:+.2f}</td>"
            f"<td>{r['beta_ours']:.4g}</td><td>{r['beta_lammps']:.4g}</td>"
            f"<td>{r['beta_sd_impacts']:.3g}</td><td>{r['beta_diff_over_sd']:+.2f}</td>"
            f"<td>{r['same_impact_alpha_ratio_mean']:.3f}</td></tr>" for r in cc["depths"])
        fits_cc = "".join(
            f"<tr><td>{p}</td><td>{cc['fits']['ours'][p]['value']:.4g} &plusmn; "
            f"{cc['fits']['ours'][p]['stderr']:.2g}</td><td>{cc['fits']['lammps'][p]['value']:.4g}"
            f" &plusmn; {cc['fits']['lammps'][p]['stderr']:.2g}</td>"
            f"<td>{v['diff_over_err']:+.2f}</td></tr>" for p, v in cc["fit_comparison"].items())
        imp_html += (f"<h2>DEM: the same bed in LAMMPS</h2><img src='data:image/png;base64,"
                     f"{img['cross']}'><p>{res['reading'].get('cross_code', '')}</p>"
                     "<table border=1 cellpadding=3><tr><th>z~</th><th>alpha~ ours</th>"
                     "<th>LAMMPS</th><th>sd impacts</th><th>diff / sd</th><th>beta ours</th>"
                     "<th>LAMMPS</th><th>sd impacts</th><th>diff / sd</th>"
                     f"<th>same impact: ours / LAMMPS</th></tr>{rows_cc}</table>"
                     "<table border=1 cellpadding=3><tr><th>fit</th><th>ours</th><th>LAMMPS</th>"
                     f"<th>diff / combined error</th></tr>{fits_cc}</table>")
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
<p>Sections kept from the previous run of this script: {", ".join(kept) or "none"}.</p>
</body></html>"""
    (a.out / "index.html").write_text(html)
    for k, v in res["reading"].items():
        print(f"{k}: {v}")
    print(f"written: {a.out / 'index.html'}")


if __name__ == "__main__":
    main()
