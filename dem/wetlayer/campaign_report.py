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
from matplotlib.collections import EllipseCollection  # noqa: E402
from scipy.constants import g as STANDARD_GRAVITY_MPS2  # noqa: E402

from labkit.model import collapse_margin  # noqa: E402

from ..files import atomic_write_text  # noqa: E402
from ..state import FIXED  # noqa: E402
from ..threads import cpu_model  # noqa: E402

__all__ = ["write_campaign_report", "slide_against_motion", "motion_time_course",
           "PAPER_THETA_M"]

#: The paper's tilt tests: the dry pile's surface flow, and the plateau mean of theta_m for
#: 0.0069 <= W <= 0.020 [deg] (Sec. 3).
PAPER_THETA_M = {"dry_deg": 25.0, "plateau_deg": 68.4, "plateau_W": (0.0069, 0.020)}
G = STANDARD_GRAVITY_MPS2


def _save(fig, path: Path) -> Path:
    fig.savefig(path.with_suffix(".png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path.with_suffix(".png")


def _img(path: Path, caption: str) -> str:
    """A figure of the page; the wide ones (several panels) across its whole width."""
    data = base64.b64encode(path.read_bytes()).decode()
    wide = " class='wide'" if path.stem in _WIDE else ""
    return (f"<figure{wide}><img src='data:image/png;base64,{data}' alt='{path.stem}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


#: figures of several panels, drawn across the page
_WIDE = {"outcome_map", "failure_profiles"}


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
        lay = p.parent / "layer.npz"  # the layer's radii, in the tilt arrays' order (by id)
        if lay.exists():
            with np.load(lay) as z:
                if len(z["r"]) == len(arrays["x_end"]):
                    arrays["r"] = z["r"][np.argsort(z["ids"])]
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
            ax.plot(m["W"], m["theta_slip_deg"], "o", color=col[m["W"]], ms=6)
    for r in summary.get("rate_check", []):
        if r["theta_slip_deg"] is not None:
            ax.plot(r["W"], r["theta_slip_deg"], "o", mfc="none", mec="k", ms=9)
    ax.plot([], [], "o", color="grey", label="DEM tilt test, one layer each (10 deg/s)")
    ax.plot([], [], "o", mfc="none", mec="k", label="same layer at the rate check's rate")
    lo, hi = PAPER_THETA_M["plateau_W"]
    ax.hlines(PAPER_THETA_M["plateau_deg"], lo, hi, colors="C3",
              label="paper: plateau mean 68.4 deg")
    ax.plot(0, PAPER_THETA_M["dry_deg"], "s", color="C3", label="paper: dry, ~25 deg")
    ax.set(xlabel="water content W [-]", ylabel=r"$\theta_m$ [deg]", ylim=(0, 90))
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
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.1 * n), squeeze=False, constrained_layout=True)
    for ax, (W, (m, a)) in zip(axes[:, 0], sorted(first.items()), strict=True):
        d = m["spec"]["grain_d_m"]
        mv = a["kind"] != FIXED  # the glued beads in grey
        disp = (a["x_end"][:, 0] - a["x_start"][:, 0]) / d
        # grains to scale: circles of each grain's diameter in the x-z projection (the
        # layer's depth along y overlaps them), where the radii are known; else the mean
        rad = a["r"] / d if "r" in a else np.full(len(mv), 0.5)
        xz = a["x_end"][:, [0, 2]] / d
        vmax = max(1.0, float(np.quantile(disp[mv], 0.98)))
        for sel, kw in ((~mv, dict(facecolors="0.8", edgecolors="none")),
                        (mv, dict(array=disp[mv], cmap="magma", edgecolors="none"))):
            ec = EllipseCollection(2 * rad[sel], 2 * rad[sel], np.zeros(sel.sum()), units="xy",
                                   offsets=xz[sel], offset_transform=ax.transData, **kw)
            if "array" in kw:
                ec.set_clim(0, vmax)
                sc = ec
            ax.add_collection(ec)
        ax.set_xlim(xz[:, 0].min() - 1, xz[:, 0].max() + 1)
        ax.set_ylim(xz[:, 1].min() - 1, xz[:, 1].max() + 1)
        ax.set_aspect("equal")
        ax.set_title(f"W = {W:g}: at the slip, {m['theta_slip_deg']:.1f} deg ({m['mode']})",
                     fontsize=8)
        ax.set_ylabel("z [d]")
        fig.colorbar(sc, ax=ax, label="downslope [d]", fraction=0.02)
    axes[-1, 0].set_xlabel("x (downslope) [d]")
    return _save(fig, out / "side_views")


def _fig_shots(shots, layer_slip, k_shots, out: Path, alpha_key: str = "alpha_peak_dem_mps2",
               alpha_label: str = "at the base (DEM)") -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    col = _colours([s["W"] for s in shots])
    for s in shots:
        slip = layer_slip.get((s["W"], s["seed"]))
        if slip is None or s.get(alpha_key) is None:
            continue
        mk = "x" if s["outcome"] == "collapse" else "o"
        ax.plot(slip - s["theta_deg"], s[alpha_key], mk, color=col[s["W"]],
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
           ylabel=rf"$\alpha_{{peak}}$ {alpha_label} [m/s$^2$]", yscale="log")
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, out / "shots_margin")


