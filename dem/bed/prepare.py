"""A settled bed for the paper's impacts: poured with a soft spring, relaxed with the scene's own
(stiff) law and viscous drag, then run free (the ``[reproduce]`` table of a preset gives the
times, stiffness and drag; :mod:`dem.bed.reproduce` and each bed task of
:mod:`dem.bed.ensemble` call it).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..engine import Simulation, run_pour, save_checkpoint
from ..run import initial_state
from ..scene import PourStage, parse_scene

__all__ = ["prepare_bed", "relax_bed"]


def prepare_bed(doc: dict, rep: dict, out_dir, progress: bool = True,
                threads: int | None = None) -> tuple[Path, dict]:
    """Pour (soft), relax (stiff + drag), run free; checkpoint ``bed.npz`` in ``out_dir``.

    The pour's time step is ``pour_dt_fraction`` of the soft contact time (0.1 in the presets:
    the bed's packing-fraction profile matches that of a pour at t_c / 33 to +/- 0.005 and its
    surface to 0.03 d, in a third of the time; reports/accuracy_cost, bed preparation)."""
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
    sim = Simulation(sc_soft, initial_state(sc_soft, spacing=1.05), threads=threads)
    pour = run_pour(sim, PourStage(ke_threshold_J=rep["pour_ke_threshold_J"],
                                   max_time_s=rep["pour_max_time_s"],
                                   min_time_s=rep["pour_min_time_s"],
                                   relax_damping_kgps=rep["pour_drag_kgps"]), progress)
    return relax_bed(sim.state, doc, rep, out, progress, t0, {"pour": pour}, threads)


def relax_bed(state, doc: dict, rep: dict, out_dir, progress: bool = True,
              t0: float | None = None, info: dict | None = None,
              threads: int | None = None) -> tuple[Path, dict]:
    """Relax a bed with the scene's own (stiff) law and viscous drag, then run it free
    (docs/lammps_reference.md: a bed settled with another stiffness "pops" otherwise); checkpoint
    ``bed.npz`` in ``out_dir`` for the full scene (with probes), which the impacts load.
    Also used to carry a bed over to another stiffness."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter() if t0 is None else t0
    stiff = {k: v for k, v in doc.items() if k != "probes"}
    sc = parse_scene(stiff, json.dumps(stiff))
    sim2 = Simulation(sc, state, threads=threads)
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
    sim_full = Simulation(full, bed, dt=sim2.dt, threads=threads)
    path = out / "bed.npz"
    save_checkpoint(path, sim_full, {"note": "settled bed", "bed": info, "reproduce": rep})
    (out / "bed.json").write_text(json.dumps(info, indent=2, default=float))
    return path, info
