"""The depth study's report: k from the shots against k from the attenuation law as the layer
deepens, the outcomes per depth, the cost of each depth.

Each depth of a ``wet_depth`` study (:func:`dem.wetlayer.campaign.run_campaign` with [[depth]] tables)
is a campaign folder of its own, read by ``labkit report`` as a lab's; this page reads each
depth's labkit ``k.json`` and ``shots.csv`` (files, not an import: ``DEPTH/labkit`` by
default), builds each depth's own campaign page beside it, and puts the depths side by side.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from labkit.model import collapse_margin  # noqa: E402

from ..files import atomic_write_text  # noqa: E402
from ..threads import cpu_model  # noqa: E402
from .campaign_report import (  # noqa: E402
    RHO,
    RHO_PEAK,
    _img,
    _save,
    _shots,
    _table,
    k_scan,
    lab_alphas,
    motion_time_course,
    outcome_by_distance,
    outcome_legend,
    slide_against_motion,
    write_campaign_report,
)

__all__ = ["write_depth_report", "depth_rows"]


def _layer_slips(campaign: Path) -> dict:
    out = {}
    for p in sorted((campaign / "dem" / "layers").glob("*/tilt.json")):
        m = json.loads(p.read_text())
        out[(m["W"], m["seed"])] = m["theta_slip_deg"] if m["slipped"] else None
    return out


def _k_json(labkit_dir: Path) -> dict | None:
    p = labkit_dir / "k.json"
    return json.loads(p.read_text()) if p.exists() else None


def depth_rows(study_dir, labkit_root=None) -> list[dict]:
    """One record per depth of a study folder: its layers, shots, labkit's k from the shots
    and k from the law (None where labkit has not read that depth), the outcomes and the
    cost. ``study_dir``: the folder ``dem campaign --preset wet_depth`` wrote; labkit's
    reading of a depth is ``labkit_root/DEPTH/labkit`` where that exists, else
    ``study_dir/DEPTH/labkit``."""
    study = Path(study_dir)
    meta = json.loads((study / "depth_study.json").read_text())
    rows = []
    for r in meta["depths"]:
        sub = study / r["folder"]
        lab_dir = sub / "labkit"
        if labkit_root is not None and (Path(labkit_root) / r["folder"] / "labkit").exists():
            lab_dir = Path(labkit_root) / r["folder"] / "labkit"
        kj = _k_json(lab_dir)
        lab = lab_alphas(lab_dir) if kj is not None else {}
        slips = _layer_slips(sub)
        shots = _shots(sub)
        impacts = [s for s in shots if s["speed_mps"] > 0]
        controls = [s for s in shots if s["speed_mps"] == 0]
        for s in impacts:
            s["alpha_lab_mps2"] = lab.get(s["run_id"], {}).get("alpha_peak_mps2")
        # shots whose layer failed on its own there: a control at that angle collapsed too
        alone = {(c["W"], c["seed"], c["theta_deg"]) for c in controls
                 if c["outcome"] == "collapse"}
        helped = [s for s in impacts if (s["W"], s["seed"], s["theta_deg"]) in alone]
        ks = (kj or {}).get("k_shots") or {}
        ka = ((kj or {}).get("k_attenuation") or {}).get("linear") or {}
        thick = [lay["thickness_d"] for lay in r["layers"]]
        theta = [t for t in (lay.get("theta_slip_deg") for lay in r["layers"]
                             if lay.get("slipped")) if t is not None]
        rows.append({
            "folder": r["folder"], "thickness_nominal_d": r["thickness_nominal_d"],
            "thickness_d": float(np.mean(thick)), "footprint_d": (r["layer"]["length_d"],
                                                                  r["layer"]["width_d"]),
            "bond": r["layer"].get("bond"), "grains": [lay["grains"] for lay in r["layers"]],
            "modes": sorted({lay.get("mode") for lay in r["layers"] if lay.get("slipped")}),
            "theta_m_deg": theta, "impacts": impacts, "controls": controls,
            "slip_of": (lambda s, slips=slips: slips.get((s["W"], s["seed"]))),
            "labkit": kj is not None, "labkit_dir": lab_dir, "read_by_labkit": len(lab),
            "k_law": ka.get("k"), "k_law_err": ka.get("k_err"), "z_tilde": ka.get("z_tilde"),
            "k_shots": ks.get("k"), "k_shots_median": ks.get("k_median"),
            # a one-sided bound ("k < k_high": the shots allow k -> 0) has no lower end
            "k_low": None if ks.get("bound") == "upper" else ks.get("k_low"),
            "k_high": ks.get("k_high"), "k_status": ks.get("status"),
            "k_message": ks.get("message"), "k_n": ks.get("n"), "k_n_collapse": ks.get("n_collapse"),
            "controls_collapsed": sum(c["outcome"] == "collapse" for c in controls),
            "helped": len(helped),
            "counting": k_scan([s for s in impacts if s not in helped],
                               lambda s, slips=slips: slips.get((s["W"], s["seed"])),
                               alpha_key="alpha_lab_mps2") if kj is not None else {"n": 0},
            "wall_s": r["wall_s"], "task_wall_s": r["task_wall_s"], "failed": r["failed"]})
    return rows


def _once(ax, label: str) -> str | None:
    """``label`` for the first artist that carries it on ``ax``, None after (one legend entry)."""
    return None if label in ax.get_legend_handles_labels()[1] else label


def _fig_k_depth(rows, out: Path) -> Path:
    """k from the law and k from the shots (68 % intervals) against the layer's depth."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for r in rows:
        z = r["z_tilde"] or r["thickness_d"]
        if r["k_law"]:
            ax.errorbar(z, r["k_law"], yerr=r["k_law_err"], fmt="s", color="k", ms=6, capsize=3,
                        label=_once(ax, "k from the paper's law (1 sd)"))
        k = r["k_shots"] if r["k_shots"] is not None else r["k_shots_median"]
        lo, hi = r["k_low"], r["k_high"]
        if k is None and lo is None and hi is None:
            continue
        zs = z * 1.04
        if lo is not None and hi is not None:
            ax.plot([zs, zs], [lo, hi], color="C3", lw=2.5, solid_capstyle="butt",
                    label=_once(ax, "k from the shots: labkit's 68 % interval"))
        elif lo is not None or hi is not None:  # one-sided: a bound, drawn as an arrow
            b = lo if lo is not None else hi
            tip = b * (3 if lo is not None else 1 / 3)
            ax.annotate("", xy=(zs, tip), xytext=(zs, b),
                        arrowprops=dict(arrowstyle="->", color="C3", lw=1.5))
            ax.plot([zs], [b], "_", color="C3", ms=12, mew=2.5,
                    label=_once(ax, "k from the shots: a one-sided 68 % bound (arrow)"))
            ax.plot([zs], [tip], alpha=0)  # (the arrow's tip inside the axes)
        if r["k_shots"] is not None:  # (none where the outcomes are separated: a bound only)
            ax.plot(zs, r["k_shots"], "o", color="C3", mfc="white", ms=6,
                    label=_once(ax, "k from the shots: maximum likelihood"))
    ax.set(xscale="log", yscale="log", xlabel="layer thickness Z / d (measured) [-]",
           ylabel="k [-]")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    else:
        ax.text(0.5, 0.5, "no k yet: labkit has not read any depth", transform=ax.transAxes,
                ha="center", va="center")
    return _save(fig, out / "k_depth")


