"""The DEM side of a simulated campaign's report: theta_m(W) from the tilt tests against the
paper's, the layers' motion on the way up, side views at the slip, the shots' peak accelerations
against the distance to each layer's slip angle, the controls and the rate check.

k from the shots and the phase diagrams are labkit's (``labkit report CAMPAIGN``), which reads the
campaign like a lab's; this page reads labkit's ``k.json`` when given that report's folder (a
file, not an import) and puts its k beside the shots.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.constants import g as STANDARD_GRAVITY_MPS2  # noqa: E402

from .files import atomic_write_text  # noqa: E402
from .state import FIXED  # noqa: E402
from .threads import cpu_model  # noqa: E402

__all__ = ["write_campaign_report", "PAPER_THETA_M"]

#: The paper's tilt tests: the dry pile's surface flow, and the plateau mean of theta_m for
#: 0.0069 <= W <= 0.020 [deg] (Sec. 3).
PAPER_THETA_M = {"dry_deg": 25.0, "plateau_deg": 68.4, "plateau_W": (0.0069, 0.020)}
G = STANDARD_GRAVITY_MPS2


def _save(fig, path: Path) -> Path:
    fig.savefig(path.with_suffix(".png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path.with_suffix(".png")


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (f"<figure><img src='data:image/png;base64,{data}'><figcaption>"
            f"{html.escape(caption)}</figcaption></figure>")


def _table(rows: list[dict]) -> str:
    if not rows:
        return "<p>(none)</p>"
    cols = list(dict.fromkeys(c for r in rows for c in r))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)

    def cell(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.4g}"
        return html.escape("" if v is None else str(v))

    body = "".join("<tr>" + "".join(f"<td>{cell(r.get(c))}</td>" for c in cols) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _tilts(campaign: Path):
    out = []
    for p in sorted((campaign / "dem" / "layers").glob("*/tilt.json")):
        meta = json.loads(p.read_text())
        with np.load(p.with_suffix(".npz")) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
        out.append((meta, arrays))
    return out


def _shots(campaign: Path):
    return [json.loads(p.read_text()) for p in sorted((campaign / "dem" / "shots").glob("*.json"))]


def _colours(Ws):
    cmap = plt.get_cmap("viridis")
    ws = sorted(set(Ws))
    return {w: cmap(i / max(1, len(ws) - 1)) for i, w in enumerate(ws)}


def _fig_theta(summary, tilts, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    col = _colours([m["W"] for m, _ in tilts])
    for m, _ in tilts:
        if m["slipped"]:
            ax.plot(100 * m["W"], m["theta_slip_deg"], "o", color=col[m["W"]], ms=6)
    for r in summary.get("rate_check", []):
        if r["theta_slip_deg"] is not None:
            ax.plot(100 * r["W"], r["theta_slip_deg"], "o", mfc="none", mec="k", ms=9)
    ax.plot([], [], "o", color="grey", label="DEM tilt test, one layer each (10 deg/s)")
    ax.plot([], [], "o", mfc="none", mec="k", label="same layer at the rate check's rate")
    lo, hi = PAPER_THETA_M["plateau_W"]
    ax.hlines(PAPER_THETA_M["plateau_deg"], 100 * lo, 100 * hi, colors="C3",
              label="paper: plateau mean 68.4 deg")
    ax.plot(0, PAPER_THETA_M["dry_deg"], "s", color="C3", label="paper: dry, ~25 deg")
    ax.set(xlabel="water content W [%]", ylabel=r"$\theta_m$ [deg]", ylim=(0, 90))
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, out / "theta_m_W")


def _fig_tilt(tilts, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    col = _colours([m["W"] for m, _ in tilts])
    for m, a in tilts:
        d = m["spec"]["grain_d_m"]
        ax.plot(a["trace_theta_deg"], a["trace_mean_m"] / d, color=col[m["W"]], lw=1,
                label=f"W = {m['W']:g}, seed {m['seed']}")
    slip = tilts[0][0].get("slip_displacement_d", 0.5) if tilts else 0.5
    ax.axhline(slip, color="k", ls=":", lw=0.8, label="slip threshold")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set(xlabel=r"$\theta$ [deg]", ylabel="mean downslope displacement [d]", ylim=(0, 1))
    ax.legend(fontsize=6, ncol=2)
    return _save(fig, out / "tilt_displacement")


def _fig_side(tilts, out: Path) -> Path | None:
    first = {}
    for m, a in tilts:
        if m["slipped"] and m["W"] not in first:
            first[m["W"]] = (m, a)
    if not first:
        return None
    n = len(first)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.9 * n), squeeze=False)
    for ax, (W, (m, a)) in zip(axes[:, 0], sorted(first.items()), strict=True):
        d = m["spec"]["grain_d_m"]
        mv = a["kind"] != FIXED  # the glued beads in grey
        disp = (a["x_end"][:, 0] - a["x_start"][:, 0]) / d
        ax.scatter(a["x_end"][~mv, 0] / d, a["x_end"][~mv, 2] / d, s=2, c="0.75")
        sc = ax.scatter(a["x_end"][mv, 0] / d, a["x_end"][mv, 2] / d, s=4, c=disp[mv],
                        cmap="magma", vmin=0, vmax=max(1.0, float(np.quantile(disp[mv], 0.98))))
        ax.set_aspect("equal")
        ax.set_title(f"W = {W:g}: at the slip, {m['theta_slip_deg']:.1f} deg ({m['mode']})",
                     fontsize=8)
        ax.set_ylabel("z [d]")
        fig.colorbar(sc, ax=ax, label="downslope [d]", fraction=0.02)
    axes[-1, 0].set_xlabel("x (downslope) [d]")
    return _save(fig, out / "side_views")


def _fig_shots(shots, layer_slip, k_shots, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    col = _colours([s["W"] for s in shots])
    for s in shots:
        slip = layer_slip.get((s["W"], s["seed"]))
        if slip is None:
            continue
        mk = "x" if s["outcome"] == "collapse" else "o"
        ax.plot(slip - s["theta_deg"], s["alpha_peak_dem_mps2"], mk, color=col[s["W"]],
                mfc="none" if mk == "o" else None, ms=6)
    slips = [v for v in layer_slip.values() if v is not None and v > 45]
    tm = float(np.mean(slips)) if slips else 70.0
    dth = np.linspace(0.2, 20, 200)
    for k, ls in ((1.0, "--"), (k_shots, "-")):
        if k:
            ax.plot(dth, G / k * np.sin(np.radians(dth)) / np.sin(np.radians(tm)), "k", ls=ls,
                    lw=1, label=f"block model, k = {k:.3g} (theta_m = {tm:.1f} deg)")
    for w, c in col.items():
        ax.plot([], [], "s", color=c, label=f"W = {w:g}")
    ax.plot([], [], "o", mfc="none", mec="k", label="crater")
    ax.plot([], [], "kx", label="collapse")
    ax.set(xlabel=r"layer's slip angle $-$ $\theta$ [deg]",
           ylabel=r"$\alpha_{peak}$ at the base (DEM) [m/s$^2$]", yscale="log")
    ax.legend(fontsize=6)
    return _save(fig, out / "shots_margin")


def _fig_records(campaign: Path, shots, out: Path) -> Path | None:
    picks = {}
    for s in sorted(shots, key=lambda s: -s["speed_mps"]):
        picks.setdefault(s["outcome"], s)
    if not picks:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for s in picks.values():
        with np.load(Path(s["dem_path"]) if Path(s["dem_path"]).exists()
                     else campaign / "dem" / "shots" / Path(s["dem_path"]).name) as z:
            ax.plot(1e3 * z["t_s"], z["accel_mps2"] - s.get("baseline_dem_mps2", 0.0), lw=0.8,
                    label=f"{s['run_id']}: {s['outcome']}, V = {s['speed_mps']:.2f} m/s, "
                          f"theta = {s['theta_deg']:g} deg")
    ax.set(xlabel="time from contact (DEM clock) [ms]",
           ylabel="base acceleration above baseline [m/s$^2$]", xlim=(-5, 60))
    ax.legend(fontsize=6)
    return _save(fig, out / "records")


def k_scan(impacts, slip_of, g: float = G, k_grid=None) -> dict:
    """The block model's k by counting: for each k on a grid, the shots whose outcome the
    boundary alpha_peak = (g/k) sin(theta_m - theta) / sin(theta_m) (paper, block model)
    misclassifies, with theta_m = ``slip_of(shot)``; the k range with the fewest. A cross-check
    of labkit's likelihood fit that needs no scatter model (and can use each layer's own slip
    angle, which a lab does not know)."""
    k = np.logspace(-3, 0, 601) if k_grid is None else np.asarray(k_grid)
    rows = [(s["alpha_peak_dem_mps2"], s["theta_deg"], slip_of(s), s["outcome"] == "collapse")
            for s in impacts if slip_of(s) is not None]
    if not rows:
        return {"n": 0}
    a, th, tm, col = (np.array(v, dtype=float) for v in zip(*rows, strict=True))
    margin = g * np.sin(np.radians(tm - th)) / np.sin(np.radians(tm))  # = k alpha at the edge
    pred = (k[:, None] * a[None, :] > margin[None, :])
    wrong = (pred != col.astype(bool)[None, :]).sum(axis=1)
    best = wrong == wrong.min()
    return {"n": len(rows), "n_collapse": int(col.sum()), "misclassified": int(wrong.min()),
            "k_low": float(k[best].min()), "k_high": float(k[best].max()),
            "k_mid": float(np.sqrt(k[best].min() * k[best].max()))}


def _realisations(impacts) -> list[tuple[int, list[dict]]]:
    """(seed, its shots) for each realisation (layer seed) of ``impacts``; empty with one."""
    seeds = sorted({s["seed"] for s in impacts})
    if len(seeds) < 2:
        return []
    return [(seed, [s for s in impacts if s["seed"] == seed]) for seed in seeds]


def realisation_scans(impacts, layer_slip: dict, g: float = G) -> list[dict]:
    """:func:`k_scan` of each realisation (layer seed) alone, with its layers' own slip angles
    (``layer_slip[(W, seed)]`` [deg]): the spread of k between realisations of one campaign,
    which a fit that holds each W's theta_m as exact does not see. Empty with one seed."""
    return [dict(theta_m=f"realisation (seed) {seed} alone: its layers' own slip angles",
                 **k_scan(sel, lambda s: layer_slip.get((s["W"], s["seed"])), g))
            for seed, sel in _realisations(impacts)]


