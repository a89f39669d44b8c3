"""Figures and a report page for a reproduced DEM ensemble: the paper's Figures 3a-c and 2b."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .fit import beta_profile, ensemble_profiles, fit_gaussian, load_impacts  # noqa: E402

__all__ = ["write_dem_report", "PAPER_VALUES"]

#: The paper's fit (Sec. 4.2).
PAPER_VALUES = {"alpha0": (420.0, 230.0), "gamma1": (2.73, 0.20), "beta0": (0.33, 0.05),
                "gamma2": (1.36, 0.05)}


def _save(fig, path: Path) -> Path:
    fig.savefig(path.with_suffix(".png"), dpi=130, bbox_inches="tight")
    fig.savefig(path.with_suffix(".svg"), bbox_inches="tight")
    plt.close(fig)
    return path.with_suffix(".png")


def _t68(dof: int) -> float:
    """Half-width of the central 68.27 % interval of Student's t with ``dof`` degrees, in sd."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + 0.6826894921370859 / 2, dof))


def write_dem_report(run_dir, report_dir, summary: dict) -> Path:
    """Write figures, attenuation.json (copy) and index.html into ``report_dir``."""
    from labkit.attenuation import AttenuationLaw
    from labkit.model import k_from_attenuation

    run_dir, out = Path(run_dir), Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    law = AttenuationLaw.read_json(run_dir / "attenuation.json")
    (out / "attenuation.json").write_text((run_dir / "attenuation.json").read_text())
    bed_dirs = sorted(p for p in run_dir.glob("bed_*") if p.is_dir()) or [run_dir]
    impacts = [i for d in bed_dirs for i in load_impacts(d)]
    z = np.load(bed_dirs[0] / "bed.npz")
    doc = json.loads(str(z["scene_toml"]))
    d = doc["particles"]["diameter_m"]
    prof = ensemble_profiles(impacts, d, d)
    zr = law.meta.get("fit_ranges", {}).get("z_tilde", [10, 20])
    rmax = law.meta.get("fit_ranges", {}).get("r_tilde_max", 17)
    vfit = law.meta.get("fit_speed_mps", 40.0)
    figs = {}
    # Fig. 3a: alpha~ on the axis against z~
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for v, p in prof.items():
        ax.errorbar(p.z_tilde, p.mean[0], yerr=p.sem[0], fmt="D" if v == vfit else "s",
                    mfc="none", capsize=2, label=f"V = {v:g} m/s ({p.n_impacts} impacts)")
    zz = np.linspace(zr[0], zr[1], 50)
    ax.plot(zz, law.alpha0 * zz ** (-law.gamma1), "k-",
            label=rf"fit: $\alpha_0$ = {law.alpha0:.3g}, $\gamma_1$ = {law.gamma1:.3g}")
    ax.plot(zz, 420 * zz ** (-2.73), "k:", label="paper: 420, 2.73")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"depth $\tilde z = z/d$ [-]")
    ax.set_ylabel(r"$\tilde\alpha_{peak}(\tilde r = 0)$ [-]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    figs["fig3a"] = _save(fig, out / "fig3a_axis")
    # Fig. 3b: radial profiles at three depths
    p = prof[vfit]
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    inside = p.z_tilde[(p.z_tilde > zr[0]) & (p.z_tilde < zr[1])]
    targets = (12, 15, 18) if zr[0] < 12 and zr[1] > 18 and p.z_tilde.max() >= 17 else \
        tuple(inside[np.linspace(0, len(inside) - 1, min(3, len(inside))).astype(int)])
    for target, col in zip(targets, ("r", "g", "b"), strict=False):
        k = int(np.argmin(np.abs(p.z_tilde - target)))
        ax.errorbar(p.r_tilde, p.mean[:, k], yerr=p.sem[:, k], fmt="o", color=col, mfc="none",
                    capsize=2, label=rf"$\tilde z$ = {p.z_tilde[k]:g}")
        try:
            A, b, _, _ = fit_gaussian(p.r_tilde, p.mean[:, k], p.sem[:, k], rmax)
            rr = np.linspace(0, min(rmax, p.r_tilde.max()), 100)
            ax.plot(rr, A * np.exp(-b * rr**2), "-", color=col)
        except ValueError:
            pass
    ax.set_xlabel(r"$\tilde r = r/d$ [-]")
    ax.set_ylabel(r"$\tilde\alpha_{peak}$ [-]")
    ax.set_title(f"V = {vfit:g} m/s; lines: Gaussian fits (r~ <= {rmax:g})", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["fig3b"] = _save(fig, out / "fig3b_radial")
    # Fig. 3c: beta against z~
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for v, q in prof.items():
        zs, bs, es, _ = beta_profile(q, rmax)
        ax.errorbar(zs, bs, yerr=es, fmt="D" if v == vfit else "s", mfc="none", capsize=2,
                    label=f"V = {v:g} m/s")
    ax.plot(zz, law.beta0 * zz ** (-law.gamma2), "k-",
            label=rf"fit: $\beta_0$ = {law.beta0:.3g}, $\gamma_2$ = {law.gamma2:.3g}")
    ax.plot(zz, 0.33 * zz ** (-1.36), "k:", label="paper: 0.33, 1.36")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\tilde z$ [-]")
    ax.set_ylabel(r"$\beta$ [-]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    figs["fig3c"] = _save(fig, out / "fig3c_beta")
    # Fig. 2b: alpha~(t~) on the axis
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    if p.axis_mean.size:
        ks = [k for k, zt in enumerate(p.z_tilde) if zr[0] < zt < zr[1]] or list(range(len(p.z_tilde)))
        for k in ks:
            ax.plot(p.axis_t_tilde, p.axis_mean[:, k], lw=0.8, label=rf"$\tilde z$ = {p.z_tilde[k]:g}")
    ax.set_xlabel(r"$\tilde t = t / T$, $T = \sqrt{D/g}$ [-]")
    ax.set_ylabel(r"$\tilde\alpha$ on the axis (mean of impacts) [-]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    figs["fig2b"] = _save(fig, out / "fig2b_axis_time")
    # k for the lab geometry
    klin = k_from_attenuation(law, method="linear")
    kmc = k_from_attenuation(law, method="montecarlo", n_draws=100_000, seed=0)
    err = law.stderr
    rows = "".join(
        f"<tr><td>{n}</td><td>{getattr(law, n):.4g} &plusmn; {err[n]:.2g}</td>"
        f"<td>{PAPER_VALUES[n][0]:g} &plusmn; {PAPER_VALUES[n][1]:g}</td></tr>"
        for n in ("alpha0", "gamma1", "beta0", "gamma2"))
    imgs = "".join(
        f"<figure><img src='data:image/png;base64,{base64.b64encode(f.read_bytes()).decode()}'>"
        f"<figcaption>{html.escape(c)}</figcaption></figure>" for f, c in (
            (figs["fig3a"], "Fig. 3a: peak acceleration on the axis against depth, both "
                            "speeds. Its absolute level, alpha0, need not match the paper's: "
                            "a contact's peak acceleration goes as V sqrt(k_n / m*) for a "
                            "linear spring k_n (the overlap's scale V sqrt(m* / k_n) times "
                            "k_n / m*), so the level moves with the square root of the "
                            "stiffness chosen (here the preset's stiffness_Npm). "
                            "k does not depend on it: alpha0 and gamma1 cancel in "
                            "k = <alpha(r, Z)> / alpha(0, Z), which only beta0 and gamma2 set."),
            (figs["fig3b"], "Fig. 3b: radial profiles with Gaussian fits"),
            (figs["fig3c"], "Fig. 3c: the Gaussian coefficient beta against depth"),
            (figs["fig2b"], "Fig. 2b: acceleration on the axis against time")))
    warn = "".join(f"<li>{html.escape(w)}</li>" for w in law.meta.get("warnings", []))
    checks = law.meta.get("validity", [])
    failed = [c for c in checks if not c.get("ok", True)]
    check_rows = "".join(
        f"<tr><td>{html.escape(str(c.get('bed', '')))}</td><td>{html.escape(c['check'])}</td>"
        f"<td>{'passed' if c['ok'] else '<b>FAILED</b>'}</td><td>{html.escape(c['message'])}</td>"
        "</tr>" for c in checks)
    smoke = law.meta.get("smoke_test", "")
    banner = ""
    if smoke:
        banner += f"<p class='warn'><b>This preset is {html.escape(smoke)}.</b></p>"
    if failed:
        banner += ("<p class='warn'><b>The fit fails {} of its validity checks</b>: ".format(
            len(failed)) + "; ".join(html.escape(c["message"]) for c in failed) + ".</p>")
    validity = (f"<h2>Validity checks</h2><table><tr><th>bed</th><th>check</th><th>result</th>"
                f"<th>what it says</th></tr>{check_rows}</table>") if checks else ""
    beds_html = ""
    per_bed = law.meta.get("per_bed", [])
    if per_bed:
        kb = []
        for b in per_bed:
            from labkit.attenuation import AttenuationLaw as _L

            lb = _L.from_errors(b["beta0"]["value"], b["beta0"]["stderr"], b["gamma2"]["value"],
                                b["gamma2"]["stderr"])
            kb.append(k_from_attenuation(lb).k)
        rows_b = "".join(
            f"<tr><td>{html.escape(b['bed'])}</td>" + "".join(
                f"<td>{b[n]['value']:.4g} &plusmn; {b[n]['stderr']:.2g}</td>" for n in
                ("alpha0", "gamma1", "beta0", "gamma2")) + f"<td>{kk:.4f}</td></tr>"
            for b, kk in zip(per_bed, kb, strict=True))
        sd = law.meta.get("between_bed_sd", {})
        comp = klin.components
        beds_html = (
            f"<h2>{len(per_bed)} beds</h2><table><tr><th>bed</th><th>alpha0</th><th>gamma1</th>"
            f"<th>beta0</th><th>gamma2</th><th>k (lab)</th></tr>{rows_b}"
            f"<tr><td><b>combined</b></td>" + "".join(
                f"<td><b>{getattr(law, n):.4g} &plusmn; {law.stderr[n]:.2g}</b></td>" for n in
                ("alpha0", "gamma1", "beta0", "gamma2")) + f"<td><b>{klin.k:.4f}</b></td></tr>"
            "</table>"
            f"<p>Scatter between beds (sample sd): " + ", ".join(
                f"{k} {v:.3g}" for k, v in sd.items()) + f"; k scatters by {np.std(kb, ddof=1):.4f}"
            f". The combined law is the mean of the per-bed fits; its covariance is the fits' "
            "own errors plus the scatter between beds beyond them (dem.bed.fit.combine_beds). Of k's "
            f"variance, {comp.get('fit', float('nan')):.0%} comes from the fits' errors and "
            f"{comp.get('beds', float('nan')):.0%} from the scatter between beds. With "
            f"{len(per_bed)} beds that scatter is known with {len(per_bed) - 1} degrees of "
            "freedom: a 68 % interval from it is a t interval, about "
            f"{_t68(len(per_bed) - 1):.2f} standard errors wide on each side.</p>")
    sens = summary.get("surface_sensitivity", {})
    sens_rows = "".join(
        f"<tr><td>surface {k} d</td>" + "".join(
            f"<td>{v[n]['value']:.4g} &plusmn; {v[n]['stderr']:.2g}</td>" for n in
            ("alpha0", "gamma1", "beta0", "gamma2")) + "</tr>"
        for k, v in sens.items() if "error" not in v)
    sens_html = ("<p>Sensitivity to the surface definition (the same impacts, every depth "
                 "moved by the offset):</p><table><tr><th></th><th>alpha0</th><th>gamma1</th>"
                 f"<th>beta0</th><th>gamma2</th></tr>{sens_rows}</table>") if sens_rows else ""
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>DEM reproduction:
{html.escape(summary.get('preset', ''))}</title><style>body{{font-family:sans-serif;max-width:1100px;
margin:2em auto}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:3px 8px}}
figure{{display:inline-block;width:48%;margin:0.5%}} img{{width:100%}}
.warn{{background:#fff6e0;border-left:4px solid #e0a000;padding:.4em .8em}}</style></head><body>
<h1>DEM reproduction of the attenuation law: preset {html.escape(summary.get('preset', ''))}</h1>
{banner}
<p>{summary.get('bed', {}).get('n', '?')} bed particles; impacts done {summary['ensemble']['done']},
reused {summary['ensemble']['skipped']}, failed {len(summary['ensemble']['failed'])}; ensemble wall time
{summary['ensemble']['wall_s']:.0f} s, total {summary.get('wall_s', float('nan')):.0f} s.</p>
<table><tr><th>parameter</th><th>ours (fit at V = {vfit:g} m/s, {zr[0]:g} &lt; z~ &lt; {zr[1]:g})</th>
<th>paper</th></tr>{rows}</table>
<p>k for the lab geometry (Z = 28 mm, d_g = 0.4 mm, 98 mm x 148 mm): linear {klin.k:.4f} &plusmn;
{klin.k_err:.4f}; Monte Carlo median {kmc.k:.4f} [{kmc.k_low:.4f}, {kmc.k_high:.4f}]; paper 0.034
&plusmn; 0.013.</p>
<p>Surface (z = 0): {html.escape(law.meta.get('surface', ''))}. Observable:
{html.escape(law.meta.get('observable', ''))}; alpha~ = alpha_peak / (V/T), T = sqrt(D/g).</p>
{beds_html}
{validity}
{sens_html}
{f"<p>Fit warnings:</p><ul>{warn}</ul>" if warn else ""}
{imgs}
</body></html>"""
    (out / "index.html").write_text(page)
    (out / "k.json").write_text(json.dumps({"linear": klin.to_dict(), "montecarlo": kmc.to_dict()},
                                           indent=2, default=float))
    return out / "index.html"