def _fig_outcomes(rows, out: Path) -> Path | None:
    """Per depth: each shot's k_law alpha_peak / a_c (labkit's peak; a_c with its layer's own
    slip angle) against its distance below that slip angle; the controls as lines."""
    use = [r for r in rows if r["k_law"] and any(s["alpha_lab_mps2"] for s in r["impacts"])]
    if not use:
        return None
    fig, axes = plt.subplots(1, len(use), figsize=(3.2 * len(use) + 1.6, 3.4), squeeze=False,
                             sharey=True)
    for ax, r in zip(axes[0], use, strict=True):
        for s in r["impacts"]:
            tm = r["slip_of"](s)
            if tm is None or s["alpha_lab_mps2"] is None:
                continue
            ratio = r["k_law"] * s["alpha_lab_mps2"] / float(collapse_margin(s["theta_deg"], tm))
            col = s["outcome"] == "collapse"
            ax.plot(ratio, tm - s["theta_deg"], "x" if col else "o", color="C3" if col else "C0",
                    mfc=None if col else "none", ms=5)
        for c in r["controls"]:
            tm = r["slip_of"](c)
            if tm is not None:
                ax.axhline(tm - c["theta_deg"], ls=":", lw=1,
                           color="C3" if c["outcome"] == "collapse" else "0.6")
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set(xscale="log", xlabel=r"$k_{law}\,\alpha_{peak} / a_c$",
               title=f"Z = {r['thickness_d']:.3g} d (k_law = {r['k_law']:.3g})")
        ax.title.set_fontsize(9)
    axes[0, 0].set_ylabel("distance below the layer's slip angle [deg]")
    outcome_legend(axes[0, -1], "block model with k_law")
    return _save(fig, out / "outcome_map_depth")


def _table_by_depth(table: list[dict]) -> str:
    """The per-depth records as a table with one column per depth and a row per quantity."""
    keys = [k for k in table[0] if k != "depth"]
    head = "<th></th>" + "".join(f"<th>{html.escape(str(r['depth']))}</th>" for r in table)

    def cell(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return html.escape("" if v is None else str(v))

    body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                   + "".join(f"<td>{cell(r.get(k))}</td>" for r in table) + "</tr>"
                   for k in keys)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v, spec=".3g", none="-"):
    return none if v is None else format(v, spec)


