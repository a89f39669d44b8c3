"""The paper's figures from tables (never from files): matplotlib, Agg backend.

- :func:`theta_w_diagram`: Fig. 2a of the paper's phase diagram in theta-W space;
- :func:`alpha_theta_diagram`: alpha_peak against theta with the block-model boundaries;
- :func:`waveform_figure`: example waveforms with baseline window, onset and peak marked.
"""

from __future__ import annotations

import hashlib
import io
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from PIL import Image  # noqa: E402  (matplotlib's own dependency)

from .atomic import atomic_path  # noqa: E402
from .constants import STANDARD_GRAVITY_MPS2  # noqa: E402
from .model import collapse_boundary, collapse_margin  # noqa: E402

__all__ = ["theta_w_diagram", "alpha_theta_diagram", "waveform_figure", "save_figure",
           "shot_figures", "criteria_figure", "CLASS_STYLE"]

#: Marker style of each class of condition / shot.
CLASS_STYLE = {
    "crater": dict(marker="o", facecolors="none", edgecolors="tab:blue", label="crater"),
    "collapse": dict(marker="x", color="tab:red", label="collapse"),
    "coexistence": dict(marker="^", facecolors="none", edgecolors="tab:purple",
                        label="coexistence"),
}


#: Colours of a report's PNG figures: line plots and markers need no more, and a palette
#: PNG is a third of the size of a full-colour one (the page embeds them: 730 -> ~270 kB for
#: the example's four figures).
PNG_COLOURS = 128


def save_figure(fig, stem) -> list[Path]:
    """Save ``fig`` as ``stem.png`` (150 dpi, a palette of PNG_COLOURS) and ``stem.svg`` (the
    full vector figure), atomically; close it."""
    stem = Path(stem)
    paths = []
    for ext in ("png", "svg"):
        p = stem.with_suffix(f".{ext}")
        with atomic_path(p) as tmp:
            if ext == "png":
                buf = io.BytesIO()
                fig.savefig(buf, dpi=150, bbox_inches="tight", format="png")
                buf.seek(0)
                Image.open(buf).convert("RGB").quantize(
                    colors=PNG_COLOURS, method=Image.Quantize.MEDIANCUT).save(
                    tmp, format="PNG", optimize=True)
            else:
                fig.savefig(tmp, bbox_inches="tight", format=ext)
        paths.append(p)
    plt.close(fig)
    return paths