def _fig_outcome_map(impacts, controls, slip_of, k_law: float, out: Path,
                     alpha_key: str) -> Path:
    """Per W: each shot's k_law alpha_peak / a_c (the block model with k from the law: right
    of 1 it predicts collapse) against its distance below its layer's slip angle; the controls
    (the projectile at rest) as lines at their distance."""
    Ws = sorted({s["W"] for s in impacts} | {c["W"] for c in controls})
    fig, axes = plt.subplots(1, len(Ws), figsize=(3.2 * len(Ws) + 1.5, 3.4), squeeze=False,
                             sharey=True)
    for ax, W in zip(axes[0], Ws, strict=True):
        for s in (s for s in impacts if s["W"] == W):
            tm = slip_of(s)
            if tm is None or s.get(alpha_key) is None:
                continue
            ratio = k_law * s[alpha_key] / collapse_margin(s["theta_deg"], tm)
            col = s["outcome"] == "collapse"
            ax.plot(ratio, tm - s["theta_deg"], "x" if col else "o", color="C3" if col else "C0",
                    mfc="none" if not col else None, ms=5)
        for c in (c for c in controls if c["W"] == W):
            tm = slip_of(c)
            if tm is None:
                continue
            ax.axhline(tm - c["theta_deg"], color="C3" if c["outcome"] == "collapse" else "0.6",
                       ls=":", lw=1)
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set(xscale="log", title=f"W = {W:g}", xlabel=r"$k_{law}\,\alpha_{peak} / a_c$")
        ax.title.set_fontsize(9)
    axes[0, 0].set_ylabel("distance below the layer's slip angle [deg]")
    outcome_legend(axes[0, -1], f"block model, k = {k_law:.3g} (law)")
    return _save(fig, out / "outcome_map")


def outcome_legend(ax, boundary_label: str):
    """The outcome maps' legend, outside the axes on the right: crater, collapse, the
    controls that stood or collapsed, and the block model's boundary."""
    h = [plt.Line2D([], [], marker="o", mfc="none", color="C0", ls="", label="crater"),
         plt.Line2D([], [], marker="x", color="C3", ls="", label="collapse"),
         plt.Line2D([], [], color="0.6", ls=":", label="control (at rest) stood"),
         plt.Line2D([], [], color="C3", ls=":", label="control (at rest) collapsed"),
         plt.Line2D([], [], color="k", lw=0.8, label=boundary_label)]
    ax.legend(handles=h, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))


def _fig_profiles(profiles, out: Path) -> Path | None:
    """Each layer's downslope displacement at the slip against height, one panel per W."""
    Ws = sorted({p["W"] for p in profiles if p["heights_d"]})
    if not Ws:
        return None
    fig, axes = plt.subplots(1, len(Ws), figsize=(2.6 * len(Ws) + 0.5, 3.2), squeeze=False,
                             sharey=True)
    for ax, W in zip(axes[0], Ws, strict=True):
        for p in (p for p in profiles if p["W"] == W and p["heights_d"]):
            u = np.asarray(p["displacement_d"]) / (p["top_d"] or 1.0)
            ax.plot(u, p["heights_d"], "-o", ms=3, lw=1, label=f"seed {p['seed']}")
        ax.axvline(0.5, color="0.7", ls=":", lw=0.8)
        ax.set(title=f"W = {W:g}", xlabel="displacement / top's [-]")
        ax.set_xlim(left=-0.1)
        ax.title.set_fontsize(9)
        ax.legend(fontsize=6, loc="lower right")
    axes[0, 0].set_ylabel("height above the glued beads [d]")
    return _save(fig, out / "failure_profiles")


def _fig_records(campaign: Path, shots, out: Path) -> Path | None:
    picks = {}
    for s in sorted(shots, key=lambda s: -s["speed_mps"]):
        picks.setdefault(s["outcome"], s)
    if not picks:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for s in picks.values():
        with np.load(_shot_npz(campaign, s)) as z:
            ax.plot(1e3 * z["t_s"], z["accel_mps2"] - s.get("baseline_dem_mps2", 0.0), lw=0.8,
                    label=f"{s['run_id']}: {s['outcome']}, V = {s['speed_mps']:.2f} m/s, "
                          f"theta = {s['theta_deg']:g} deg")
    ax.set(xlabel="time from contact (DEM clock) [ms]",
           ylabel="base acceleration above baseline [m/s$^2$]", xlim=(-5, 60))
    ax.legend(fontsize=6)
    return _save(fig, out / "records")


def k_scan(impacts, slip_of, g: float = G, k_grid=None,
           alpha_key: str = "alpha_peak_dem_mps2") -> dict:
    """The block model's k by counting: for each k on a grid, the shots whose outcome the
    boundary alpha_peak = (g/k) sin(theta_m - theta) / sin(theta_m) (paper, block model)
    misclassifies, with theta_m = ``slip_of(shot)``; the k range with the fewest. A cross-check
    of labkit's likelihood fit that needs no scatter model (and can use each layer's own slip
    angle, which a lab does not know)."""
    k = np.logspace(-3, 0, 601) if k_grid is None else np.asarray(k_grid)
    rows = [(s[alpha_key], s["theta_deg"], slip_of(s), s["outcome"] == "collapse")
            for s in impacts if slip_of(s) is not None and s.get(alpha_key) is not None]
    if not rows:
        return {"n": 0}
    a, th, tm, col = (np.array(v, dtype=float) for v in zip(*rows, strict=True))
    margin = collapse_margin(th, tm, g)  # a_c = k alpha at the edge (labkit.model)
    pred = (k[:, None] * a[None, :] > margin[None, :])
    wrong = (pred != col.astype(bool)[None, :]).sum(axis=1)
    best = wrong == wrong.min()
    return {"n": len(rows), "n_collapse": int(col.sum()), "misclassified": int(wrong.min()),
            "k_low": float(k[best].min()), "k_high": float(k[best].max()),
            "k_mid": float(np.sqrt(k[best].min() * k[best].max()))}


def lab_alphas(labkit_report) -> dict:
    """labkit's reading of each shot (its report's shots.csv): {run_id: {"alpha_peak_mps2",
    "flags", "snr", "first_pulse_mps2"}}; empty without a report. The campaign's numbers
    that depend on alpha_peak use these, the peak a lab reads from the sensor's record, not
    the DEM's own."""
    import csv

    p = Path(labkit_report) / "shots.csv" if labkit_report is not None else None
    if p is None or not p.exists():
        return {}
    out = {}
    with open(p, newline="") as fh:
        for r in csv.DictReader(fh):
            out[r["run_id"]] = {"alpha_peak_mps2": float(r["alpha_peak_mps2"]),
                                "flags": r.get("flags") or "", "snr": float(r["snr"]),
                                "first_pulse_mps2": float(r["first_pulse_mps2"])
                                if r.get("first_pulse_mps2") else None}
    return out


