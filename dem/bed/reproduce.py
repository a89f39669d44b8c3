"""The paper's DEM, end to end: bed, impact ensembles, attenuation fits, figures, report.

``reproduce(preset, out_dir)`` with preset ``quick`` or ``paper`` (or a path to a preset TOML:
a scene plus a ``[reproduce]`` table, see ``dem/presets/paper.toml``):

1. the bed: poured with a soft spring, relaxed with the stiff law and viscous drag, run free
   (``bed.npz``, reused when present);
2. the impacts, one Dask task each (``impact_v40_00.npz``, ...; a rerun skips those done);
3. the fits (``attenuation.json``, read by ``labkit k --attenuation``);
4. figures and a report page (the paper's Figs. 3a-c and 2b, our parameters beside the
   paper's, k for the lab geometry).
"""

from __future__ import annotations

import json
import time
import tomllib
from importlib import resources
from pathlib import Path

import numba
import numpy as np

from .. import __version__
from ..scene import SceneError, parse_scene
from .ensemble import plan_impacts, run_ensemble
from .fit import fit_attenuation, load_impacts, validity_checks
from .prepare import prepare_bed

__all__ = ["load_preset", "reproduce", "refit", "PRESETS", "SMOKE_TEST_NOTE"]

#: What the output of a smoke-test preset says.
SMOKE_TEST_NOTE = ("a smoke test, not a law: this preset checks the pipeline end to end on a bed "
                   "too small and too thin for the attenuation law (see the failed checks); "
                   "use --preset paper for numbers")

PRESETS = ("quick", "paper")
#: Optional keys of [reproduce]: ``smoke_test = true`` marks a preset that checks the pipeline
#: but cannot give the law (a bed too small; its report and output say so).
_REP_OPTIONAL = {"smoke_test"}
_REP_KEYS = {"speeds_mps", "impacts_per_speed", "impact_radius_m", "duration_s",
             "pour_stiffness_Npm", "pour_restitution", "pour_dt_fraction", "pour_min_time_s",
             "pour_max_time_s", "pour_ke_threshold_J", "pour_drag_kgps", "relax_time_s",
             "relax_drag_kgps", "free_time_s", "fit_speed_mps", "fit_z_range", "fit_r_max"}


def load_preset(preset) -> tuple[dict, dict, str]:
    """(scene document, reproduce settings, name) of a shipped preset or a preset file."""
    if str(preset) in PRESETS:
        text = resources.files("dem.presets").joinpath(f"{preset}.toml").read_text("utf-8")
        name = str(preset)
    else:
        path = Path(preset)
        text = path.read_text("utf-8")
        name = path.stem
    doc = tomllib.loads(text)
    rep = doc.pop("reproduce", None)
    if rep is None:
        raise SceneError(f"{preset}: a preset needs a [reproduce] table")
    extra = set(rep) - _REP_KEYS - _REP_OPTIONAL
    if extra:
        raise SceneError(f"{preset}: reproduce: unknown key(s) {sorted(extra)}")
    missing = _REP_KEYS - set(rep)
    if missing:
        raise SceneError(f"{preset}: reproduce: missing key(s) {sorted(missing)}")
    parse_scene(doc, json.dumps(doc))  # validate now
    return doc, rep, name