def theta_w_diagram(conditions: pd.DataFrame, theta_m_tbl: pd.DataFrame, ax=None):
    """Phase diagram in theta-W space (paper, Fig. 2a).

    Parameters
    ----------
    conditions : DataFrame
        One row per (W, theta_deg) with ``class`` (crater / collapse / coexistence) and
        ``n_shots``; marker area grows with the number of shots.
    theta_m_tbl : DataFrame
        From :func:`labkit.model.theta_m_table`: mean and standard error per W.
    """
    fig, ax = (ax.figure, ax) if ax is not None else plt.subplots(figsize=(6.4, 4.8))
    for cls, style in CLASS_STYLE.items():
        sel = conditions[conditions["class"] == cls]
        if len(sel):
            ax.scatter(sel["W"], sel["theta_deg"], s=25 + 25 * (sel["n_shots"] - 1),
                       linewidths=1.2, zorder=3, **style)
    if len(theta_m_tbl):
        # open diamonds under bars drawn on top: an error bar shorter than the marker stays
        # visible
        ax.plot(theta_m_tbl["W"], theta_m_tbl["theta_m_mean_deg"], "D", mfc="white", mec="k",
                ms=5, zorder=4, label=r"$\theta_m$ (mean $\pm$ s.e.)")
        ax.errorbar(theta_m_tbl["W"], theta_m_tbl["theta_m_mean_deg"],
                    yerr=theta_m_tbl["theta_m_sem_deg"].fillna(0), fmt="none", ecolor="k",
                    elinewidth=1.4, capsize=4, capthick=1.4, zorder=5)
    ax.set_xlabel("water content W [-]")
    ax.set_ylabel(r"inclination $\theta$ [deg]")
    ys = list(conditions["theta_deg"]) + list(theta_m_tbl["theta_m_mean_deg"])
    if ys:
        pad = max(3.0, 0.05 * (max(ys) - min(ys)))
        ax.set_ylim(max(0.0, min(ys) - pad), min(90.0, max(ys) + pad))
    xs = list(conditions["W"]) + list(theta_m_tbl["W"])
    if xs:
        span = max(xs) - min(xs) or max(abs(max(xs)), 1e-3)
        ax.set_xlim(min(xs) - 0.05 * span, max(xs) + 0.05 * span)
    ax.set_title(r"Outcomes in $\theta$-W space (marker size: shots per condition)")
    # outside the axes: never over a condition's marker
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _alpha_theta_panel(ax, shots, theta_m_deg, k_att, k_shots, g, th_range, amax, legend):
    for cls in ("crater", "collapse"):
        sel = shots[shots["outcome"] == cls]
        if len(sel):
            ax.scatter(sel["theta_deg"], sel["alpha_peak_mps2"], s=28, linewidths=1.2,
                       zorder=3, **CLASS_STYLE[cls])
    th = np.linspace(max(th_range[0], 0.0), th_range[1], 800)  # (the axis starts below 0)
    ax.plot(th, collapse_boundary(th, theta_m_deg, 1.0, g), "k-", lw=1.2, label="boundary, k = 1")
    if k_att is not None:
        ax.plot(th, collapse_boundary(th, theta_m_deg, k_att.k, g), "r-", lw=1.5,
                label=f"k from attenuation = {k_att.k:.3f} ({k_att.method})")
        lo = collapse_boundary(th, theta_m_deg, max(k_att.k_high, 1e-12), g)
        hi = collapse_boundary(th, theta_m_deg, max(k_att.k_low, 1e-12), g)
        ax.fill_between(th, lo, hi, color="r", alpha=0.12, lw=0,
                        label=f"68 % band [{k_att.k_low:.3f}, {k_att.k_high:.3f}]")
        ax.plot(th, lo, "r:", lw=1)
        ax.plot(th, hi, "r:", lw=1)
    if k_shots is not None and k_shots.status == "fit" and np.isfinite(k_shots.k):
        ax.plot(th, collapse_boundary(th, theta_m_deg, k_shots.k, g), "b--", lw=1.5,
                label=f"k fitted from shots = {k_shots.k:.3f}")
    elif k_shots is not None and k_shots.is_bound:
        # a bound is drawn as the region it allows, hatched, never as a line
        lo_k, hi_k = k_shots.k_low, k_shots.k_high
        lo_k = lo_k if np.isfinite(lo_k) and lo_k > 0 else None
        hi_k = hi_k if np.isfinite(hi_k) else None
        top = collapse_boundary(th, theta_m_deg, lo_k, g) if lo_k else np.full_like(th, amax)
        bot = collapse_boundary(th, theta_m_deg, hi_k, g) if hi_k else np.zeros_like(th)
        what = (f"{k_shots.k_low:.3f} < k < {k_shots.k_high:.3f}" if lo_k and hi_k else
                f"k < {k_shots.k_high:.3f}" if hi_k else f"k > {k_shots.k_low:.3f}")
        ax.fill_between(th, bot, top, facecolor="none", edgecolor="tab:blue", hatch="///",
                        lw=0, alpha=0.6, label=f"shots bound {what} ({k_shots.level:.0%}; "
                        "not a fit)")
    ax.axvline(theta_m_deg, color="k", ls="--", lw=1, label=rf"$\theta_m$ = {theta_m_deg:.1f} deg")
    ax.set_xlim(*th_range)
    ax.set_ylim(-0.025 * amax, amax)  # (a shot at alpha ~ 0 is not cut by the axis)
    ax.set_xlabel(r"inclination $\theta$ [deg]")
    ax.set_ylabel(r"$\alpha_{peak}$ [m/s$^2$]")
    ax.grid(alpha=0.3)
    if legend:  # below the axes: never over a shot's marker
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=2, fontsize=7)