def outcome_by_distance(impacts, slip_of, alpha_of, edges=(1.0, 2.5, 3.5, 4.5, 6.5)) -> list[dict]:
    """At a fixed distance to the slip angle, does the outcome follow alpha_peak? For each bin
    of ``slip_of(shot) - theta`` [deg]: the shots, the collapses, the median alpha_peak of
    each outcome, and the best single alpha_peak threshold (collapse above it) with the
    shots it misclassifies, against the fewest that a rule ignoring alpha_peak misclassifies
    (all one outcome): a threshold that does no better says the outcome does not follow the
    peak there."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [(alpha_of(s), s["outcome"] == "collapse") for s in impacts
               if slip_of(s) is not None and alpha_of(s) is not None
               and lo <= slip_of(s) - s["theta_deg"] < hi]
        if not sel:
            continue
        a = np.array([x for x, _ in sel])
        c = np.array([y for _, y in sel])
        best, thr = len(c), None
        for t in np.concatenate([[0.0], np.sort(a)]):
            wrong = int(np.sum((a > t) != c))
            if wrong < best:
                best, thr = wrong, t
        rows.append({"distance below slip [deg]": f"{lo:g}-{hi:g}", "shots": len(c),
                     "collapses": int(c.sum()),
                     "median peak, collapses [m/s2]": float(np.median(a[c])) if c.any()
                     else None,
                     "median peak, craters [m/s2]": float(np.median(a[~c])) if (~c).any()
                     else None,
                     "best threshold [m/s2]": thr,
                     "misclassified by it": best,
                     "misclassified ignoring the peak": int(min(c.sum(), (~c).sum()))})
    return rows


def failure_profile(meta: dict, arrays: dict, bin_d: float = 1.0) -> dict:
    """Where a layer failed in its tilt test: the mean downslope displacement at the slip
    against the height of the grains above the glued beads' tops (at the tilt's start), in
    bins of ``bin_d`` grain diameters, and the mode it names.

    With U_top the mean displacement of the top third of the grains, h_half the lowest
    height where the profile (linear between bin centres) reaches U_top / 2, and b the
    bottom bin's displacement over U_top (the grains resting on the beads):

    - ``slides on the base``: b >= 0.5 (the grains on the beads go with the layer: the lab's
      mode, "the wet layer starts to slip on the container's bottom");
    - ``shear above the first grain layer``: b < 0.5 and h_half <= 2 d (the layer slides over
      its own bottom layer of grains, which holds to the beads);
    - ``shear inside the layer``: 2 d < h_half < 0.6 h;
    - ``surface flow``: h_half >= 0.6 h (only the top moves, as a dry pile's).
    """
    d = meta["spec"]["grain_d_m"]
    mv = arrays["kind"] != FIXED
    h = (arrays["x_start"][mv, 2] - d) / d  # the glued beads' tops lie at z = d
    dx = (arrays["x_end"][mv, 0] - arrays["x_start"][mv, 0]) / d
    if not h.size:
        return {"mode": "", "heights_d": [], "displacement_d": []}
    nb = max(1, int(np.ceil(h.max() / bin_d)))
    k = np.minimum((h / bin_d).astype(int), nb - 1)
    keep = np.bincount(k, minlength=nb) >= 5  # bins of at least 5 grains
    centres = (np.arange(nb) + 0.5) * bin_d
    prof = np.bincount(k, dx, minlength=nb) / np.maximum(np.bincount(k, minlength=nb), 1)
    centres, prof = centres[keep], prof[keep]
    top = float(dx[h >= np.quantile(h, 2 / 3)].mean())
    thick = float(np.quantile(h, 0.98))
    ratio = float(prof[0] / top) if top else 0.0
    above = np.nonzero(prof >= 0.5 * top)[0] if top > 0 else np.array([], int)
    if above.size and above[0] > 0:
        i = above[0]
        h_half = float(np.interp(0.5 * top, [prof[i - 1], prof[i]], [centres[i - 1], centres[i]]))
    else:
        h_half = float(centres[0]) if above.size else float("nan")
    if ratio >= 0.5:
        mode = "slides on the base"
    elif h_half <= 2.0:
        mode = "shear above the first grain layer"
    elif h_half < 0.6 * thick:
        mode = "shear inside the layer"
    else:
        mode = "surface flow"
    return {"mode": mode, "heights_d": centres.tolist(), "displacement_d": prof.tolist(),
            "top_d": top, "bottom_over_top": ratio, "h_half_d": h_half, "thickness_d": thick}


def _realisations(impacts) -> list[tuple[int, list[dict]]]:
    """(seed, its shots) for each realisation (layer seed) of ``impacts``; empty with one."""
    seeds = sorted({s["seed"] for s in impacts})
    if len(seeds) < 2:
        return []
    return [(seed, [s for s in impacts if s["seed"] == seed]) for seed in seeds]


def realisation_scans(impacts, layer_slip: dict, g: float = G,
                      alpha_key: str = "alpha_peak_dem_mps2") -> list[dict]:
    """:func:`k_scan` of each realisation (layer seed) alone, with its layers' own slip angles
    (``layer_slip[(W, seed)]`` [deg]): the spread of k between realisations of one campaign,
    which a fit that holds each W's theta_m as exact does not see. Empty with one seed."""
    return [dict(theta_m=f"realisation (seed) {seed} alone: its layers' own slip angles",
                 **k_scan(sel, lambda s: layer_slip.get((s["W"], s["seed"])), g,
                          alpha_key=alpha_key))
            for seed, sel in _realisations(impacts)]


def own_angle_fits(impacts, layer_slip: dict, g: float = G,
                   alpha_key: str = "alpha_peak_dem_mps2") -> list[dict]:
    """labkit's likelihood fit of k (labkit.model.fit_k_from_shots: probit threshold with a
    scatter s, its interval integrated over s) with each shot's theta_m its own layer's slip
    angle (``layer_slip[(W, seed)]`` [deg], taken as exact), on the DEM's alpha_peak [m/s2]:
    all the shots, then each realisation (layer seed) alone where there are several. The
    shots of a layer that never slipped have no angle: left out, and counted in
    ``no angle``. Rows: shots, n, collapse, status, bound (two-sided, or 'upper': k < k_high,
    the shots allow k -> 0), k, k_low, k_high (68 %), k95 (95 %),
    s [m/s2], no angle, message."""
    from labkit.model import fit_k_from_shots

    groups = [("all", impacts)] + [(f"realisation (seed) {seed} alone", sel)
                                   for seed, sel in _realisations(impacts)]
    rows = []
    for label, sel in groups:
        have = [s for s in sel if layer_slip.get((s["W"], s["seed"])) is not None
                and s.get(alpha_key) is not None]
        fit = fit_k_from_shots([s[alpha_key] for s in have],
                               [s["theta_deg"] for s in have],
                               [s["outcome"] == "collapse" for s in have],
                               [layer_slip[(s["W"], s["seed"])] for s in have], g)
        rows.append({"shots": label, "n": fit.n, "collapse": fit.n_collapse,
                     "status": fit.status, "bound": fit.bound, "k": fit.k, "k_low": fit.k_low,
                     "k_high": fit.k_high, "k95": f"{fit.k95[0]:.3g}-{fit.k95[1]:.3g}",
                     "s [m/s2]": fit.s_mps2, "no angle": len(sel) - len(have),
                     "message": fit.message})
    return rows


#: the column of the slide-against-motion table
RHO = "rank correlation with the layer's motion"
RHO_PEAK = "the same for the peak's excess k alpha_peak - a_c"


def slide_against_motion(impacts, labkit_report) -> dict | None:
    """The sliding block labkit computes from each shot's sensor record against the layer's
    own motion after the shot (issue 24, item 3).

    Reads labkit's ``criteria_shots.csv`` (each fitted shot's Newmark slide over a grid of k:
    the block of friction tan theta_m driven by k a(t) of the record labkit reduced, theta_m
    as labkit has it) and pairs it with the DEM's mean downslope displacement of the layer's
    grains from the impact to the end of the shot (``mean_downslope_d`` x d). Per k: the
    Spearman rank correlation of the two over the shots, and how many slide at all. None
    when the labkit report has no such file.
    """
    from scipy.stats import spearmanr

    p = Path(labkit_report) / "criteria_shots.csv" if labkit_report is not None else None
    if p is None or not p.exists():
        return None
    import pandas as pd

    tab = pd.read_csv(p)
    dem = {s["run_id"]: s["mean_downslope_d"] * s["spec"]["grain_d_m"] for s in impacts}
    tab = tab[tab["run_id"].isin(list(dem))]
    if len(tab) < 3:
        return None
    moved = np.array([dem[r] for r in tab["run_id"]])
    a_c = collapse_margin(tab["theta_deg"].to_numpy(float), tab["theta_m_deg"].to_numpy(float))
    rows = []
    for col in (c for c in tab.columns if c.startswith("slide_m_k")):
        d = tab[col].to_numpy(float)
        k = float(col[len("slide_m_k"):])
        n_slide = int((d > 0).sum())
        rho = float(spearmanr(d, moved).statistic) if 0 < n_slide and np.ptp(d) > 0 else math.nan
        # the control: the same k and a_c, the peak instead of the pulse's time course
        excess = k * tab["alpha_peak_mps2"].to_numpy(float) - a_c
        rows.append({"k": k, "shots": len(d), "sliding": n_slide, RHO: rho,
                     RHO_PEAK: float(spearmanr(excess, moved).statistic)})
    ok = [r for r in rows if math.isfinite(r[RHO])]
    best = max(ok, key=lambda r: r[RHO]) if ok else None
    pairs = None
    if best is not None:
        col = f"slide_m_k{best['k']:.4g}"
        pairs = {"run_id": tab["run_id"].tolist(), "dem_m": moved,
                 "slide_m": tab[col].to_numpy(float),
                 "collapse": (tab["outcome"] == "collapse").to_numpy(),
                 "duration_s": tab["duration_s"].to_numpy(float)}
    peak_rho = float(spearmanr(tab["alpha_peak_mps2"], moved).statistic)
    return {"rows": rows, "best": best, "pairs": pairs, "n": len(tab),
            "peak_rank_correlation": peak_rho}


def _shot_npz(campaign: Path, s: dict) -> Path:
    """A shot's arrays: where its record says, else beside its json in the campaign."""
    p = Path(s["dem_path"])
    return p if p.exists() else Path(campaign) / "dem" / "shots" / p.name


def _search_window_lab_s(campaign) -> float | None:
    """labkit's search window of the campaign [s, lab clock] (campaign.toml's [reduction])."""
    import tomllib

    toml = Path(campaign) / "campaign.toml"
    if not toml.exists():
        return None
    win = tomllib.loads(toml.read_text()).get("reduction", {}).get("search_window_s")
    return float(win) if win else None


def dem_alpha_in_window(campaign, s: dict, window_lab_s: float) -> float:
    """The DEM's own alpha_peak of a shot [m/s2]: the base record's largest excursion above
    its baseline (the impact's side: the projectile loads the base) from the impact to the
    end of labkit's search window, converted to the DEM's clock. The shot's stored
    ``alpha_peak_dem_mps2`` spans the whole record and either sign, where a slow shot's or a
    collapse's largest excursion is the layer's own motion tens of ms later (measured on the
    wet campaign: a collapse's 68.1 m/s2 at 248 ms against 8.1 within the window)."""
    from .layer import lab_time_scale

    win = window_lab_s / lab_time_scale(s["projectile_d_m"])
    with np.load(_shot_npz(campaign, s)) as z:
        t, a = z["t_s"], z["accel_mps2"]
    w = (t > 0) & (t <= win)
    return float(np.max(a[w] - s["baseline_dem_mps2"])) if w.any() else float("nan")


def motion_time_course(campaign, impacts, sm=None) -> dict | None:
    """When the layer moves after a shot, against when the sliding block can (issue 24).

    A block driven by the pulse (labkit's Newmark slide) moves only while the pulse lasts and
    while it decelerates after: labkit computes it from the record within labkit's search
    window (the campaign.toml's ``[reduction] search_window_s``, on the lab's clock: 10
    projectile contact times from the impact). Here each shot's own record of the layer's mean
    downslope displacement against time (``motion_t_s``, ``motion_downslope_m``, sampled about
    every 1 ms of the DEM's clock) is read at the end of that window, converted to the DEM's
    clock (:func:`~dem.wetlayer.layer.lab_time_scale`), as a fraction of its displacement at
    the end of the shot, and the time at which it reaches half of it, in windows. Given
    ``sm``, :func:`slide_against_motion`'s comparison (labkit's slides at its best k), the rank
    correlation of the slide with the displacement within the window, beside that with the
    displacement at the end. None when the campaign has no search window or no moving shot.
    """
    from scipy.stats import spearmanr

    from .layer import lab_time_scale

    win_lab = _search_window_lab_s(campaign)
    if not win_lab:
        return None
    rows, unrecorded, still = [], [], []
    for s in impacts:
        with np.load(_shot_npz(campaign, s)) as z:
            if "motion_t_s" not in z.files:
                unrecorded.append(s["run_id"])
                continue
            t = np.concatenate([[0.0], z["motion_t_s"]])
            x = np.concatenate([[0.0], z["motion_downslope_m"]])
        win = float(win_lab) / lab_time_scale(s["projectile_d_m"])
        fin = float(x[-1])
        if not fin > 0:  # no downslope displacement at the end: no share of it to read
            still.append(s["run_id"])
            continue
        i = int(np.argmax(x >= 0.5 * fin))
        t50 = float(np.interp(0.5 * fin, x[i - 1:i + 1], t[i - 1:i + 1])) if i > 0 else 0.0
        last = float(np.interp(0.9 * t[-1], t, x))
        rows.append({"run_id": s["run_id"], "outcome": s["outcome"], "final_m": fin,
                     "window_m": float(np.interp(win, t, x)), "t50_windows": t50 / win,
                     "last_tenth": (fin - last) / fin, "end_windows": float(t[-1]) / win,
                     "window_s": win, "t": t / win, "x": x / fin,
                     "sample_windows": float(np.median(np.diff(t[1:]))) / win})
    if not rows:
        return None
    summary = []
    for o in ("collapse", "crater"):
        r = [v for v in rows if v["outcome"] == o]
        if r:
            frac = [v["window_m"] / v["final_m"] for v in r]
            summary.append({"outcome": o, "shots": len(r),
                            "within the pulse's window, median [% of the end's]":
                                100 * float(np.median(frac)),
                            "within the window, largest [%]": 100 * float(np.max(frac)),
                            "half of it reached after, median [windows]":
                                float(np.median([v["t50_windows"] for v in r])),
                            "half reached, earliest [windows]":
                                float(np.min([v["t50_windows"] for v in r])),
                            "gained over the shot's last tenth, median [%]":
                                100 * float(np.median([v["last_tenth"] for v in r]))})
    out = {"rows": rows, "summary": summary, "window_lab_s": float(win_lab),
           "no_motion_record": unrecorded, "not_downslope": still,
           "window_dem_s": float(np.median([v["window_s"] for v in rows])),
           "sample_windows": float(np.median([v["sample_windows"] for v in rows])),
           "end_windows": float(np.median([v["end_windows"] for v in rows]))}
    if sm is not None and sm["best"] is not None:
        slide = dict(zip(sm["pairs"]["run_id"], sm["pairs"]["slide_m"], strict=True))
        both = [v for v in rows if v["run_id"] in slide]
        if len(both) >= 3:
            d = np.array([slide[v["run_id"]] for v in both], float)
            out["k"] = sm["best"]["k"]
            out["rho_window"] = float(spearmanr(d, [v["window_m"] for v in both]).statistic)
            out["rho_end"] = float(spearmanr(d, [v["final_m"] for v in both]).statistic)
            out["n_ranked"] = len(both)
    return out


def _fig_motion(tc, out: Path) -> Path | None:
    """The layer's displacement against time after each shot, as a fraction of its last."""
    if tc is None:
        return None
    fig, ax = plt.subplots(figsize=(6, 4.0))
    for v in tc["rows"]:
        col = v["outcome"] == "collapse"  # drawn over the craters
        ax.plot(np.maximum(v["t"][1:], 1e-2), v["x"][1:], color="C3" if col else "C0",
                lw=0.6, alpha=0.5, zorder=3 if col else 2)
    ax.axvspan(1e-2, 1.0, color="0.9", zorder=0)
    ax.plot([], [], color="C3", label="collapse")
    ax.plot([], [], color="C0", label="crater")
    ax.set(xscale="log", xlim=(0.1, None),
           xlabel="time after the impact [labkit's search windows, "
                  f"{tc['window_dem_s'] * 1e3:.2g} ms of the DEM's clock]",
           ylabel="the layer's mean downslope displacement\n[fraction of the shot's last]")
    ax.set_title("grey: the pulse's window, where the sliding block moves", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, out / "motion_time_course")


def _fig_slide(sm, out: Path) -> Path | None:
    pr = sm["pairs"]
    if pr is None:
        return None
    fig, ax = plt.subplots(figsize=(6, 4.2))
    sl = pr["slide_m"]
    pos = sl[(sl > 0) & np.isfinite(sl)]
    floor = pos.min() / 10 if pos.size else 1e-12
    x = np.maximum(pr["dem_m"], 1e-9)
    # no slide: the grey band at the bottom; a_c <= 0 (slides with no impact): at the top
    y = np.where(np.isinf(sl), pos.max() * 3 if pos.size else 1.0,
                 np.where(sl > 0, sl, floor))
    c = pr["collapse"]
    ax.scatter(x[~c], y[~c], marker="o", facecolors="none", edgecolors="C0", s=22,
               label="crater")
    ax.scatter(x[c], y[c], marker="x", color="C3", s=22, label="collapse")
    ax.axhspan(floor / 2, floor * 2, color="0.9", zorder=0)
    ax.set(xscale="log", yscale="log", ylim=(floor / 2, max(float(y.max()) * 2, floor * 10)),
           xlabel="the layer's mean downslope displacement after the shot (DEM) [m]",
           ylabel="Newmark slide from the sensor record [m]\n(grey band: no slide)")
    ax.set_title(f"k = {sm['best']['k']:.3g}: the best rank correlation, "
                 f"{sm['best'][RHO]:.2f}",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, out / "slide_vs_motion")


def _criteria_html(labkit_report, sm) -> str:
    """labkit's criteria comparison (its criteria.json) and the slide against the motion."""
    p = Path(labkit_report) / "criteria.json" if labkit_report is not None else None
    if p is None or not p.exists():
        return ("<p>Which part of the pulse: run <code>labkit report</code> on the campaign "
                "folder and give its folder to this report.</p>")
    cj = json.loads(p.read_text())
    rows = []
    for name, f in cj["criteria"].items():
        rows.append({"criterion": name, "k": f.get("k"), "k low (68 %)": f.get("k_low"),
                     "k high (68 %)": (f"{f['k_high']:.4g} (the largest k assumed)"
                                       if f.get("k_high_assumed") else f.get("k_high")),
                     "threshold": f.get("threshold"),
                     "log-likelihood": f.get("loglik"), "AIC": f.get("aic"),
                     "AIC above the lowest": cj["delta_aic"].get(name),
                     "misclassified": f"{len(f.get('misclassified') or [])} of {f.get('n')}"})
    ptc = cj.get("peak_or_time_course") or {}
    text = (f"<p>labkit's comparison of the criteria on this campaign's shots (its "
            f"<code>criteria.json</code>): <b>{html.escape(cj['verdict'])}</b>."
            + (f" The peak or the pulse's time course: <b>{html.escape(ptc['verdict'])}</b>."
               if ptc else "") + "</p>" + _table(rows))
    if sm is not None and sm["best"] is not None:
        b = sm["best"]
        text += (f"<p>The sliding block against the layer's own motion, over {sm['n']} shots: "
                 f"the rank correlation of labkit's Newmark slide (from each shot's sensor "
                 f"record) with the DEM's mean downslope displacement after the shot is "
                 f"highest at k = {b['k']:.3g} "
                 f"({b[RHO]:.2f}, "
                 f"{b['sliding']} shots sliding at all); at the same k, the peak's excess "
                 f"over the critical level, k alpha_peak - a_c (the control: the same shots, "
                 f"k and a_c, the peak in place of the pulse's time course), ranks them "
                 f"{b[RHO_PEAK]:.2f}, and alpha_peak alone {sm['peak_rank_correlation']:.2f}. "
                 "Absolute sizes are not compared: the record is on the lab's clock, the "
                 "displacement on the DEM's.</p>")
        shown = [{c: v for c, v in r.items() if c != "shots"} for i, r in enumerate(sm["rows"])
                 if r["sliding"] > 0 and (i % 2 == 0 or r is b)]
        text += _table(shown)
    return text


def _time_course_html(tc) -> str:
    if tc is None:
        return ""
    text = (f"<p>When the layer moves. labkit's sliding block moves only within the record it "
            f"reads, the pulse's window ({tc['window_lab_s'] * 1e3:.3g} ms on the lab's clock, "
            f"{tc['window_dem_s'] * 1e3:.3g} ms on the DEM's); the DEM records the layer's own "
            f"mean downslope displacement after each shot (one sample per "
            f"{tc['sample_windows']:.2g} windows, to the shot's end at "
            f"{tc['end_windows']:.3g} windows). Of each shot's displacement at its end, the "
            "share reached within that window, when half of it is reached, and the share "
            "gained over the shot's last tenth (about 19 % for a layer still accelerating "
            "uniformly, whose half-time the shot's length sets; 0 for one at rest):</p>"
            + _table(tc["summary"]))
    def shots(n):
        return f"{n} shot{'' if n == 1 else 's'}"

    left = [f"{shots(len(tc['not_downslope']))} whose layer ended no farther downslope than it "
            f"started ({', '.join(tc['not_downslope'][:5])}"
            f"{', ...' if len(tc['not_downslope']) > 5 else ''})" if tc["not_downslope"] else "",
            f"{shots(len(tc['no_motion_record']))} without a motion record" if
            tc["no_motion_record"] else ""]
    left = [v for v in left if v]
    if left:
        text += f"<p>Not in the table: {'; '.join(left)}.</p>"
    if "rho_window" in tc:
        text += (f"<p>Over {tc['n_ranked']} shots, labkit's Newmark slide at k = {tc['k']:.3g} "
                 f"ranks the layer's displacement within the window {tc['rho_window']:.2f} "
                 f"and at the end of the shot {tc['rho_end']:.2f} (Spearman).</p>")
    return text


def write_campaign_report(campaign_dir, report_dir, labkit_report=None) -> Path:
    """Figures and ``index.html`` for one campaign folder written by :func:`dem.wetlayer.campaign
    .run_campaign`; ``labkit_report``: the folder of ``labkit report`` on it (for its k). A depth
    study's page is :func:`dem.wetlayer.report.write_report`'s."""
    campaign = Path(campaign_dir)
    if (campaign / "depth_study.json").exists():
        raise ValueError(f"{campaign}: a depth study, not one campaign: its page is "
                         "dem.wetlayer.report.write_report's (dem campaign-report)")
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
    ka = {}
    if labkit_report is not None and (Path(labkit_report) / "k.json").exists():
        kj = json.loads((Path(labkit_report) / "k.json").read_text())
        ks = kj.get("k_shots") or {}
        ka = (kj.get("k_attenuation") or {}).get("linear") or {}
        k_shots = ks.get("k") or ks.get("k_median")
        def bound(v, none):
            return none if v is None else f"{v:.3g}"

        # one outcome class only: labkit gives a one-sided interval (k_high or k_low None)
        side = ks.get("bound")
        iv = (f"k < {bound(ks.get('k_high'), '?')} at 68 %, one-sided: the shots allow k -> 0"
              if side == "upper" else
              f"k > {bound(ks.get('k_low'), '?')} at 68 %, one-sided" if side == "lower" else
              f"68 %: {bound(ks.get('k_low'), 'no lower bound')} to "
              f"{bound(ks.get('k_high'), 'no upper bound')}")
        k_said = (f"{'k = ' if ks.get('k') else 'median k = '}{k_shots:.3g} ({iv}), from "
                  f"{ks.get('n')} shots; {ks.get('message', '')}"
                  + (f"; prior {ks['prior']}" if ks.get("prior") else "")
                  if k_shots else str(ks.get("message", ks)))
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
    # alpha_peak as labkit read it from the sensor's record (the lab's reading), where the
    # labkit report is given; else the DEM's own peak over the whole record (said so)
    lab = lab_alphas(labkit_report)
    for s in impacts:
        s["alpha_lab_mps2"] = lab.get(s["run_id"], {}).get("alpha_peak_mps2")
        s["lab_flags"] = lab.get(s["run_id"], {}).get("flags", "")
    win_lab = _search_window_lab_s(campaign)
    if not lab and win_lab:  # the DEM's own peak, within the window labkit would read
        for s in impacts:
            s["alpha_window_dem_mps2"] = dem_alpha_in_window(campaign, s, win_lab)
    akey = ("alpha_lab_mps2" if lab else "alpha_window_dem_mps2" if win_lab
            else "alpha_peak_dem_mps2")
    alpha_said = ("as labkit read it from the sensor's record (its shots.csv)" if lab else
                  "the DEM's own largest excursion of the base record above its baseline "
                  f"within labkit's search window ({win_lab * 1e3:.3g} ms from the impact on "
                  "the lab's clock; no labkit report given: the base's record without the "
                  "sensor, not what a lab reads)" if win_lab else
                  "the DEM's own largest excursion of the base record above its baseline over "
                  "the whole record (no labkit report given and no search window declared: "
                  "it may be the layer's own later motion, not the impact)")
    unread = [s["run_id"] for s in impacts if lab and s["alpha_lab_mps2"] is None]
    # shots whose layer failed on its own: a control at the same angle of the same layer
    # (the projectile at rest) collapsed too
    controls = [s for s in shots if s["speed_mps"] == 0]
    failed_alone = {(c["W"], c["seed"], c["theta_deg"]) for c in controls
                    if c["outcome"] == "collapse"}
    for s in impacts:
        s["control_collapsed"] = (s["W"], s["seed"], s["theta_deg"]) in failed_alone
    wet_imp = [s for s in impacts if s["W"] > 0]
    mean_slip = {r["W"]: r["theta_m_mean_deg"] for r in summary["theta_m"]}
    own = lambda s: layer_slip.get((s["W"], s["seed"]))  # noqa: E731
    scans = [dict(theta_m="each layer's own slip angle (DEM only)",
                  **k_scan(wet_imp, own, alpha_key=akey)),
             dict(theta_m="the mean slip angle of the shot's W (what a lab has)",
                  **k_scan(wet_imp, lambda s: mean_slip.get(s["W"]), alpha_key=akey))]
    helped = [s for s in wet_imp if not s["control_collapsed"]]
    if len(helped) < len(wet_imp):
        scans.append(dict(theta_m="own slip angle; without the shots whose control collapsed "
                          f"({len(wet_imp) - len(helped)})",
                          **k_scan(helped, own, alpha_key=akey)))
    scans += realisation_scans(wet_imp, layer_slip, alpha_key=akey)
    own_fits = own_angle_fits(wet_imp, layer_slip, alpha_key=akey) if wet_imp else []
    if k_shots is None and scans[0].get("n"):
        k_shots = scans[0]["k_mid"]
    k_law = ka.get("k")
    by_distance = []
    for W in sorted({s["W"] for s in wet_imp}):
        for r in outcome_by_distance([s for s in wet_imp if s["W"] == W], own,
                                     lambda s: s.get(akey)):
            by_distance.append({"W": W, **r})
    profiles = []
    for m, a in tilts:
        if m["slipped"]:
            fp = failure_profile(m, a)
            profiles.append({"W": m["W"], "seed": m["seed"], **fp})
    figs = [(_fig_theta(summary, tilts, out),
             "theta_m(W): each layer's slip angle in its tilt test (filled), the rate check "
             "(open), the paper's dry angle and plateau."),
            (_fig_tilt(tilts, out),
             "Each layer's mean downslope displacement on the way up (symlog), to the slip.")]
    f = _fig_side(tilts, out)
    if f:
        figs.append((f, "Side views at the slip (first layer of each W), in the layer's frame (x "
                         "along the slope; gravity turns in the simulation), at equal aspect "
                         "with every grain drawn to scale (its diameter, projected on x-z), "
                         "coloured by its downslope displacement since the tilt's start; glued "
                         "beads grey."))
    f = _fig_profiles(profiles, out)
    if f:
        figs.append((f, "Where each layer failed: its grains' mean downslope displacement at "
                         "the slip against their height above the glued beads (1-d bins), "
                         "over the top third's; the dotted line is half of it."))
    figs.append((_fig_shots(impacts, layer_slip, k_shots, out, akey,
                            "(labkit, sensor record)" if lab else "at the base (DEM)"),
                 f"Each impact's alpha_peak ({alpha_said}) against its layer's slip angle minus "
                 "its angle; the block model's boundary for k = 1 and for labkit's k from "
                 "these shots (else the counting k with each layer's own slip angle), drawn at "
                 "the wet layers' mean slip angle."))
    if k_law:
        figs.append((_fig_outcome_map(impacts, controls, own, k_law, out, akey),
                     "The block model tested shot by shot: k_law alpha_peak / a_c (k from the "
                     "paper's attenuation law for this layer; a_c at the shot's angle with its "
                     "layer's own slip angle; right of 1 the model predicts collapse) against "
                     "the distance below that slip angle, per W; dotted lines: the controls "
                     "(the projectile placed at rest at that angle), red where the layer "
                     "collapsed on its own."))
    f = _fig_records(campaign, impacts, out)
    if f:
        figs.append((f, "Base records of the fastest crater and the fastest collapse."))
    sm = slide_against_motion(impacts, labkit_report)
    criteria_html = _criteria_html(labkit_report, sm)
    tc = motion_time_course(campaign, impacts, sm)
    criteria_html += _time_course_html(tc)
    f = _fig_slide(sm, out) if sm is not None else None
    if f:
        figs.append((f, "Each shot's Newmark slide, computed by labkit from its sensor record "
                         "at the k whose slides rank the shots most like the layer's own "
                         "motion, against that motion (the DEM's mean downslope displacement "
                         "after the shot)."))
    f = _fig_motion(tc, out)
    if f:
        figs.append((f, "The layer's mean downslope displacement after each shot (the DEM's "
                         "own record of it), as a fraction of its displacement at the end of "
                         "the shot, against the time since the impact in labkit's search "
                         "windows (grey: the first; the sliding block labkit computes moves "
                         "within it)."))
    per_w = []
    for W in sorted({s["W"] for s in impacts}):
        sw = [s for s in impacts if s["W"] == W]
        a = [s[akey] for s in sw if s.get(akey) is not None]
        row = {"W": W, "impacts": len(sw),
               "collapse": sum(s["outcome"] == "collapse" for s in sw),
               "crater": sum(s["outcome"] == "crater" for s in sw),
               "collapse whose control collapsed too": sum(
                   s["outcome"] == "collapse" and s["control_collapsed"] for s in sw),
               "alpha_peak min [m/s2]": min(a) if a else None,
               "alpha_peak max [m/s2]": max(a) if a else None}
        if k_law and a:
            r = [k_law * s[akey] / float(collapse_margin(s["theta_deg"], own(s)))
                 for s in sw if s.get(akey) is not None and own(s) is not None]
            if r:
                row["k_law alpha_peak / a_c, min"] = min(r)
                row["k_law alpha_peak / a_c, max"] = max(r)
        row["mean wall s per shot"] = float(np.mean([s.get("wall_s", np.nan) for s in sw]))
        per_w.append(row)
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
    spont_html = "".join(f"<p class='warn'>Control {html.escape(c['run_id'])} (the projectile "
                         f"placed at rest) collapsed at {c['theta_deg']:g} deg: the layer "
                         "failed there on its own.</p>" for c in spont)
    if unread:
        spont_html += (f"<p class='warn'>{len(unread)} impact(s) not in labkit's shots (rejected "
                       f"by its ingest; see its manifest) are left out of every number here "
                       f"that uses alpha_peak: {html.escape(', '.join(unread))}.</p>")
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
img{{width:100%}} figure.wide{{width:98%}} .warn{{background:#fff6e0;border-left:4px solid #e0a000;padding:.4em .8em}}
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
<h2>Where the layers fail</h2>
<p>Each layer's displacement profile at its slip (the figure below): the mode named from it
(slides on the base: the grains resting on the glued beads move with the layer, as the lab's
wet layer slips on its container's bottom; shear above the first grain layer: the layer slides
over its own bottom grains, which hold to the beads; shear inside; surface flow). Height of
half the top's displacement, h<sub>1/2</sub>, above the beads' tops in grain diameters.</p>
{_table([{"W": p["W"], "seed": p["seed"], "mode (profile)": p["mode"],
          "bottom grains / top": p.get("bottom_over_top"), "h_1/2 [d]": p.get("h_half_d"),
          "top's displacement [d]": p.get("top_d"), "thickness [d]": p.get("thickness_d"),
          "mode (tilt test's rule)": next((m["mode"] for m, _ in tilts if m["W"] == p["W"]
                                           and m["seed"] == p["seed"]), "")}
         for p in profiles])}
<h2>Impacts</h2>
<p>alpha_peak here is {html.escape(alpha_said)}.</p>
{k_text}
<h3>Does the outcome follow the peak at a fixed distance to the slip angle?</h3>
<p>Wet shots binned by their distance below their layer's own slip angle; in each bin the single
alpha_peak threshold that separates the outcomes best, against the shots a rule that ignores
the peak misclassifies (the bin's minority outcome). A threshold that does no better than that
says the outcome does not follow the peak there.</p>
{_table(by_distance) if by_distance else "<p>No wet impacts.</p>"}
<p>The block model's k by counting (wet shots; the k range whose boundary misclassifies the
fewest outcomes; no scatter model){realisations}:</p>
{_table(scans)}
<p>labkit's likelihood fit (probit, the same as its k from the shots) on the same wet shots with
each shot's theta_m its own layer's slip angle instead of its W's mean (what only a simulation
knows; alpha_peak as in the counting above): all of them, then each realisation
alone. Shots of a layer that never slipped have no angle and are left out (column "no
angle"). A k outside its own interval (the likelihood integrated over the scatter s) means the
two readings of the likelihood disagree: the block model's threshold describes those shots
poorly.</p>
{_table(own_fits) if own_fits else "<p>No wet impacts.</p>"}
<h3>Which part of the pulse: the peak or its time course?</h3>
{criteria_html}
{holds_html}
{_table(per_w)}
<p>Controls (the projectile placed at rest where an impact's starts, at the angle of impacts on
the same layer, from the same checkpoint: a control differs from them in the speed alone; the
largest excursion of its base record above its baseline is what the layer and the resting
projectile do without an impact):</p>
{_table(summary["controls"])}
{''.join(_img(p, c) for p, c in figs)}
</body></html>"""
    atomic_write_text(out / "index.html", page)
    return out / "index.html"
