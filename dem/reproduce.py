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

from . import __version__
from .engine import Simulation, run_pour, save_checkpoint
from .ensemble import plan_impacts, run_ensemble
from .fit import fit_attenuation, load_impacts
from .run import initial_state
from .scene import PourStage, SceneError, parse_scene

__all__ = ["load_preset", "prepare_bed", "reproduce", "refit", "PRESETS"]

PRESETS = ("quick", "paper")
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
    extra = set(rep) - _REP_KEYS
    if extra:
        raise SceneError(f"{preset}: reproduce: unknown key(s) {sorted(extra)}")
    missing = _REP_KEYS - set(rep)
    if missing:
        raise SceneError(f"{preset}: reproduce: missing key(s) {sorted(missing)}")
    parse_scene(doc, json.dumps(doc))  # validate now
    return doc, rep, name


def prepare_bed(doc: dict, rep: dict, out_dir, progress: bool = True) -> tuple[Path, dict]:
    """Pour (soft), relax (stiff + drag), run free; checkpoint ``bed.npz`` in ``out_dir``."""
    out = Path(out_dir)
    path = out / "bed.npz"
    info_path = out / "bed.json"
    if path.exists():
        return path, json.loads(info_path.read_text()) if info_path.exists() else {}
    out.mkdir(parents=True, exist_ok=True)
    soft = json.loads(json.dumps(doc))
    soft["contact"] = {**soft["contact"], "stiffness_Npm": rep["pour_stiffness_Npm"],
                       "restitution": rep["pour_restitution"]}
    soft["time"] = {"dt_fraction": rep["pour_dt_fraction"], "max_speed_mps": 5.0}
    soft.pop("probes", None)
    sc_soft = parse_scene(soft, json.dumps(soft))
    t0 = time.perf_counter()
    sim = Simulation(sc_soft, initial_state(sc_soft, spacing=1.05))
    pour = run_pour(sim, PourStage(ke_threshold_J=rep["pour_ke_threshold_J"],
                                   max_time_s=rep["pour_max_time_s"],
                                   min_time_s=rep["pour_min_time_s"],
                                   relax_damping_kgps=rep["pour_drag_kgps"]), progress)
    return relax_bed(sim.state, doc, rep, out, progress, t0, {"pour": pour})


def relax_bed(state, doc: dict, rep: dict, out_dir, progress: bool = True,
              t0: float | None = None, info: dict | None = None) -> tuple[Path, dict]:
    """Relax a bed with the scene's own (stiff) law and viscous drag, then run it free
    (docs/lammps_reference.md: a bed settled with another stiffness "pops" otherwise); checkpoint
    ``bed.npz`` in ``out_dir`` for the full scene (with probes), which the impacts load.
    Also used to carry a bed over to another stiffness."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter() if t0 is None else t0
    stiff = {k: v for k, v in doc.items() if k != "probes"}
    sc = parse_scene(stiff, json.dumps(stiff))
    sim2 = Simulation(sc, state)
    relax = run_pour(sim2, PourStage(ke_threshold_J=1e-30, max_time_s=rep["relax_time_s"],
                                     min_time_s=rep["relax_time_s"],
                                     relax_damping_kgps=rep["relax_drag_kgps"]), progress)
    free = run_pour(sim2, PourStage(ke_threshold_J=1e-30, max_time_s=rep["free_time_s"],
                                    min_time_s=rep["free_time_s"]), progress)
    e = sim2.energies()
    bed = sim2.state
    info = {**(info or {}), "relax": relax, "free": free, "wall_s": time.perf_counter() - t0,
            "kinetic_J": e["kinetic_J"], "n": int(bed.n),
            "top_z_m": float((bed.x[:, 2] + bed.r).max())}
    full = parse_scene(doc, json.dumps(doc))
    sim_full = Simulation(full, bed, dt=sim2.dt)
    path = out / "bed.npz"
    save_checkpoint(path, sim_full, {"note": "settled bed", "bed": info, "reproduce": rep})
    (out / "bed.json").write_text(json.dumps(info, indent=2, default=float))
    return path, info


def reproduce(preset, out_dir, scheduler: str | None = None, n_workers: int | None = None,
              progress: bool = True, report_dir=None) -> dict:
    """Run (or resume) a preset end to end; returns a summary and writes the report."""
    doc, rep, name = load_preset(preset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    bed, bed_info = prepare_bed(doc, rep, out, progress)
    scene_doc = json.dumps(doc)
    specs = plan_impacts(out, rep["speeds_mps"], rep["impacts_per_speed"],
                         rep["impact_radius_m"], doc["particles"].get("seed", 0))
    t1 = time.perf_counter()
    ens = run_ensemble(bed, scene_doc, specs, rep["duration_s"], scheduler, n_workers, progress)
    t2 = time.perf_counter()
    summary = {"preset": name, "bed": bed_info, "ensemble": {
        "done": len(ens["done"]), "skipped": len(ens["skipped"]), "failed": ens["failed"],
        "wall_s": t2 - t1}, "dem": __version__, "numba": numba.__version__}
    fit_out = refit(out, out / "attenuation.json", rep=rep, doc=doc)
    summary.update(fit_out)
    summary["wall_s"] = time.perf_counter() - t0
    (out / "reproduce.json").write_text(json.dumps(summary, indent=2, default=float))
    from .report import write_dem_report

    rdir = Path(report_dir) if report_dir else Path("reports") / f"dem_{name}"
    summary["report"] = str(write_dem_report(out, rdir, summary))
    (out / "reproduce.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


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
            "surface_sensitivity": sens}