def alpha_theta_diagram(shots: pd.DataFrame, theta_m_deg: float, *, k_att=None, k_shots=None,
                        g: float = STANDARD_GRAVITY_MPS2, w_range=None, zoom_deg: float = 6.0):
    """alpha_peak against theta with the block-model boundaries (paper, Fig. 2c).

    Two panels: every shot of the W range, and a zoom on the last ``zoom_deg`` degrees below
    theta_m, where the boundaries for k << 1 rise steeply and the outcomes change.

    Parameters
    ----------
    shots : DataFrame
        Columns theta_deg, alpha_peak_mps2, outcome (already restricted to the W range).
    theta_m_deg : float
        The plateau theta_m [deg], drawn as a vertical line and used in the boundaries.
    k_att : KEstimate, optional
        k from the attenuation law: boundary with its k_low..k_high band.
    k_shots : ShotFit, optional
        k fitted from the shots: boundary (dashed).
    g : float
        Gravitational acceleration [m/s2].
    w_range : (float, float), optional
        For the title.
    zoom_deg : float
        Width of the zoomed panel below theta_m [deg].
    """
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    amax = float(shots["alpha_peak_mps2"].max()) * 1.25 if len(shots) else 20.0
    tmin = float(shots["theta_deg"].min()) - 2 if len(shots) else 0.0
    _alpha_theta_panel(ax1, shots, theta_m_deg, k_att, k_shots, g,
                       (max(0.0, tmin) - 1.5, theta_m_deg + 1.5), amax, legend=True)
    _alpha_theta_panel(ax2, shots, theta_m_deg, k_att, k_shots, g,
                       (theta_m_deg - zoom_deg, theta_m_deg + 0.5), amax, legend=False)
    ax2.set_title(rf"zoom: the last {zoom_deg:g} deg below $\theta_m$", fontsize=9)
    if w_range is not None:
        ax1.set_title(rf"Block model, {w_range[0]:g} $\leq$ W $\leq$ {w_range[1]:g}")
    fig.tight_layout()
    return fig


def waveform_figure(examples: list, max_panels: int = 4, window_ms: tuple = (-3.0, 12.0)):
    """Example shots (paper, Fig. 2b): acceleration against time from the onset.

    Parameters
    ----------
    examples : list of (run_id, Trace, PeakResult, outcome)
        Traces in m/s2 with their reduction.
    max_panels : int
        At most this many panels.
    window_ms : (float, float)
        Time window around the onset [ms].
    """
    if not examples:  # an empty frame would look like a record with nothing in it
        raise ValueError("waveform_figure: no example shots to draw (labkit.campaign"
                         ".ingest_campaign keeps them with keep_examples > 0)")
    examples = examples[:max_panels]
    n = len(examples)
    ncol = 2 if n > 1 else 1
    nrow = (n + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.5 * ncol, 2.6 * nrow), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, (rid, tr, res, outcome) in zip(axes.flat, examples, strict=False):
        t0 = float(tr.stats.get("labkit", {}).get("time_origin_s", 0.0) or 0.0)
        t = t0 + np.arange(tr.stats.npts) / tr.stats.sampling_rate
        rel_ms = (t - res.onset_s) * 1e3
        m = (rel_ms >= window_ms[0]) & (rel_ms <= window_ms[1])
        ax.plot(rel_ms[m], tr.data[m], "k-", lw=0.7)
        b0, b1 = ((np.array(res.baseline_window_s) - res.onset_s) * 1e3)
        ax.axvspan(max(b0, window_ms[0]), b1, color="tab:green", alpha=0.2,
                   label="baseline window")
        ax.axvline(0.0, color="tab:orange", lw=1, label="onset")
        ax.axhline(res.baseline_mps2, color="tab:green", lw=0.8, ls="--")
        ax.plot([(res.t_peak_s - res.onset_s) * 1e3],
                [res.baseline_mps2 + res.polarity * res.alpha_peak_mps2], "rv", ms=7,
                label=rf"$\alpha_{{peak}}$ = {res.alpha_peak_mps2:.2f} m/s$^2$")
        ax.set_ylabel(r"$\alpha$ [m/s$^2$]")
        ax.set_title(f"{rid} ({outcome}), SNR {res.snr:.0f}"
                     + (f", flags: {', '.join(res.flags)}" if res.flags else ""), fontsize=9)
        ax.legend(loc="lower right", fontsize=7)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time from the onset [ms]")
    fig.tight_layout()
    return fig


#: A run_id that is already a safe file name keeps it (letters, digits, '.', '_', '-'; not
#: starting with '.'; at most this many characters).
SAFE_NAME_MAX = 100
_SAFE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")


def case_clashes(run_ids) -> frozenset:
    """The run_ids (case-folded) that another run_id equals but for case (``S01``, ``s01``):
    one file name on a case-insensitive file system (macOS, Windows), so
    :func:`shot_file_name` gives each of them a hashed name."""
    seen: dict = {}
    for rid in run_ids:
        seen.setdefault(str(rid).casefold(), set()).add(str(rid))
    return frozenset(k for k, v in seen.items() if len(v) > 1)