def _verdict(r) -> str:
    """Whether k from the shots is compatible with k from the law at this depth, in words."""
    if not r["labkit"]:
        return "labkit has not read this depth"
    if r["k_law"] is None:
        return "no k from the law"
    lo, hi = r["k_low"], r["k_high"]
    law_lo = r["k_law"] - 2 * (r["k_law_err"] or 0.0)
    law_hi = r["k_law"] + 2 * (r["k_law_err"] or 0.0)
    if lo is None and hi is None:
        return f"no interval from the shots ({r['k_message']})"
    if hi is not None and hi < law_lo:
        return (f"below the law: the shots' 68 % interval ends at {hi:.3g}, "
                f"{r['k_law'] / hi:.2g}x below k_law")
    if lo is not None and lo > law_hi:
        return f"above the law: the shots' 68 % interval starts at {lo:.3g}"
    return "compatible with the law (the shots' interval meets k_law +/- 2 sd)"


def _criteria_said(r) -> str:
    """Which criterion labkit's comparison prefers at this depth (its criteria.json)."""
    p = Path(r["labkit_dir"]) / "criteria.json"
    if not r["labkit"] or not p.exists():
        return "-"
    cj = json.loads(p.read_text())
    if cj.get("preferred") is None:
        return cj.get("verdict", "-")
    tied = (cj.get("selection") or {}).get("tied") or []
    name = "the inclination alone" if cj["preferred"] == "angle" else cj["preferred"]
    return (f"{name} preferred (the simplest no richer criterion rejects)"
            + (f"; {', '.join(tied)} not told apart from it" if tied else ""))


def _slide_said(r) -> str:
    """labkit's Newmark slide against the DEM layer's motion at this depth, best k."""
    sm = slide_against_motion(r["impacts"], r["labkit_dir"]) if r["labkit"] else None
    if sm is None or sm["best"] is None:
        return "-"
    b = sm["best"]
    return f"{b[RHO]:.2f} at k = {b['k']:.3g} ({b[RHO_PEAK]:.2f}), {sm['n']} shots"


def _time_course_said(study: Path, r) -> str:
    """How much of the layer's motion after a shot falls within the pulse's window."""
    tc = motion_time_course(study / r["folder"], r["impacts"])
    if tc is None:
        return "-"
    key = "within the pulse's window, median [% of the end's]"
    return "; ".join(f"{v['outcome']} {v[key]:.2g} % (half after "
                     f"{v['half of it reached after, median [windows]']:.3g} windows)"
                     for v in tc["summary"])