def own_angle_fits(impacts, layer_slip: dict, g: float = G) -> list[dict]:
    """labkit's likelihood fit of k (labkit.model.fit_k_from_shots: probit threshold with a
    scatter s, its interval integrated over s) with each shot's theta_m its own layer's slip
    angle (``layer_slip[(W, seed)]`` [deg], taken as exact), on the DEM's alpha_peak [m/s2]:
    all the shots, then each realisation (layer seed) alone where there are several. The
    shots of a layer that never slipped have no angle: left out, and counted in
    ``no angle``. Rows: shots, n, collapse, status, k, k_low, k_high (68 %), k95 (95 %),
    s [m/s2], no angle, message."""
    from labkit.model import fit_k_from_shots

    groups = [("all", impacts)] + [(f"realisation (seed) {seed} alone", sel)
                                   for seed, sel in _realisations(impacts)]
    rows = []
    for label, sel in groups:
        have = [s for s in sel if layer_slip.get((s["W"], s["seed"])) is not None]
        fit = fit_k_from_shots([s["alpha_peak_dem_mps2"] for s in have],
                               [s["theta_deg"] for s in have],
                               [s["outcome"] == "collapse" for s in have],
                               [layer_slip[(s["W"], s["seed"])] for s in have], g)
        rows.append({"shots": label, "n": fit.n, "collapse": fit.n_collapse,
                     "status": fit.status, "k": fit.k, "k_low": fit.k_low,
                     "k_high": fit.k_high, "k95": f"{fit.k95[0]:.3g}-{fit.k95[1]:.3g}",
                     "s [m/s2]": fit.s_mps2, "no angle": len(sel) - len(have),
                     "message": fit.message})
    return rows