def shot_file_name(run_id, suffix: str = ".png", clashes=frozenset()) -> str:
    """The file name of a shot's per-shot file: the run_id itself where it is a safe name
    (letters, digits, '.', '_', '-', not starting with '.', at most :data:`SAFE_NAME_MAX`
    characters), else its safe characters (at most 40) and 10 hex digits of its SHA-1, so
    that nothing a run sheet names can leave the report's folder, make a name too long for
    the file system, or break a link; the page links each run_id to its file. A run_id in
    ``clashes`` (:func:`case_clashes`: another differs from it only in case) gets the hashed
    name too, so that no two shots share a file where case does not count."""
    rid = str(run_id)
    if len(rid) <= SAFE_NAME_MAX and _SAFE.fullmatch(rid) and rid.casefold() not in clashes:
        return rid + suffix
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", rid).lstrip("._")[:40] or "shot"
    return f"{slug}-{hashlib.sha1(rid.encode('utf-8')).hexdigest()[:10]}{suffix}"


def shot_figures(shots, out_dir, window_ms: tuple = (-3.0, 12.0), dpi: int = 80,
                 clashes=frozenset()) -> dict:
    """One small PNG per shot, for checking every shot by eye: the record around its onset
    with the baseline window (green), the onset (orange) and alpha_peak (red triangle).

    Parameters
    ----------
    shots : iterable of (run_id, Trace, PeakResult, outcome)
    out_dir : path
        Folder for ``RUN_ID.png`` (written atomically).
    window_ms : (float, float)
        Window around the onset [ms].
    dpi : int
        Resolution (80: a 320 x 176 pixel picture, ~4 kB in 16 colours).
    clashes : frozenset
        Run_ids that differ only in case from another of the campaign (:func:`case_clashes`
        of every run_id, not only of these shots).

    Returns
    -------
    dict
        run_id -> path written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(4.0, 2.2))
    fig.subplots_adjust(left=0.17, right=0.97, bottom=0.2, top=0.88)
    paths = {}
    for rid, tr, res, outcome in shots:
        ax.cla()
        t0 = float(tr.stats.get("labkit", {}).get("time_origin_s", 0.0) or 0.0)
        rel_ms = (t0 + np.arange(tr.stats.npts) / tr.stats.sampling_rate - res.onset_s) * 1e3
        m = (rel_ms >= window_ms[0]) & (rel_ms <= window_ms[1])
        ax.plot(rel_ms[m], tr.data[m], "k-", lw=0.6)
        b0, b1 = (np.array(res.baseline_window_s) - res.onset_s) * 1e3
        ax.axvspan(max(b0, window_ms[0]), b1, color="tab:green", alpha=0.25)
        ax.axvline(0.0, color="tab:orange", lw=0.8)
        ax.plot([(res.t_peak_s - res.onset_s) * 1e3],
                [res.baseline_mps2 + res.polarity * res.alpha_peak_mps2], "rv", ms=5)
        flags = f" [{', '.join(res.flags)}]" if res.flags else ""
        ax.set_title(rf"{rid}, {outcome}: $\alpha_{{peak}}$ = {res.alpha_peak_mps2:.3g} "
                     rf"m/s$^2${flags}", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("ms from onset", fontsize=6, labelpad=1)
        ax.set_ylabel("a [m/s$^2$]", fontsize=6, labelpad=1)
        p = out / shot_file_name(rid, clashes=clashes)
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format="png")
        buf.seek(0)
        # 16 colours are all a line plot has: a third of the bytes (~3 kB a shot)
        small = Image.open(buf).convert("RGB").quantize(colors=16)
        with atomic_path(p) as tmp:
            small.save(tmp, format="PNG", optimize=True)
        paths[rid] = p
    plt.close(fig)
    return paths


def criteria_figure(shots: pd.DataFrame, slides_m, theta_m_deg: float, k_peak: float,
                    k_newmark: float, d_c_m: float, g: float):
    """alpha_peak-theta with the peak criterion's boundary beside the Newmark slide D-theta
    with its threshold D_c (issue 24). Shots that do not slide (D = 0) are drawn on the
    lower edge's band, said in the axis label."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    th = shots["theta_deg"].to_numpy()
    a = shots["alpha_peak_mps2"].to_numpy()
    d = np.asarray(slides_m, float)
    coll = (shots["outcome"] == "collapse").to_numpy()
    pos = d[(d > 0) & np.isfinite(d)]
    top = float(pos.max()) * 3 if pos.size else 1.0
    d = np.where(np.isinf(d), top, d)  # a_c <= 0: slides with no impact, drawn at the top
    floor = (pos.min() / 10 if pos.size else (d_c_m / 100 if d_c_m > 0 else 1e-12))
    for sel, style in ((~coll, CLASS_STYLE["crater"]), (coll, CLASS_STYLE["collapse"])):
        ax1.scatter(th[sel], a[sel], s=22, **style)
        ax2.scatter(th[sel], np.where(d[sel] > 0, d[sel], floor), s=22, **style)
    lo = float(th.min()) - 1.5 if th.size else 0.0  # (no marker cut by the axis)
    grid = np.linspace(max(lo, 0.0), theta_m_deg - 1e-3, 200)
    if np.isfinite(k_peak) and k_peak > 0:
        ax1.plot(grid, collapse_margin(grid, theta_m_deg, g) / k_peak, "k-", lw=1,
                 label=f"peak boundary, k = {k_peak:.3g}")
    top = max(float(a.max()) * 1.15 if a.size else 1.0, 1e-3)
    ax1.set_ylim(-0.025 * top, top)  # (a shot at alpha ~ 0 is not cut by the axis)
    ax1.set_xlabel(r"$\theta$ [deg]")
    ax1.set_ylabel(r"$\alpha_{peak}$ [m/s$^2$]")
    ax1.set_title("peak criterion (the paper's)", fontsize=9)
    if np.isfinite(d_c_m) and d_c_m > floor * 2:
        ax2.axhline(d_c_m, color="k", lw=1, label=f"$D_c$ = {d_c_m:.3g} m")
    elif np.isfinite(d_c_m):  # said, not drawn off the axis
        ax2.plot([], [], " ", label=f"$D_c$ = {d_c_m:.2g} m (below the axis)")
    ax2.axhspan(floor / 2, floor * 2, color="0.9", zorder=0)
    ax2.set_yscale("log")
    ax2.set_ylim(floor / 2, max(top * 1.5, floor * 10))
    ax2.set_xlabel(r"$\theta$ [deg]")
    ax2.set_ylabel("Newmark slide D [m] (grey band: D = 0)")
    ax2.set_title(f"sliding block, k = {k_newmark:.3g}", fontsize=9)
    for ax in (ax1, ax2):
        ax.set_xlim(lo, theta_m_deg + 0.5)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=7,
                  frameon=False)
    return fig


