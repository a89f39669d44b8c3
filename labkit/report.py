"""The HTML report of a campaign: both phase diagrams, example waveforms, tables, provenance.

``write_report`` writes into one folder (atomically, file by file):
``index.html`` (the figures embedded as PNG), the figures as PNG and SVG, ``shots/RUN_ID.png`` (a safe name for a run_id that is not one: labkit.figures.shot_file_name)
(one small plot per shot, linked from the per-shot table), ``k.json``, and the tables as CSV
(shots, manifest, theta_m per W, conditions, k budget).
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import os
import platform
import shutil
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pandas as pd

from . import __version__
from .analysis import Analysis, bound_text, json_safe, k_shots_text, prior_text, separating_at
from .atomic import atomic_write_text
from .figures import (
    alpha_theta_diagram,
    angle_figure,
    case_clashes,
    criteria_figure,
    save_figure,
    shot_figures,
    shot_file_name,
    theta_w_diagram,
    waveform_figure,
)
from .model.criteria import K_MAX
from .reduce import FLAG_DESCRIPTIONS

__all__ = ["write_report", "k_summary", "versions"]


def versions() -> dict:
    """Versions of labkit and the libraries that shape its numbers."""
    import lmfit
    import matplotlib
    import obspy
    import scipy
    import uncertainties

    return {"labkit": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pandas": pd.__version__, "obspy": obspy.__version__,
            "lmfit": lmfit.__version__, "uncertainties": uncertainties.__version__,
            "matplotlib": matplotlib.__version__}


def _clean(obj):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def k_summary(a: Analysis) -> dict:
    """The content of k.json."""
    return _clean({
        "k_attenuation": {"linear": a.k_linear.to_dict(), "montecarlo": a.k_mc.to_dict()},
        "k_shots": a.shot_fit.to_dict(),
        "theta_m_plateau": a.plateau,
        "w_range": list(a.w_range),
        "attenuation": a.law.to_dict(),
        "base": a.base.describe(),
        "paper": {"k": 0.034, "k_err": 0.013, "theta_m_plateau_deg": 68.4,
                  "note": "the paper's +/- 0.013 also folds in theta_m's uncertainty"},
    })


def _all_shots(ing):
    """(run_id, Trace, PeakResult, outcome) of every accepted shot, read and reduced again
    (the same parameters, so the same numbers as in shots.csv)."""
    from .campaign import _read_one
    from .reduce import reduce_trace

    root = ing.campaign.root
    for r in ing.shots.itertuples():
        _, tr = _read_one(root, r.waveform, ing.campaign.setup)
        yield r.run_id, tr, reduce_trace(tr, ing.params), r.outcome


def _figures_of(task):
    """One worker's share of the per-shot figures: (root, setup, params, rows, out_dir)."""
    from .campaign import _read_one
    from .reduce import reduce_trace

    root, setup, params, rows, out_dir, clashes = task

    def shots():
        for rid, wf, outcome in rows:
            _, tr = _read_one(root, wf, setup)
            yield rid, tr, reduce_trace(tr, params), outcome

    return len(shot_figures(shots(), out_dir, clashes=clashes))