def write_campaign_report(campaign_dir, report_dir, labkit_report=None) -> Path:
    """Figures and ``index.html`` for a campaign folder written by :func:`dem.campaign
    .run_campaign`; ``labkit_report``: the folder of ``labkit report`` on it (for its k)."""
    campaign = Path(campaign_dir)
    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = json.loads((campaign / "dem" / "summary.json").read_text())
    tilts = _tilts(campaign)
    shots = _shots(campaign)
    impacts = [s for s in shots if s["speed_mps"] > 0]
    layer_slip = {(m["W"], m["seed"]): (m["theta_slip_deg"] if m["slipped"] else None)
                  for m, _ in tilts}
    k_text, k_shots = ("<p>k from the shots: run <code>labkit report</code> on the campaign "
                       "folder (not given to this report).</p>", None)
    if labkit_report is not None and (Path(labkit_report) / "k.json").exists():
        kj = json.loads((Path(labkit_report) / "k.json").read_text())
        ks = kj.get("k_shots") or {}
        ka = (kj.get("k_attenuation") or {}).get("linear") or {}
        k_shots = ks.get("k") or ks.get("k_median")
        def bound(v, none):
            return none if v is None else f"{v:.3g}"

        # one outcome class only: labkit gives a one-sided interval (k_high or k_low None)
        k_said = (f"{'k = ' if ks.get('k') else 'median k = '}{k_shots:.3g} (68 %: "
                  f"{bound(ks.get('k_low'), 'no lower bound')} to "
                  f"{bound(ks.get('k_high'), 'no upper bound')}), from {ks.get('n')} shots; "
                  f"{ks.get('message', '')}" if k_shots else str(ks.get("message", ks)))
        rel = Path(labkit_report).resolve()
        try:
            rel = rel.relative_to(out.resolve())
        except ValueError:
            pass
        k_text = (f"<p>labkit's reading of this campaign (<a href='{rel}/index.html'>its "
                  f"report</a>): k from the shots: {html.escape(k_said)}. k "
                  f"from the paper's attenuation law for this layer (Z/d = "
                  f"{ka.get('z_tilde', float('nan')):.3g}, base {html.escape(str(ka.get('base')))})"
                  f": {ka.get('k', float('nan')):.3g} &plusmn; {ka.get('k_err', float('nan')):.2g}"
                  "</p>")
    wet_imp = [s for s in impacts if s["W"] > 0]
    mean_slip = {r["W"]: r["theta_m_mean_deg"] for r in summary["theta_m"]}
    scans = [dict(theta_m="each layer's own slip angle (DEM only)",
                  **k_scan(wet_imp, lambda s: layer_slip.get((s["W"], s["seed"])))),
             dict(theta_m="the mean slip angle of the shot's W (what a lab has)",
                  **k_scan(wet_imp, lambda s: mean_slip.get(s["W"])))]
    scans += realisation_scans(wet_imp, layer_slip)
    own_fits = own_angle_fits(wet_imp, layer_slip) if wet_imp else []
    if k_shots is None and scans[0].get("n"):
        k_shots = scans[0]["k_mid"]
    figs = [(_fig_theta(summary, tilts, out),
             "theta_m(W): each layer's slip angle in its tilt test (filled), the rate check "
             "(open), the paper's dry angle and plateau."),
            (_fig_tilt(tilts, out),
             "Each layer's mean downslope displacement on the way up (symlog), to the slip.")]
    f = _fig_side(tilts, out)
    if f:
        figs.append((f, "Side views at the slip (first layer of each W), in the layer's frame (x "
                         "along the slope; gravity turns in the simulation), grains coloured by "
                         "their downslope displacement since the tilt's start; glued beads grey."))
    figs.append((_fig_shots(impacts, layer_slip, k_shots, out),
                 "Each impact's peak base acceleration (DEM, above its baseline) against its "
                 "layer's slip angle minus its angle; the block model's boundary for k = 1 and "
                 "for labkit's k from these shots (else the counting k with each layer's own "
                 "slip angle), drawn at the wet layers' mean slip angle."))
    f = _fig_records(campaign, impacts, out)
    if f:
        figs.append((f, "Base records of the fastest crater and the fastest collapse."))
    per_w = []
    for W in sorted({s["W"] for s in impacts}):
        sw = [s for s in impacts if s["W"] == W]
        a = [s["alpha_peak_dem_mps2"] for s in sw]
        per_w.append({"W": W, "impacts": len(sw),
                      "collapse": sum(s["outcome"] == "collapse" for s in sw),
                      "crater": sum(s["outcome"] == "crater" for s in sw),
                      "alpha_peak min [m/s2]": min(a), "alpha_peak max [m/s2]": max(a),
                      "mean wall s per shot": float(np.mean([s.get("wall_s", np.nan)
                                                             for s in sw]))})
    paper = []
    for r in summary["theta_m"]:
        ref = (PAPER_THETA_M["dry_deg"] if r["W"] == 0 else PAPER_THETA_M["plateau_deg"]
               if PAPER_THETA_M["plateau_W"][0] <= r["W"] <= PAPER_THETA_M["plateau_W"][1]
               else None)
        paper.append({"W": r["W"], "layers": r["n"], "theta_m mean [deg]": r["theta_m_mean_deg"],
                      "sd [deg]": r["theta_m_sd_deg"], "mode": ", ".join(r["modes"]),
                      "never slipped": ", ".join(map(str, r["never_slipped_seeds"])),
                      "paper [deg]": ref if ref is not None else "rising (no single value)"})
    smoke = ("<p class='warn'>Smoke-test preset: one small layer and a few shots check the "
             "pipeline; too few for theta_m(W) or k.</p>" if summary.get("smoke_test") else "")
    failed = "".join(f"<li>{html.escape(f['task'])}: {html.escape(f['error'])}</li>"
                     for f in summary["failed"])
    failed = f"<p class='warn'>Failed tasks (left out):</p><ul>{failed}</ul>" if failed else ""
    spont = [c for c in summary["controls"] if c["outcome"] == "collapse"]
    spont_html = "".join(f"<p class='warn'>Control {html.escape(c['run_id'])} (no projectile) "
                         f"collapsed at {c['theta_deg']:g} deg.</p>" for c in spont)
    realisations = ("; the rows of one realisation each show how far k moves between layers "
                    "of the same campaign: labkit's interval holds each W's mean theta_m as "
                    "exact, so it is the spread of one realisation, not of the DEM's k"
                    if len(scans) > 2 else "")
    ho = summary["shots"].get("holds")
    holds_html = ""
    if ho:
        holds_html = (f"<p>Baselines: each shot held its layer {ho['creep_s']:g} s at the angle, "
                      f"then recorded its baseline again after a longer hold while any sample "
                      f"lay more than {ho['quiet_sigma']:g} robust sd from its median: "
                      f"{len(ho['held_longer'])} of {ho['recorded']} held longer (longest "
                      f"{ho['longest_hold_s']:.2g} s).</p>")
        if ho["not_quiet"]:
            holds_html += (f"<p class='warn'>Baseline still not quiet after the longest hold: "
                           f"{html.escape(', '.join(ho['not_quiet']))} (labkit may reject "
                           "them).</p>")
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>Simulated campaign:
{html.escape(summary['preset'])}</title><style>body{{font-family:sans-serif;max-width:1100px;
margin:2em auto}} table{{border-collapse:collapse;margin:.5em 0}} td,th{{border:1px solid #ccc;
padding:3px 8px}} figure{{display:inline-block;width:48%;margin:0.5%;vertical-align:top}}
img{{width:100%}} .warn{{background:#fff6e0;border-left:4px solid #e0a000;padding:.4em .8em}}
</style></head><body>
<h1>Simulated campaign on wet, inclined layers: preset {html.escape(summary['preset'])}</h1>
{smoke}{failed}{spont_html}
<p>{len(tilts)} layers (tilt tests), {len(impacts)} impacts, {len(summary['controls'])} controls;
{summary['wall_s']:.0f} s of wall time in this run (tasks reused from an earlier run take none) on
{html.escape(cpu_model())}. The campaign folder (campaign.toml, runs.csv, theta_m.csv,
waveforms/) is the lab's format: <code>labkit ingest</code> and <code>labkit report</code> read it
unchanged.</p>
<h2>theta_m: the tilt tests</h2>
{_table(paper)}
<p>Rate check (the same layer tilted again):</p>
{_table([{"W": r["W"], "seed": r["seed"], "rate [deg/s]": r["rate_deg_per_s"],
          "slip [deg]": r["theta_slip_deg"], "at the plan's rate [deg]": r["at_plan_rate_deg"]}
         for r in summary["rate_check"]])}
<p>Layers:</p>
{_table(summary["layers"])}
<h2>Impacts</h2>
{k_text}
<p>The block model's k by counting (wet shots; the k range whose boundary misclassifies the
fewest outcomes; no scatter model){realisations}:</p>
{_table(scans)}
<p>labkit's likelihood fit (probit, the same as its k from the shots) on the same wet shots with
each shot's theta_m its own layer's slip angle instead of its W's mean (what only a simulation
knows; the DEM's alpha_peak, as in the counting above): all of them, then each realisation
alone. Shots of a layer that never slipped have no angle and are left out (column "no
angle").</p>
{_table(own_fits) if own_fits else "<p>No wet impacts.</p>"}
{holds_html}
{_table(per_w)}
<p>Controls (the layer held at the angle, no projectile; the largest excursion of the base record
above its baseline is the record's noise):</p>
{_table(summary["controls"])}
{''.join(_img(p, c) for p, c in figs)}
</body></html>"""
    atomic_write_text(out / "index.html", page)
    return out / "index.html"