def angle_figure(below_deg, collapse, delta_deg: float, s_deg: float, level_text: str = ""):
    """The inclination alone (issue 35): each shot's outcome against its distance below its
    own theta_m, theta_m - theta [deg] (collapses at 1, craters at 0, spread a little so that
    repeats show), the fraction that collapsed in bins of 0.5 deg, and the fitted
    P(collapse) = Phi((delta - (theta_m - theta)) / s)."""
    from scipy import special

    x = np.asarray(below_deg, float)
    y = np.asarray(collapse, bool)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), constrained_layout=True)
    rng = np.random.default_rng(0)  # a fixed spread, the same figure every time
    jit = rng.uniform(-0.03, 0.03, x.size)
    ax.scatter(x[~y], 0.0 + jit[~y], s=18, **CLASS_STYLE["crater"])
    ax.scatter(x[y], 1.0 + jit[y], s=18, **CLASS_STYLE["collapse"])
    if x.size:
        edges = np.arange(np.floor(x.min() * 2) / 2, x.max() + 0.5, 0.5)
        idx = np.digitize(x, edges)
        mids, frac = [], []
        for i in np.unique(idx):
            sel = idx == i
            if sel.sum() >= 2:
                mids.append(float(x[sel].mean()))
                frac.append(float(y[sel].mean()))
        ax.plot(mids, frac, "s", color="0.4", ms=5, label="fraction collapsed (0.5 deg bins)")
        grid = np.linspace(min(x.min(), 0.0) - 0.2, x.max() + 0.2, 300)
        if np.isfinite(delta_deg) and s_deg > 0:
            ax.plot(grid, special.ndtr((delta_deg - grid) / s_deg), "k-", lw=1.2,
                    label=f"angle: delta = {delta_deg:.3g} deg, s = {s_deg:.2g} deg"
                    + (f" ({level_text})" if level_text else ""))
    ax.set_xlabel(r"distance below the shot's own $\theta_m$, $\theta_m - \theta$ [deg]")
    ax.set_ylabel("collapse (1) or crater (0)")
    ax.set_ylim(-0.1, 1.1)
    ax.set_title("the inclination alone, whatever the pulse", fontsize=9)
    ax.legend(loc="upper right", fontsize=7, frameon=False)
    return fig