def write_shot_figures(ing, out_dir, workers: int | None = None) -> int:
    """Every accepted shot's small figure into ``out_dir`` (labkit.figures.shot_figures), in
    ``workers`` processes (default: the machine's cores) for campaigns of
    labkit.campaign.PARALLEL_MIN_SHOTS shots or more, as ingest reduces them (measured on the
    2-core AMD EPYC, otherwise idle: 924 shots' figures in 83 s on one process, 42-44 s on
    two). Returns how many were drawn."""
    from .campaign import _n_workers
    from .pool import process_pool

    rows = [(r.run_id, r.waveform, r.outcome) for r in ing.shots.itertuples()]
    clashes = case_clashes(ing.shots["run_id"])
    n = _n_workers(workers, len(rows))
    if n <= 1:
        return len(shot_figures(_all_shots(ing), out_dir, clashes=clashes))
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    size = -(-len(rows) // (4 * n))  # a few chunks a worker: they finish together
    tasks = [(ing.campaign.root, ing.campaign.setup, ing.params, rows[i:i + size], out_dir,
              clashes) for i in range(0, len(rows), size)]
    with process_pool(n) as ex:  # (its workers end with this process)
        return sum(ex.map(_figures_of, tasks))


def _png_b64(fig_paths) -> str:
    png = next(p for p in fig_paths if p.suffix == ".png")
    return base64.b64encode(png.read_bytes()).decode("ascii")


def readable(x) -> str:
    """A number for reading: 4 significant digits, plain notation for everyday magnitudes
    (50000 -> '50000', 0.0339 -> '0.0339', 2.5e-07 -> '2.5e-07')."""
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "" if x is None or np.isnan(x) else ("inf" if x > 0 else "-inf")
    x = float(x)
    if x == int(x) and abs(x) < 1e7:
        return f"{int(x)}"
    if 1e-3 <= abs(x) < 1e6:
        return f"{x:.4g}" if abs(x) < 1e4 else f"{x:.0f}"
    return f"{x:.3g}"


#: Column headers on the page, in words with their units (the CSV files keep the names).
HEADERS = {
    "W": "W (water content) [-]", "theta_m_mean_deg": "theta_m, mean [deg]",
    "theta_m_std_deg": "theta_m, sd [deg]", "theta_m_sem_deg": "theta_m, standard error [deg]",
    "n": "measurements", "input": "input", "share_of_variance": "share of var(k)",
    "dk_dx": "dk/dx (per unit of the input, SI)", "k_err": "k error (1 sd)",
    "k_low": "k, interval low", "k_high": "k, interval high", "theta_deg": "theta [deg]",
    "n_shots": "shots", "n_collapse": "collapses", "snr": "SNR",
    "alpha_peak_mps2": "alpha_peak [m/s2]", "first_pulse_mps2": "first pulse's peak [m/s2]",
    "late_excursion_mps2": "late excursion [m/s2]", "run_id": "run_id", "waveform": "waveform",
    "flags": "flags", "line": "line of runs.csv", "status": "status", "reason": "reason",
    "kind": "kind", "file": "file", "sha256": "SHA-256",
}


def _table(df: pd.DataFrame) -> str:
    return df.rename(columns=HEADERS).to_html(index=False, escape=True, border=0, classes="t",
                                              float_format=readable, na_rep="")


def _rate(hz: float) -> str:
    """A sampling rate for reading: 50 kS/s, 100 S/s."""
    for f, unit in ((1e6, "MS/s"), (1e3, "kS/s"), (1.0, "S/s")):
        if hz >= f:
            return f"{hz / f:.4g} {unit}"
    return f"{hz:.3g} S/s"


def _csv(df: pd.DataFrame) -> str:
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.10g")
    return buf.getvalue()


_CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table.t{border-collapse:collapse;font-size:.85em;margin:.5em 0}
table.t th,table.t td{border:1px solid #ddd;padding:3px 8px;text-align:right}
table.t th{background:#f3f3f3} .fig{display:flex;flex-wrap:wrap;gap:1em}
.fig figure{margin:0;flex:1 1 440px} .fig img{width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#444} .warn{background:#fff6e0;border-left:4px solid #e0a000;padding:.4em .8em}
.ok{background:#eef8ee;border-left:4px solid #3a3;padding:.4em .8em} code{background:#f4f4f4;padding:0 3px}
.big{font-size:1.15em}
"""


def _bound_caption(fit) -> str:
    """Where the shots only bound k: what the hatched band is, and why it need not match the
    separating range the text gives (issue 25, item 4)."""
    if fit.status == "one_class":
        return (" The hatched band is the region of k the shots allow: they all have one "
                "outcome, so k is bounded on one side only.")
    if fit.status != "separated":
        return ""
    lo, hi = fit.k_separating
    return (f" The hatched band spans the {fit.level:.0%} bound on k, {readable(fit.k_low)} - "
            f"{readable(fit.k_high)}: the likelihood integrated over the threshold's scatter"
            + (" and over &theta;<sub>m</sub>'s uncertainty" if fit.interval_over_theta_m
               else "") + ". The separating range "
            f"{readable(lo)} - {readable(hi)} in the text is the k that classifies every shot "
            f"right {separating_at(fit, html=True)}, taken as exact; the two need not "
            "coincide.")


def _sheet_exclusions(manifest: pd.DataFrame) -> str:
    """The shots the run sheet's exclude column leaves out, with its reasons."""
    ex = manifest[manifest["status"] == "excluded"]
    if not len(ex):
        return ""
    return ("<h3>Excluded by the run sheet</h3><p>Shots whose runs.csv row gives a reason in "
            "its <code>exclude</code> column: listed here and in manifest.csv, left out of "
            "every diagram count and fit.</p>"
            + _table(ex[["run_id", "line", "input", "reason"]]))


def _in_fit(run_id, used, a: Analysis) -> str:
    """The shot table's 'in the k fit' cell: yes, or no with the reason."""
    if run_id in used:
        return "yes"
    if run_id in a.sheet_excluded:
        return html.escape(f"no: excluded: {a.sheet_excluded[run_id]}")
    if run_id in a.excluded:
        return html.escape("no: " + a.excluded[run_id])
    return "no"


#: Written last into a report's folder, when every file of it is in place: what the report
#: holds (``files``, relative paths), the command and the time. A folder without it holds an
#: incomplete report (one killed while its files were moved into place).
REPORT_MARKER = ".labkit-report.json"
#: Prefix of the hidden folder inside --out where a report is written before it is moved into
#: place (one left by a killed report is removed by the next).
STAGING_PREFIX = ".labkit-staging-"


@contextlib.contextmanager
def _folder_lock(out: Path):
    """Hold an exclusive lock on the folder ``out`` (``flock`` on the folder itself: released
    by the kernel when the process ends, however it ends); refuse when another process holds
    it."""
    from .errors import InputError

    try:
        import fcntl
    except ImportError:  # pragma: no cover - (Windows: no lock)
        yield
        return
    fd = os.open(out, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(out, "another labkit report is being written into this folder "
                             "now; two reports into one --out would mix their files: wait "
                             "for it to end, or choose another --out") from None
        yield
    finally:
        os.close(fd)


def _previous_files(out: Path) -> set[str]:
    """The files the last complete report in ``out`` wrote (its marker's list), and every
    per-shot figure in ``shots/`` (labkit's own folder)."""
    names = set()
    try:
        doc = json.loads((out / REPORT_MARKER).read_text("utf-8"))
        names = {str(n) for n in doc.get("files", []) if isinstance(n, str)}
    except (OSError, ValueError, AttributeError):
        pass
    names |= {f"shots/{p.name}" for p in (out / "shots").glob("*.png")}
    # never outside the folder, whatever a marker says
    return {n for n in names if not Path(n).is_absolute() and ".." not in Path(n).parts}


def write_report(a: Analysis, out_dir, *, title: str | None = None, command: str = "") -> dict:
    """Write the report of an analysis into ``out_dir``; return the paths written.

    The folder stays consistent: the report is written into a hidden folder inside
    ``out_dir`` (:data:`STAGING_PREFIX`), then its files are moved into place; the files of
    the previous report that this one does not write (per-shot figures of shots no longer
    accepted) are removed, and nothing else is; :data:`REPORT_MARKER` is written last (a
    folder without it holds an incomplete report). A second report into the same folder while
    one is being written is refused. An ``out_dir`` among the campaign's raw files is refused
    (:func:`labkit.campaign.check_out_dir`)."""
    from .atomic import fsync_dir
    from .campaign import check_out_dir

    out = check_out_dir(out_dir, a.ingest.campaign)
    out.mkdir(parents=True, exist_ok=True)
    with _folder_lock(out):
        for old in out.glob(STAGING_PREFIX + "*"):  # left by a killed report
            shutil.rmtree(old, ignore_errors=True)
        stage = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
        try:
            staged = _write_report_files(a, stage, title=title, command=command)
            written = sorted(p.relative_to(stage).as_posix() for p in stage.rglob("*")
                             if p.is_file())
            previous = _previous_files(out)
            # from here until the marker is written, the folder holds an incomplete report
            (out / REPORT_MARKER).unlink(missing_ok=True)
            for rel in written:
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / rel, out / rel)
            for rel in sorted(previous - set(written)):
                p = out / rel
                if p.is_file() or p.is_symlink():
                    p.unlink()
            for d in {(out / rel).parent for rel in written} | {out}:
                fsync_dir(d)
            atomic_write_text(out / REPORT_MARKER, json.dumps(
                {"complete": True, "files": written, "command": command,
                 "written_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")},
                indent=1) + "\n")
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    return {name: out / p.relative_to(stage) for name, p in staged.items()}


def _write_report_files(a: Analysis, out: Path, *, title: str | None = None,
                        command: str = "") -> dict:
    """Every file of the report, into the (empty, staging) folder ``out``."""
    ing = a.ingest
    setup = ing.campaign.setup
    g = setup.gravity_mps2
    paths = {}
    # figures
    f1 = save_figure(theta_w_diagram(a.conditions, a.theta_m_tbl), out / "phase_theta_W")
    kept = a.shots if a.shots is not None else ing.shots  # (less the run sheet's exclusions)
    plateau_shots = kept[(kept["W"] >= a.w_range[0] - 1e-12)
                         & (kept["W"] <= a.w_range[1] + 1e-12)]
    f2 = save_figure(alpha_theta_diagram(plateau_shots, a.plateau["mean_deg"], k_att=a.k_linear,
                                         k_shots=a.shot_fit, g=g, w_range=a.w_range),
                     out / "phase_alpha_theta")
    examples = [(rid, ex.trace, ex.result, ex.outcome) for rid, ex in ing.examples.items()]
    f3 = save_figure(waveform_figure(examples), out / "waveforms") if examples else None
    write_shot_figures(ing, out / "shots")
    crit_html, f4 = _criteria_section(a, out)
    # tables
    budget = pd.DataFrame([{"input": n, "share_of_variance": 0.0 if abs(v) < 1e-12 else v,
                            "dk_dx": a.k_linear.partials.get(n)}
                           for n, v in a.k_linear.budget.items()])
    k_table = pd.DataFrame([
        {"estimate": "attenuation law, linear propagation", "k": a.k_linear.k,
         "k_err": a.k_linear.k_err, "k_low": a.k_linear.k_low, "k_high": a.k_linear.k_high},
        {"estimate": f"attenuation law, Monte Carlo ({a.k_mc.n_draws} draws, median)",
         "k": a.k_mc.k, "k_err": a.k_mc.k_err, "k_low": a.k_mc.k_low, "k_high": a.k_mc.k_high},
        {"estimate": (f"fitted from {a.shot_fit.n} shots (maximum likelihood)"
                      if a.shot_fit.status == "fit" else
                      f"bounded by {a.shot_fit.n} shots ({a.shot_fit.status}: a bound, no "
                      "point value)"),
         "k": a.shot_fit.k if a.shot_fit.status == "fit" else "bound",
         "k_err": a.shot_fit.k_err if a.shot_fit.status == "fit" else "",
         "k_low": a.shot_fit.k_low, "k_high": a.shot_fit.k_high},
        {"estimate": "paper (Takizawa et al.)", "k": 0.034, "k_err": 0.013, "k_low": 0.021,
         "k_high": 0.047},
    ])
    manifest = ing.manifest.copy()
    for rid, why in a.excluded.items():  # accepted, and left out of the fit: said why
        m = (manifest["run_id"] == rid) & (manifest["kind"] == "waveform")
        manifest.loc[m, "reason"] = [f"{r}; " if r else "" for r in
                                     manifest.loc[m, "reason"].fillna("")]
        manifest.loc[m, "reason"] += f"left out of the k fit: {why}"
    tables = {"shots.csv": ing.shots, "manifest.csv": manifest,
              "theta_m_table.csv": a.theta_m_tbl, "conditions.csv": a.conditions,
              "k_budget.csv": budget, "k_table.csv": k_table}
    for name, df in tables.items():
        atomic_write_text(out / name, _csv(df))
        paths[name] = out / name
    summary = k_summary(a)
    summary["versions"] = versions()
    atomic_write_text(out / "k.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    paths["k.json"] = out / "k.json"

    rejected = ing.manifest[ing.manifest["status"] == "rejected"]
    used = set(a.fit_shots["run_id"])
    flagged = ing.shots[ing.shots["flags"].fillna("") != ""]
    fit = a.shot_fit
    fit_box = "ok" if fit.status == "fit" else "warn"
    fit_text = html.escape(k_shots_text(fit)) + "."
    if fit.status == "fit":
        fit_text += (f" Misclassified {fit.misclassification_rate:.1%} of {fit.n} shots; "
                     f"s = {readable(fit.s_mps2)} +/- {readable(fit.s_err_mps2)} m/s2.")
    fit_text += f" Interval: {html.escape(fit.interval_method)}."
    if (said := prior_text(fit, full=False)) is not None:
        fit_text += " " + html.escape(said)
    tm_said = (f"each shot's own &theta;<sub>m</sub> (their mean {fit.theta_m_deg:.2f} deg)"
               if fit.theta_m_per_shot else f"&theta;<sub>m</sub> = {fit.theta_m_deg:.2f} deg")
    tm_over = (" and over &theta;<sub>m</sub> (its standard error)"
               if fit.interval_over_theta_m else "")
    sens = (fit.prior_sensitivity or {}).get("alternatives") or []
    sens_html = ""
    if sens:
        base = fit.prior_sensitivity["default"]
        rows_s = [{"prior": base["prior"] + " (the one used)", "interval": bound_text(base, readable),
                   "moves by (of its width)": "-"}]
        rows_s += [{"prior": r["prior"], "interval": bound_text(r, readable),
                    "moves by (of its width)": f"{r['shift']:.2f}"} for r in sens]
        sens_html = ("<p>The interval under other priors (k.json: "
                     "<code>prior_sensitivity</code>):</p>" + _table(pd.DataFrame(rows_s)))
    agree = ""
    if fit.status == "fit" and np.isfinite(fit.k):
        d = abs(np.log(fit.k) - np.log(a.k_linear.k))
        sig = np.hypot(np.log(fit.k_high / fit.k), a.k_linear.k_err / a.k_linear.k)
        agree = (f"<p>Shots against attenuation law: |ln k_shots - ln k_att| = {d:.3f}, "
                 f"{d / sig:.1f} combined sigma.</p>")
    elif fit.is_bound:
        inside = fit.k_low <= a.k_linear.k <= fit.k_high
        agree = (f"<p>The attenuation law's k = {a.k_linear.k:.4f} lies "
                 f"{'inside' if inside else 'outside'} the {fit.level:.0%} bound from the "
                 "shots.</p>")
    cons = a.plateau.get("consistency", {})
    if cons.get("dof"):
        cons_text = (f"Plateau consistency ({a.w_range[0]:g} &le; W &le; {a.w_range[1]:g}, "
                     f"{cons['n_W_tested']} water contents): &chi;<sup>2</sup> = "
                     f"{cons['chi2']:.2f} for {cons['dof']} degrees of freedom, p = "
                     f"{cons['p']:.2g}; the largest deviation is {cons['max_dev_se']:.1f} "
                     f"standard errors (W = {cons['W_max_dev']:g}). "
                     + ("The per-W means agree with one plateau value." if cons["consistent"]
                        else "<b>The per-W means do not agree with one plateau value.</b>"))
    elif cons.get("n_W_no_spread"):
        cons_text = (f"Plateau consistency: not tested: {cons['n_W_no_spread']} water "
                     "content(s) in the range have repeated measurements that are all equal "
                     "(no spread, so no standard error to test the means against)"
                     + (f", {cons['n_W_tested']} with a spread" if cons["n_W_tested"] else "")
                     + (f", {cons['n_W_single']} with a single measurement"
                        if cons["n_W_single"] else "") + ".")
    else:
        cons_text = ("Plateau consistency: fewer than two water contents with repeated "
                     "measurements in the range; not tested.")
    clashes = case_clashes(ing.shots["run_id"])
    shot_rows = "".join(
        f"<tr><td><a href='shots/{quote(shot_file_name(r.run_id, clashes=clashes))}'>"
        f"{html.escape(str(r.run_id))}</a></td><td>{readable(r.W)}</td>"
        f"<td>{readable(r.theta_deg)}</td><td>{readable(r.speed_mps)}</td>"
        f"<td>{readable(r.alpha_peak_mps2)}</td>"
        f"<td>{html.escape(str(r.outcome))}</td><td>{readable(r.snr)}</td>"
        f"<td>{html.escape(str(r.flags or ''))}</td>"
        f"<td>{_in_fit(r.run_id, used, a)}</td></tr>"
        for r in ing.shots.itertuples())
    tm_rule = ("plateau mean (a nuisance parameter constrained by its standard error)"
               if a.theta_m_mode == "plateau" else
               "each shot's own &theta;<sub>m</sub> (runs.csv's theta_m_deg), taken as exact"
               if a.theta_m_mode == "shot" else
               "interpolated &theta;<sub>m</sub>(W) of each shot, taken as exact")
    shot_table = ("<table class='t'><tr><th>run_id (plot)</th><th>W</th><th>&theta; [deg]</th>"
                  "<th>V [m/s]</th><th>&alpha;<sub>peak</sub> [m/s&sup2;]</th><th>outcome</th><th>SNR</th>"
                  "<th>flags</th><th>in the k fit</th></tr>" + shot_rows + "</table>")
    notes = "".join(f"<p class='warn'>{html.escape(n)}</p>" for n in a.notes)
    hashes = pd.DataFrame([{"file": k, "sha256": v} for k, v in ing.campaign.hashes.items()])
    params = pd.DataFrame([{"parameter": k, "value": str(v)}
                           for k, v in vars(ing.params).items()])
    vers = pd.DataFrame([{"package": k, "version": v} for k, v in versions().items()])
    flag_rows = "".join(f"<li><code>{k}</code>: {html.escape(v)}</li>"
                        for k, v in FLAG_DESCRIPTIONS.items())
    setup_tbl = pd.DataFrame([
        ("grain diameter d_g [mm]", readable(setup.grain_diameter_m * 1e3)),
        ("layer thickness Z [mm]", readable(setup.layer_thickness_m * 1e3)),
        ("Z / d_g [-]", readable(a.k_linear.z_tilde)),
        ("base", a.base.describe()),
        ("projectile D [mm], mass [g]", f"{setup.projectile_diameter_m * 1e3:g}, "
                                         f"{setup.projectile_mass_kg * 1e3:g}"),
        ("impact speed V [m/s]", f"{setup.impact_speed_mps:g} +/- {setup.impact_speed_err_mps:g}"
         + (f"; per shot (runs.csv speed_mps) {readable(ing.shots.speed_mps.min())} to "
            f"{readable(ing.shots.speed_mps.max())}"
            if len(ing.shots) and ing.shots.speed_mps.nunique() > 1 else "")),
        ("g [m/s2]", readable(g)), ("sampling rate", _rate(setup.sampling_rate_hz)),
    ], columns=["quantity", "value"])
    title = title or f"labkit report: {setup.name}"
    waves = (f"<figure><img src='data:image/png;base64,{_png_b64(f3)}' alt='example waveforms'>"
             "<figcaption>Example shots (the paper's Fig. 2b): green band, baseline window; "
             "orange line, the onset (detected, or the record's time 0 where onset_method is "
             "'origin'); red triangle, &alpha;<sub>peak</sub>.</figcaption></figure>"
             if f3 else "<p>No waveform was accepted.</p>")
    n_acc = int((ing.manifest["kind"] == "waveform").sum() - len(rejected[rejected.kind == "waveform"]))
    body = f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Campaign <code>{html.escape(str(ing.campaign.root))}</code>. {len(ing.shots)} shots reduced,
{n_acc} waveforms accepted, {len(rejected)} inputs rejected. Generated
{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} by labkit {__version__}.</p>
<p class="big">k from the attenuation law: <b>{a.k_linear.k:.4f} +/- {a.k_linear.k_err:.4f}</b>
(linear); Monte Carlo median {a.k_mc.k:.4f}, 68 % interval [{a.k_mc.k_low:.4f}, {a.k_mc.k_high:.4f}].
&theta;<sub>m</sub> plateau ({a.w_range[0]:g} &le; W &le; {a.w_range[1]:g}):
<b>{a.plateau['mean_deg']:.2f} +/- {a.plateau['sem_deg']:.2f} deg</b> (n = {a.plateau['n']}).
k from the shots: <b>{html.escape(k_shots_text(fit))}</b>.</p>
{notes}
<h2>Phase diagrams</h2>
<div class="fig">
<figure><img src="data:image/png;base64,{_png_b64(f1)}" alt="theta-W phase diagram">
<figcaption>Outcome of each condition in &theta;-W space (the paper's Fig. 2a): circles crater,
crosses collapse, triangles coexistence (both outcomes among its shots); marker size grows with
the number of shots. Diamonds: &theta;<sub>m</sub>(W), mean &plusmn; standard error.</figcaption></figure>
<figure style="flex:0 1 340px"><figcaption><b>Reading the diagrams.</b> Collapse needs &theta; close
to &theta;<sub>m</sub>: the block model puts the boundary at &alpha;<sub>peak</sub> = (g/k) sin(&theta;<sub>m</sub> &minus; &theta;) /
sin &theta;<sub>m</sub>, which for k &lt;&lt; 1 rises steeply below &theta;<sub>m</sub> (right panel below). With k = 1
(black) most craters would be collapses; the attenuation law's k (red) and the k from the
shots (blue: a dashed line where fitted, a hatched band where the shots only bound it) should both separate the crosses from the circles.</figcaption></figure>
</div><div class="fig">
<figure style="flex:1 1 100%"><img src="data:image/png;base64,{_png_b64(f2)}" alt="alpha_peak-theta phase diagram">
<figcaption>&alpha;<sub>peak</sub> against &theta; for {a.w_range[0]:g} &le; W &le; {a.w_range[1]:g} (the
paper's Fig. 2c). Black: block-model boundary with k = 1; red: k from the attenuation law with
its 68 % band (dotted); blue dashed: k fitted from these shots (or hatched: the range they bound it to); vertical dashed: the plateau
&theta;<sub>m</sub>. Above a boundary the model predicts collapse.{_bound_caption(fit)}</figcaption></figure>
</div>
<h2>Example waveforms</h2><div class="fig">{waves}</div>
<h2>Calibrated collapse model: k</h2>
{_table(k_table)}
<p>k = mean of exp(&minus;&beta; r&#771;&sup2;) over the base with &beta; = &beta;<sub>0</sub> Z&#771;<sup>&minus;&gamma;<sub>2</sub></sup> at Z&#771; =
{a.k_linear.z_tilde:.4g} (&beta; = {a.k_linear.beta:.4g}); &alpha;<sub>0</sub> and &gamma;<sub>1</sub> cancel out.
Attenuation parameters: {html.escape(a.law.source)}.</p>
<h3>Error budget (linear propagation)</h3>
{_table(budget)}
<p>Correlation of &beta;<sub>0</sub> and &gamma;<sub>2</sub>: {a.k_linear.inputs.get("corr_beta0_gamma2", 0.0):+.3f}
(from a fit's covariance the two are usually strongly correlated; then each share alone exceeds
100 % and the correlation term takes most of it back).
dk_dx is per unit of the input (SI: per metre for thickness_m and grain_m).
Shares of var(k) from each input (&part;k/&part;x<sub>i</sub> &sigma;<sub>i</sub>)&sup2; / var(k); "correlations" is the share of
the cross terms. The paper quotes +/- 0.013: it also folds in &theta;<sub>m</sub>'s uncertainty, which here
enters the boundary, not k.</p>
<h3>k from the shots alone</h3>
<p class="{fit_box}">{fit_text}</p>{agree}
<p>Model: P(collapse) = &Phi;((k &alpha;<sub>peak</sub> &minus; g (cos &theta; &minus; sin &theta; / tan &theta;<sub>m</sub>)) / s),
{tm_said}. Where the likelihood has a maximum, k and s are
fitted by maximum likelihood (lmfit). The interval of k comes from the likelihood integrated
over the scatter s (uniform prior on (0, s<sub>max</sub>], s<sub>max</sub> the largest margin
among the shots){tm_over}, with k uniform on (0, 1]
(k is the fraction of the sensor's acceleration the layer takes), on a grid that runs from where
the likelihood stops changing with k to twice the prior's top: central where the shots bound k
on both sides, one-sided ("k &lt; ...") where the likelihood at k &rarr; 0, the inclination alone,
stays within the level's likelihood-ratio cut of its maximum. On campaigns from an independent
generator with true k from 0.002 to 0.5 this interval held the true k at its level
(tests/test_k_interval.py); a profile-likelihood interval (s maximised) held it in only 25-73 %
(benchmarks/shot_coverage.py).</p>{sens_html}
{crit_html}
<h2>&theta;<sub>m</sub>(W)</h2>
{_table(a.theta_m_tbl)}
<p>{cons_text}</p>
<p>Between measured W, &theta;<sub>m</sub> is interpolated linearly; beyond them it is held
constant. The shot fit used the {tm_rule}.</p>
<h2>Every shot</h2>
<p>Each run_id links to a plot of its record around the onset (baseline window green, onset
orange, &alpha;<sub>peak</sub> red); "in the k fit" says whether the shot entered it (W range,
flags).</p>
{shot_table}
<h2>Rejected inputs</h2>
{_table(rejected) if len(rejected) else "<p class='ok'>None: every input was accepted.</p>"}
{_sheet_exclusions(ing.manifest)}
<h2>Flagged shots</h2>
<ul>{flag_rows}</ul>
{_table(flagged[["run_id", "waveform", "flags", "snr", "alpha_peak_mps2", "first_pulse_mps2", "late_excursion_mps2"]]) if len(flagged) else "<p>None.</p>"}
<h2>Provenance</h2>
<p>Command: <code>{html.escape(command or " ".join(sys.argv))}</code></p>
{_table(setup_tbl)}
<h3>Input files (SHA-256; every waveform's hash is in shots.csv)</h3>{_table(hashes)}
<h3>Reduction parameters</h3>{_table(params)}
<h3>Versions</h3>{_table(vers)}
<h2>Files</h2><p>{" ".join(f"<code>{n}</code>" for n in list(tables) + ["k.json", "criteria.json", "criteria_shots.csv"])}, figures as PNG
and SVG.</p>
<h2>Cite</h2><p>S. Takizawa, H. Niiya, T. Tanabe, H. Nishimori, H. Katsuragi, "Impact-induced
collapse of an inclined wet granular layer".</p>
</body></html>
"""
    atomic_write_text(out / "index.html", body)
    paths["index.html"] = out / "index.html"
    for p in f1 + f2 + (f3 or []) + (f4 or []):
        paths[p.name] = p
    paths["criteria.json"] = out / "criteria.json"
    paths["criteria_shots.csv"] = out / "criteria_shots.csv"
    return paths


#: k at which criteria_shots.csv gives each shot's Newmark slide (7 per decade), up to the
#: largest k the criteria assume (K_MAX = 1; before, to 10).
SLIDE_K_GRID = np.geomspace(1e-3, K_MAX, 22)


def _criteria_section(a: Analysis, out: Path):
    """The section 'Which part of the pulse collapses the layer' (issue 24): the criteria
    table, alpha_peak-theta beside the Newmark slide D-theta; writes criteria.json."""
    from .analysis import criteria_comparison, criteria_shots
    from .model import shot_slides

    cmp = criteria_comparison(a)
    atomic_write_text(out / "criteria.json",
                      json.dumps(json_safe(cmp), indent=1, allow_nan=False) + "\n")
    crit = cmp["criteria"]
    lvl = f"{cmp['level']:.0%}"
    rows = []
    for name, f in crit.items():
        if f["status"] == "too_few":
            rows.append({"criterion": name, f"k ({lvl} interval)": f["message"]})
            continue
        unit = "" if f["k_unit"] in ("-", "") else f" {f['k_unit']}"
        thr = (("δ = " if name == "angle" else "")
               + f"{readable(f['threshold'])} ({readable(f['threshold_low'])} - "
               f"{readable(f['threshold_high'])}) {f['threshold_unit']}"
               if np.isfinite(f["threshold"]) else "none")
        if name == "angle":
            kcell = "none: the pulse is not read"
        elif f.get("bound") == "upper":
            kcell = f"{readable(f['k'])} (k < {readable(f['k_high'])}, one-sided){unit}"
        else:
            kcell = (f"{readable(f['k'])} ({readable(f['k_low'])} - {readable(f['k_high'])}"
                     f"{', the largest k assumed' if f.get('k_high_assumed') else ''}){unit}")
        rows.append({
            "criterion": name,
            f"k ({lvl} interval)": kcell,
            f"threshold ({lvl} interval)": thr,
            "threshold scatter s": (f"{readable(f['s_deg'])} deg" if name == "angle" else
                                    f"{readable(f['s_mps2'])} m/s2"),
            "log-likelihood": f"{f['loglik']:.2f}", "AIC": f"{f['aic']:.2f}",
            "AIC above the lowest": f"{cmp['delta_aic'].get(name, float('nan')):.2f}",
            "misclassified shots": (f"{len(f['misclassified'])} of {f['n']}"
                                    + (": " + ", ".join(map(str, f["misclassified"][:12]))
                                       + (" ..." if len(f["misclassified"]) > 12 else "")
                                       if f["misclassified"] else "")),
        })
    notes = "".join(f"<p class='warn'>{html.escape(name)}: {html.escape(f['message'])}</p>"
                    for name, f in crit.items()
                    if f["status"] != "too_few" and f["message"] != "maximum likelihood")
    # every fitted shot's measures, and its Newmark slide over a grid of k (what a simulated
    # campaign's report compares with the layer's own motion: dem.wetlayer.campaign_report)
    shots, tm, _ = criteria_shots(a)  # the shots and theta_m the comparison fitted
    g = a.ingest.campaign.setup.gravity_mps2
    feats = [a.ingest.pulses[r] for r in shots["run_id"]]
    per_shot = shots[["run_id", "W", "theta_deg", "outcome", "alpha_peak_mps2"]].copy()
    per_shot["theta_m_deg"] = np.broadcast_to(np.asarray(tm, float), len(shots))
    per_shot["duration_s"] = [f.duration_s for f in feats]
    per_shot["arias_mps"] = [f.arias_mps for f in feats]
    for kv in SLIDE_K_GRID:
        per_shot[f"slide_m_k{kv:.4g}"] = shot_slides(feats, kv, shots["theta_deg"].to_numpy(),
                                                     tm, g)
    atomic_write_text(out / "criteria_shots.csv", _csv(per_shot))
    fig_html, f4 = "", None
    nm = crit.get("newmark", {})
    if nm.get("status") in ("fit", "separated") and len(a.fit_shots):
        slides = shot_slides(feats, nm["k"], shots["theta_deg"].to_numpy(), tm, g)
        f4 = save_figure(criteria_figure(shots, slides, float(np.mean(tm)), crit["peak"]["k"],
                                         nm["k"], nm["threshold"], g), out / "criteria")
        fig_html = (f"<div class='fig'><figure style='flex:1 1 100%'><img src='data:image/png;"
                    f"base64,{_png_b64(f4)}' alt='peak and sliding-block criteria'>"
                    "<figcaption>Left: &alpha;<sub>peak</sub> against &theta; with the peak "
                    "criterion's boundary at its maximum-likelihood k. Right: each shot's "
                    "Newmark slide D at the newmark criterion's k (the block driven by k a(t) "
                    "of its whole record, from the onset, on the impact's side), against "
                    "&theta;, with the fitted D<sub>c</sub> (where D<sub>c</sub> lies below the "
                    "axis, any slide collapses: the peak criterion's limit); shots that do not "
                    "slide at all are drawn in the grey band at the bottom.</figcaption></figure></div>")
    ang = crit.get("angle", {})
    if ang.get("status") in ("fit", "separated") and len(a.fit_shots):
        below = np.broadcast_to(np.asarray(tm, float), len(shots)) - shots["theta_deg"].to_numpy()
        f5 = save_figure(angle_figure(below, (shots["outcome"] == "collapse").to_numpy(),
                                      ang["threshold"], ang["s_deg"]), out / "criteria_angle")
        fig_html += (f"<div class='fig'><figure><img src='data:image/png;base64,"
                     f"{_png_b64(f5)}' alt='the inclination alone'><figcaption>The "
                     "inclination alone: each shot's outcome against its distance below its own "
                     "&theta;<sub>m</sub> (the fit's), the fraction that collapsed in 0.5 deg "
                     "bins, and the fitted P(collapse) = &Phi;((&delta; &minus; (&theta;<sub>m</sub>"
                     " &minus; &theta;)) / s).</figcaption></figure></div>")
    d0, d1 = cmp["durations_s"]
    dur = (f"Pulse durations (full width at half the peak) {d0 * 1e3:.3g} - {d1 * 1e3:.3g} ms."
           if np.isfinite(d0) else "")
    ptc = cmp.get("peak_or_time_course") or {}
    ptc_html = (f"<p class=\"{'ok' if ptc.get('preferred') else 'warn'}\">The peak or the "
                f"pulse's time course (newmark, impulse, arias together): "
                f"<b>{html.escape(ptc['verdict'])}.</b></p>" if ptc else "")
    sel = cmp.get("selection") or {}
    tests = sel.get("tests") or []
    test_rows = pd.DataFrame([{
        "richer": t["richer"], "simpler": t["simpler"], "test": t["test"],
        "statistic": (f"LR = {t['statistic']:.2f}" if t["test"] != "AIC" else
                      f"AIC {abs(t['statistic']):.2f} {'lower' if t['statistic'] >= 0 else 'higher'}"),
        "rejects the simpler (above)": f"{'yes' if t['rejects'] else 'no'} "
                                       f"({t['critical']:.2f})"} for t in tests])
    pulse = sel.get("pulse_matters")
    pulse_html = ("" if pulse is None else
                  "<p class='warn'><b>The outcomes are explained by the inclination alone</b>: "
                  "no criterion that reads the pulse beats the distance below "
                  "&theta;<sub>m</sub>.</p>" if not pulse else "")
    n_fit = next((f["n"] for f in crit.values() if f["status"] != "too_few"), 0)
    html_ = f"""<h2>Which part of the pulse collapses the layer</h2>
<p>Five criteria fitted to the same {n_fit} shots as k from the shots, with one
likelihood: P(collapse) = &Phi;((Y* &minus; a<sub>c</sub>) / s), Y* the critical level the shot
can overcome. <b>angle</b>, the null model every other must beat, reads no pulse:
P(collapse) = &Phi;((&theta; &minus; (&theta;<sub>m</sub> &minus; &delta;)) / s), &delta; and s in
degrees (the layer gives way within &delta; of its slip angle). <b>peak</b> (the paper's):
Y* = k &alpha;<sub>peak</sub>. <b>newmark</b>
(Newmark 1965): the block of friction tan &theta;<sub>m</sub> slides while k a(t) &gt; a<sub>c</sub>
and stops after; collapse when its slide D exceeds D<sub>c</sub>. <b>impulse</b>: the impulse of
k a(t) above a<sub>c</sub> exceeds J<sub>c</sub>. <b>arias</b>: c &radic;I<sub>a</sub> &gt;
a<sub>c</sub> (Arias intensity; c replaces k). AIC = 2 &times; parameters &minus; 2 log L. {dur}</p>
<p>The rule: {html.escape(sel.get("rule", ""))}</p>
<p class="{'ok' if cmp['distinguishable'] and pulse is not False else 'warn'}"><b>{html.escape(cmp['verdict'])}.</b></p>
{pulse_html}{ptc_html}{_table(pd.DataFrame(rows))}{notes}
<p>Each richer criterion against each simpler one (the tests of the rule):</p>
{_table(test_rows) if len(test_rows) else ""}{fig_html}
<p>Intervals: peak and arias as k from the shots (the likelihood integrated over s and
&theta;<sub>m</sub>, k uniform on (0, {K_MAX:g}], one-sided where the shots allow an end);
angle's &delta; and newmark's and impulse's k: the likelihood-ratio set of the profile
likelihood (for newmark and impulse because k and the threshold trade off along a ridge, at
yields far below the peak the slide depends on the impulse alone, over which no prior is
neutral); their k is searched up to {K_MAX:g}, the largest k assumed (the layer takes no more of
the pulse than the sensor records), and a set that reaches it says so. How often each interval
holds the true k is measured on generated campaigns by benchmarks/criteria_coverage.py. The
peak or the time course, by the same tests: newmark and impulse nest the peak and reject it by
the boundary likelihood-ratio test, arias by AIC. Every number is in
<code>criteria.json</code>; each shot's pulse duration, Arias intensity and Newmark slide at k
from {SLIDE_K_GRID[0]:g} to {SLIDE_K_GRID[-1]:g} in <code>criteria_shots.csv</code>.</p>"""
    return html_, f4