def write_depth_report(study_dir, report_dir) -> Path:
    """``index.html`` of a depth study, with each depth's campaign page in ``report_dir/DEPTH``
    (labkit's reading of that depth where ``study_dir/DEPTH/labkit`` holds it)."""
    study = Path(study_dir)
    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = json.loads((study / "depth_study.json").read_text())
    rows = depth_rows(study, out)
    for r in rows:
        write_campaign_report(study / r["folder"], out / r["folder"],
                              r["labkit_dir"] if r["labkit"] else None)
    table = []
    for r in rows:
        th = r["theta_m_deg"]
        table.append({
            "depth": r["folder"],
            "thickness Z / d (measured)": r["thickness_d"],
            "footprint [d]": f"{r['footprint_d'][0]:g} x {r['footprint_d'][1]:g}",
            "Bond number": r["bond"], "grains per layer": ", ".join(map(str, r["grains"])),
            "theta_m [deg]": (f"{np.mean(th):.1f} +/- {np.std(th, ddof=1):.1f} (sd, "
                              f"{len(th)} layers)" if len(th) > 1 else
                              f"{th[0]:.1f} (one layer, no spread)" if th else "none slipped"),
            "slip mode": ", ".join(r["modes"]),
            "impacts (collapses)": f"{len(r['impacts'])} "
                                   f"({sum(s['outcome'] == 'collapse' for s in r['impacts'])})",
            "read by labkit": r["read_by_labkit"] if r["labkit"] else "not read",
            "k from the law (1 sd)": (f"{r['k_law']:.3g} +/- {r['k_law_err']:.2g}"
                                      if r["k_law"] else "-"),
            "k from the shots, ML": (_fmt(r["k_shots"]) if r["k_shots"] is not None else
                                     "none: the outcomes are separated (a bound)"
                                     if r["k_status"] == "separated" else "-"),
            "68 % interval": (f"{_fmt(r['k_low'], none='no lower bound')} to "
                              f"{_fmt(r['k_high'], none='no upper bound')}"
                              if r["labkit"] else "-"),
            "shots fitted (collapses)": (f"{r['k_n']} ({r['k_n_collapse']})"
                                         if r["k_n"] is not None else "-"),
            "against the law": _verdict(r),
            "controls collapsed": f"{r['controls_collapsed']} of {len(r['controls'])}",
            "counting k without the shots whose control collapsed": (
                f"{r['counting']['k_low']:.3g}-{r['counting']['k_high']:.3g} "
                f"({r['counting']['misclassified']} of {r['counting']['n']} misclassified; "
                f"{r['helped']} left out)" if r["counting"].get("n") else "-"),
            "criteria (labkit, AIC)": _criteria_said(r),
            "slide against the layer's motion (rank correlation; the peak's excess)":
                _slide_said(r),
            "the layer's motion within the pulse's window (median share of the shot's)":
                _time_course_said(study, r),
            "wall time [s]": r["wall_s"], "core time of its tasks [s]": r["task_wall_s"],
        })
    by_dist = []
    for r in rows:
        wet = [s for s in r["impacts"] if s["W"] > 0]
        for row in outcome_by_distance(wet, r["slip_of"], lambda s: s.get("alpha_lab_mps2")):
            by_dist.append({"depth": r["folder"], **row})
    figs = [(_fig_k_depth(rows, out),
             "k against the layer's depth: from the paper's attenuation law for each depth's "
             "layer and base (black, 1 sd), and from that depth's shots as labkit fits them "
             "(red: the maximum-likelihood k, open, and its 68 % interval; an arrow where the "
             "interval has one side only).")]
    f = _fig_outcomes(rows, out)
    if f:
        figs.append((f, "The block model tested shot by shot at each depth: k_law alpha_peak / "
                        "a_c (labkit's alpha_peak; a_c at the shot's angle with its layer's own "
                        "slip angle; right of 1 the model predicts collapse) against the "
                        "distance below that slip angle; dotted: the controls."))
    unread = [r["folder"] for r in rows if not r["labkit"]]
    notes = []
    if unread:
        notes.append("labkit has not read " + ", ".join(unread) + ": run "
                     + "; ".join(f"<code>labkit report {html.escape(str(study / d))} --out "
                                 f"{html.escape(str(study / d / 'labkit'))}</code>"
                                 for d in unread) + ", then this report again.")
    if meta.get("failed"):
        notes.append(f"{len(meta['failed'])} task(s) failed: "
                     + html.escape("; ".join(f["task"] for f in meta["failed"])))
    if meta.get("smoke_test"):
        notes.append("A smoke-test preset: small layers and a few shots check the pipeline; "
                     "too few for k.")
    laws = [r["k_law"] for r in rows if r["k_law"]]
    if len(laws) > 1:
        notes.append(
            f"k from the law is {min(laws):.3g}-{max(laws):.3g} at every depth here: each "
            "footprint grows with the profile's width at its base, so the profile's mean over "
            "the base hardly changes (k falls with depth only on a base of fixed size; the "
            "lab's is small because its base, 245 x 370 grains, is three times wider than its "
            "profile needs at 70 grains: dem.wetlayer.layer.footprint_for_depth gives 80).")
    links = " &middot; ".join(f"<a href='{r['folder']}/index.html'>{r['folder']}</a>"
                              for r in rows)
    page = f"""<!DOCTYPE html><html><head><meta charset='utf-8'>
<title>Depth study: k from the shots against k from the law</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;font-size:0.82em;margin:0.6em 0;display:block;overflow-x:auto}}
td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}figure{{margin:1em 0}}
img{{max-width:100%}}figcaption{{font-size:0.85em;color:#333}}</style></head><body>
<h1>Depth study: does k from the shots follow k from the law?</h1>
<p>Layers of {', '.join(f"{r['thickness_nominal_d']:g}" for r in rows)} grains at
W = {', '.join(sorted({f"{s['W']:g}" for r in rows for s in r['impacts']}))}, each depth a
campaign of its own read by labkit as a lab's ({links}). Each depth's footprint is where the
paper's attenuation profile at the base falls to 20 % of its axis value, and its Bond number
is the Mohr-Coulomb slab's that keeps theta_m near the paper's 68.4 deg (the preset says how).
Study wall time {meta['wall_s']:.0f} s on {html.escape(cpu_model())}.</p>
{''.join(f'<p><b>Note:</b> {n}</p>' for n in notes)}
<h2>The two k per depth</h2>
{_table_by_depth(table)}
{''.join(_img(p, c) for p, c in figs)}
<h2>At a fixed distance to the slip angle, does the outcome follow the peak?</h2>
<p>Per depth and band of distance below each layer's own slip angle: labkit's alpha_peak of
each outcome, and the best single threshold on it against a rule that ignores it.</p>
{_table(by_dist)}
</body></html>"""
    atomic_write_text(out / "index.html", page)
    return out / "index.html"
