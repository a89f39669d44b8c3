"""Impact ensembles (and bed pours) on Dask: each impact is one task that starts from a settled
bed; each bed of a several-bed run is one task too.

The cluster is :func:`dem.cluster.dask_client`'s (a local one by default, or an existing one
given by its ``scheduler`` address). Each result is written atomically
to its own file, so a rerun skips the work already done, and a failed task is reported while
the others are kept.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cluster import collect, dask_client
from ..files import atomic_savez

__all__ = ["ImpactSpec", "impact_task", "run_ensemble", "plan_impacts", "bed_task", "run_beds"]


@dataclass(frozen=True)
class ImpactSpec:
    """One impact: speed [m/s], impact point (x, y) [m], seed, result file."""

    speed_mps: float
    x_m: float
    y_m: float
    index: int
    path: str


def plan_impacts(out_dir, speeds, per_speed: int, radius_m: float, seed: int,
                 bed: int | None = None) -> list[ImpactSpec]:
    """Impact points uniformly within ``radius_m`` of the axis, one seeded stream per impact
    (and per bed, for the beds after the first of a several-bed run)."""
    specs = []
    for si, v in enumerate(speeds):
        for k in range(per_speed):
            key = [seed, si, k] if not bed else [seed, si, k, bed]
            rng = np.random.default_rng(key)
            rho = radius_m * np.sqrt(rng.uniform())
            phi = rng.uniform(0, 2 * np.pi)
            name = f"impact_v{v:g}_{k:02d}.npz"
            specs.append(ImpactSpec(float(v), float(rho * np.cos(phi)), float(rho * np.sin(phi)),
                                    k, str(Path(out_dir) / name)))
    return specs


def impact_task(bed_path: str, scene_doc: str | None, spec: ImpactSpec, duration_s: float,
                dt_s: float | None = None) -> dict:
    """Run one impact from the settled bed and write its probe arrays (atomically).

    ``scene_doc``: the scene as JSON text; None: the one stored in the bed's checkpoint.

    ``dt_s`` [s] overrides the scene's time step for this impact (the bed does not depend on
    it), for time-step studies."""
    import numba

    from ..engine import ImpactStage, load_checkpoint, run_impact
    from ..scene import parse_scene

    numba.set_num_threads(1)
    if scene_doc is None:  # the scene the bed was made for (each bed of a run has its seed)
        with np.load(bed_path, allow_pickle=False) as z:
            scene_doc = str(z["scene_toml"])
    scene = parse_scene(json.loads(scene_doc), scene_doc)
    sim = load_checkpoint(bed_path, scene, threads=1)
    if dt_s is not None:
        sim.dt = float(dt_s)
    d = scene.particles.diameter_m
    stage = ImpactStage(diameter_m=d, mass_kg=scene.particles.mean_mass_kg,
                        position_m=(spec.x_m, spec.y_m, "surface+0.05d"),
                        velocity_mps=(0.0, 0.0, -spec.speed_mps), duration_s=duration_s)
    t0 = time.perf_counter()
    info, probes = run_impact(sim, stage)
    b = probes.binned
    arrays = {k: np.asarray(v) for k, v in b.items()}
    arrays.update(speed_mps=spec.speed_mps, impact_xy_m=np.array([spec.x_m, spec.y_m]),
                  index=spec.index, wall_s=time.perf_counter() - t0, steps=info["steps"],
                  escaped=info["escaped"], projectile_start_m=np.array(info["projectile_start_m"]),
                  dt_s=sim.dt)
    path = Path(spec.path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path.parent}: no such folder")
    atomic_savez(path, **arrays)
    return {"path": str(path), "wall_s": float(arrays["wall_s"]), "speed_mps": spec.speed_mps,
            "pid": os.getpid()}


def _safe_task(bed_path, scene_doc, spec, duration_s, dt_s=None):
    try:
        return {"ok": True, **impact_task(bed_path, scene_doc, spec, duration_s, dt_s)}
    except Exception as exc:  # noqa: BLE001 - reported, the ensemble goes on
        return {"ok": False, "path": spec.path, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc()}


def run_ensemble(bed_path, scene_doc: str, specs, duration_s: float, scheduler: str | None = None,
                 n_workers: int | None = None, progress: bool = True,
                 dt_s: float | None = None, client=None, jobs=None) -> dict:
    """Run the impacts not yet done; returns {'done': [...], 'skipped': [...], 'failed': [...]}.

    ``jobs``: a list of (bed_path, specs) to run several beds' impacts as one batch (then
    ``bed_path`` and ``specs`` are ignored); ``client``: an open Dask client to use."""
    jobs = jobs if jobs is not None else [(bed_path, specs)]
    todo = [(b, s) for b, sp in jobs for s in sp if not Path(s.path).exists()]
    skipped = [s.path for _, sp in jobs for s in sp if Path(s.path).exists()]
    out = {"done": [], "skipped": skipped, "failed": []}
    if not todo:
        return out
    ctx = contextlib.nullcontext(client) if client is not None else dask_client(scheduler,
                                                                                n_workers)
    with ctx as cl:
        futures = [cl.submit(_safe_task, str(b), scene_doc, s, duration_s, dt_s, pure=False,
                             key=f"impact-{Path(s.path).parent.name}-{Path(s.path).stem}")
                   for b, s in todo]
        for r in collect(cl, futures, "impacts", progress):
            (out["done"] if r["ok"] else out["failed"]).append(r)
    return out


def bed_task(doc_json: str, rep: dict, out_dir: str, seed: int) -> dict:
    """Pour, relax and run free one bed (:func:`dem.bed.prepare.prepare_bed`) with particles.seed =
    ``seed``, on one thread (a Dask worker's); writes ``out_dir/bed.npz`` atomically."""
    import numba

    from .prepare import prepare_bed

    numba.set_num_threads(1)
    doc = json.loads(doc_json)
    doc["particles"]["seed"] = int(seed)
    t0 = time.perf_counter()
    try:
        path, info = prepare_bed(doc, rep, out_dir, progress=False, threads=1)
    except Exception as exc:  # noqa: BLE001 - reported, the other beds go on
        return {"ok": False, "path": out_dir, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc()}
    return {"ok": True, "path": str(path), "wall_s": time.perf_counter() - t0, "info": info,
            "pid": os.getpid()}


def run_beds(doc: dict, rep: dict, bed_dirs, seeds, client, progress: bool = True) -> dict:
    """Prepare the beds whose bed.npz is missing, one Dask task each."""
    todo = [(Path(d), s) for d, s in zip(bed_dirs, seeds, strict=True)
            if not (Path(d) / "bed.npz").exists()]
    out = {"done": [], "skipped": [str(d) for d in bed_dirs if (Path(d) / "bed.npz").exists()],
           "failed": []}
    if not todo:
        return out
    for d, _ in todo:
        d.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc)
    futures = [client.submit(bed_task, text, rep, str(d), int(s), pure=False,
                             key=f"bed-{d.name}") for d, s in todo]
    for r in collect(client, futures, "beds", progress):
        (out["done"] if r["ok"] else out["failed"]).append(r)
    return out