def reproduce(preset, out_dir, scheduler: str | None = None, n_workers: int | None = None,
              progress: bool = True, report_dir=None, beds: int = 1) -> dict:
    """Run (or resume) a preset end to end; returns a summary and writes the report.

    ``beds`` > 1: that many independent beds (bed k poured with particles.seed + k, its impact
    points drawn from their own stream), each in ``out_dir/bed_KK/`` with its impacts and its
    own fit; the combined law (:func:`dem.bed.fit.combine_beds`: the mean of the per-bed fits, its
    covariance the fits' errors plus the scatter between beds) goes to
    ``out_dir/attenuation.json``. The beds are poured as Dask tasks, one thread each; with one
    bed the pour runs in this process, on every available CPU.
    """
    from ..cluster import dask_client
    from .ensemble import run_beds

    if not isinstance(beds, int) or beds < 1:
        raise ValueError(f"beds: expected an integer >= 1, got {beds!r}")
    doc, rep, name = load_preset(preset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seed = int(doc["particles"].get("seed", 0))
    bed_dirs = [out] if beds == 1 else [out / f"bed_{b:02d}" for b in range(beds)]
    scene_doc = json.dumps(doc)
    summary = {"preset": name, "beds": beds, "dem": __version__, "numba": numba.__version__}
    need_pool = beds > 1 and any(not (d / "bed.npz").exists() for d in bed_dirs)
    bed_infos = {}
    if beds == 1:
        bed_path, bed_infos[str(out)] = prepare_bed(doc, rep, out, progress)
    t1 = time.perf_counter()
    jobs = []
    for b, d in enumerate(bed_dirs):
        jobs.append((d / "bed.npz", plan_impacts(d, rep["speeds_mps"], rep["impacts_per_speed"],
                                                 rep["impact_radius_m"], seed, bed=b)))
    need_impacts = any(not Path(s.path).exists() for _, sp in jobs for s in sp)
    ens = {"done": [], "skipped": [s.path for _, sp in jobs for s in sp], "failed": []}
    bed_run = {"done": [], "skipped": [str(d) for d in bed_dirs], "failed": []}
    t2 = t1
    if need_pool or need_impacts:
        with dask_client(scheduler, n_workers) as client:
            if beds > 1:
                bed_run = run_beds(doc, rep, bed_dirs, [seed + b for b in range(beds)], client,
                                   progress)
                for r in bed_run["done"]:
                    bed_infos[str(Path(r["path"]).parent)] = r["info"]
            t2 = time.perf_counter()
            ok = [(bp, sp) for bp, sp in jobs if Path(bp).exists()]
            ens = run_ensemble(None, scene_doc if beds == 1 else None, None, rep["duration_s"],
                               progress=progress, client=client, jobs=ok)
    t3 = time.perf_counter()
    for d in bed_dirs:
        if str(d) not in bed_infos and (d / "bed.json").exists():
            bed_infos[str(d)] = json.loads((d / "bed.json").read_text())
    summary["bed"] = bed_infos.get(str(bed_dirs[0]), {})
    summary["bed_preparation"] = {"wall_s": (t1 - t0) + (t2 - t1), "done": len(bed_run["done"]),
                                  "skipped": len(bed_run["skipped"]),
                                  "failed": bed_run["failed"],
                                  "per_bed_wall_s": {Path(k).name: v.get("wall_s")
                                                     for k, v in bed_infos.items()}}
    summary["ensemble"] = {"done": len(ens["done"]), "skipped": len(ens["skipped"]),
                           "failed": ens["failed"], "wall_s": t3 - t2}
    if beds == 1:
        fit_out = refit(out, out / "attenuation.json", rep=rep, doc=doc)
    else:
        fit_out = refit_beds(out, bed_dirs, rep=rep, doc=doc)
    summary.update(fit_out)
    summary.update(k_lab_summary(out / "attenuation.json"))
    summary["wall_s"] = time.perf_counter() - t0
    (out / "reproduce.json").write_text(json.dumps(summary, indent=2, default=float))
    from .report import write_dem_report

    rdir = Path(report_dir) if report_dir else Path("reports") / f"dem_{name}"
    summary["report"] = str(write_dem_report(out, rdir, summary))
    (out / "reproduce.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


def k_lab_summary(attenuation_path) -> dict:
    """k for the lab geometry (labkit.model.k_from_attenuation, linear) from a law file, as
    numbers and as a line of text (with the share of the bed-to-bed scatter, if any)."""
    from labkit.attenuation import AttenuationLaw
    from labkit.model import k_from_attenuation

    est = k_from_attenuation(AttenuationLaw.read_json(attenuation_path))
    text = f"{est.k:.4f} +/- {est.k_err:.4f}"
    if est.components:
        text += (f" (of its variance: fit errors {est.components['fit']:.0%}, scatter between "
                 f"beds {est.components['beds']:.0%})")
    return {"k_lab": text, "k_lab_value": est.k, "k_lab_err": est.k_err,
            "k_lab_components": est.components}


def refit_beds(run_dir, bed_dirs, rep: dict | None = None, doc: dict | None = None) -> dict:
    """Fit each bed of a several-bed run (its own attenuation.json) and combine them into
    ``run_dir/attenuation.json`` (:func:`dem.bed.fit.combine_beds`)."""
    from labkit.attenuation import AttenuationLaw

    from .fit import combine_beds

    run_dir = Path(run_dir)
    per_bed, laws, flags = [], [], []
    for d in bed_dirs:
        if not list(Path(d).glob("impact_*.npz")):
            per_bed.append({"bed": Path(d).name, "error": "no impacts"})
            continue
        r = refit(d, Path(d) / "attenuation.json", rep=rep, doc=doc)
        law = AttenuationLaw.read_json(Path(d) / "attenuation.json")
        laws.append(law)
        per_bed.append({"bed": Path(d).name, "law": r["law"], "flags": r["flags"]})
        flags += [f"{Path(d).name}: {m}" for m in r["flags"]]
    if not laws:
        raise ValueError(f"{run_dir}: no bed with impacts to fit")
    combined = combine_beds(laws, names=[p["bed"] for p in per_bed if "law" in p])
    if rep and rep.get("smoke_test"):
        combined.meta["smoke_test"] = SMOKE_TEST_NOTE
    combined.write_json(run_dir / "attenuation.json")
    (run_dir / "reproduce_settings.json").write_text(json.dumps(rep, indent=2))
    return {"attenuation": str(run_dir / "attenuation.json"), "law": combined.to_dict(),
            "per_bed": per_bed, "flags": flags, "fit_warnings": [],
            "smoke_test": SMOKE_TEST_NOTE if rep and rep.get("smoke_test") else ""}


def refit(run_dir, out_path, rep: dict | None = None, doc: dict | None = None) -> dict:
    """Fit the stored impacts of a run folder again; writes attenuation.json."""
    run_dir = Path(run_dir)
    if rep is None or doc is None:
        z = np.load(run_dir / "bed.npz")
        doc = json.loads(str(z["scene_toml"]))
        meta = json.loads(str(z["meta"]))
        rep = meta.get("reproduce") or json.loads((run_dir / "reproduce_settings.json").read_text())
    impacts = load_impacts(run_dir)
    if not impacts:
        raise ValueError(f"{run_dir}: no impact_*.npz to fit")
    d = doc["particles"]["diameter_m"]
    scene = parse_scene(doc, json.dumps(doc))
    fit = fit_attenuation(impacts, d, d, rep["fit_speed_mps"], tuple(rep["fit_z_range"]),
                          rep["fit_r_max"], meta={"scene_hash": scene.hash, "dem": __version__,
                                                  "numba": numba.__version__})
    checks = validity_checks(fit, impacts, doc)
    failed = [c for c in checks if not c["ok"]]
    fit.law.meta["validity"] = checks
    fit.law.meta["valid"] = not failed
    if rep.get("smoke_test"):
        fit.law.meta["smoke_test"] = SMOKE_TEST_NOTE
    fit.law.write_json(out_path)
    (run_dir / "reproduce_settings.json").write_text(json.dumps(rep, indent=2))
    # how much the surface definition moves the numbers (docs/lammps_reference.md: as much as gamma1's error)
    sens = {}
    for off in (-0.5, 0.5):
        try:
            f2 = fit_attenuation(impacts, d, d, rep["fit_speed_mps"], tuple(rep["fit_z_range"]),
                                 rep["fit_r_max"], z_offset=off)
        except ValueError as exc:
            sens[f"{off:+g}"] = {"error": str(exc)}
            continue
        sens[f"{off:+g}"] = {n: {"value": getattr(f2.law, n), "stderr": f2.law.stderr[n]}
                             for n in ("alpha0", "gamma1", "beta0", "gamma2")}
    return {"attenuation": str(out_path), "law": fit.law.to_dict(), "fit_warnings": fit.warnings,
            "surface_sensitivity": sens, "validity": checks,
            "flags": [c["message"] for c in failed],
            "smoke_test": SMOKE_TEST_NOTE if rep.get("smoke_test") else ""}

