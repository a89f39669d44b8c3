"""Impact ensembles on Dask: each impact is one task that starts from the settled bed.

By default a local cluster with one single-threaded worker process per core; with
``scheduler`` an existing Dask cluster (``tcp://host:8786``). Each impact's result is written
atomically to its own npz file, so a rerun skips the impacts already done, and a failed impact
is reported while the others are kept.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import atomic_savez

__all__ = ["ImpactSpec", "impact_task", "run_ensemble", "plan_impacts"]


@dataclass(frozen=True)
class ImpactSpec:
    """One impact: speed [m/s], impact point (x, y) [m], seed, result file."""

    speed_mps: float
    x_m: float
    y_m: float
    index: int
    path: str


def plan_impacts(out_dir, speeds, per_speed: int, radius_m: float, seed: int) -> list[ImpactSpec]:
    """Impact points uniformly within ``radius_m`` of the axis, one seeded stream per impact."""
    specs = []
    for si, v in enumerate(speeds):
        for k in range(per_speed):
            rng = np.random.default_rng([seed, si, k])
            rho = radius_m * np.sqrt(rng.uniform())
            phi = rng.uniform(0, 2 * np.pi)
            name = f"impact_v{v:g}_{k:02d}.npz"
            specs.append(ImpactSpec(float(v), float(rho * np.cos(phi)), float(rho * np.sin(phi)),
                                    k, str(Path(out_dir) / name)))
    return specs


def impact_task(bed_path: str, scene_doc: str, spec: ImpactSpec, duration_s: float,
                dt_s: float | None = None) -> dict:
    """Run one impact from the settled bed and write its probe arrays (atomically).

    ``dt_s`` [s] overrides the scene's time step for this impact (the bed does not depend on
    it), for time-step studies."""
    import numba

    from .engine import ImpactStage, load_checkpoint, run_impact
    from .scene import parse_scene

    numba.set_num_threads(1)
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
                 dt_s: float | None = None) -> dict:
    """Run the impacts not yet done; returns {'done': [...], 'skipped': [...], 'failed': [...]}."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm.auto import tqdm

    todo = [s for s in specs if not Path(s.path).exists()]
    skipped = [s.path for s in specs if Path(s.path).exists()]
    out = {"done": [], "skipped": skipped, "failed": []}
    if not todo:
        return out
    if scheduler:
        client = Client(scheduler)
        cluster = None
    else:
        n = n_workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    try:
        futures = [client.submit(_safe_task, str(bed_path), scene_doc, s, duration_s, dt_s,
                                 pure=False, key=f"impact-{Path(s.path).stem}") for s in todo]
        bar = tqdm(total=len(futures), desc="impacts", unit="impact", disable=not progress)
        for fut in as_completed(futures):
            r = fut.result()
            (out["done"] if r["ok"] else out["failed"]).append(r)
            bar.update()
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return out
