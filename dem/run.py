"""Workflow: run a scene's stages in order, writing a checkpoint and results after each.

Run folder layout (``dem run SCENE --out RUN_DIR``)::

    RUN_DIR/scene.toml                 the scene as given
    RUN_DIR/stage_00_pour.npz          checkpoint after the stage (dem.checkpoint.save_checkpoint)
    RUN_DIR/stage_01_impact.npz        ... plus the probes of that stage (arrays prefixed
                                       probe_binned_*, probe_energy_*, probe_snapshots_*)
    RUN_DIR/run.json                   per stage: wall time, steps, settled / surface, effects,
                                       dt, versions, scene hash, seed

Every file is written atomically; a stage whose checkpoint exists is not run again when the
run is resumed with ``--from`` that checkpoint.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numba
import numpy as np

from . import __version__
from .engine import (
    FIXED,
    Simulation,
    State,
    contact_time,
    load_checkpoint,
    pour_positions,
    rough_base_positions,
    run_stage,
    save_checkpoint,
    time_step,
)
from .files import atomic_json, atomic_savez
from .scene import ImpactStage, PourStage, Scene

__all__ = ["run_scene", "check_scene", "initial_state", "probe_arrays"]


def initial_state(scene: Scene, spacing: float = 1.1) -> State:
    """Bed particles on the pour lattice (seeded by particles.seed), above the rough base's
    glued beads (kind FIXED) when the scene declares one."""
    rng = np.random.default_rng(scene.particles.seed)
    if scene.rough_base is None:
        x, r = pour_positions(scene, spacing, rng)
        m = scene.particles.density_kgpm3 * 4.0 / 3.0 * np.pi * r**3
        return State.new(x, r, m)
    xb, rb = rough_base_positions(scene)
    x, r = pour_positions(scene, spacing, rng, floor_offset=scene.rough_base.diameter_m)
    m = scene.particles.density_kgpm3 * 4.0 / 3.0 * np.pi * r**3
    mb = scene.particles.density_kgpm3 * 4.0 / 3.0 * np.pi * rb**3
    kind = np.concatenate([np.full(len(xb), FIXED, np.int8), np.zeros(len(x), np.int8)])
    return State.new(np.vstack([xb, x]), np.concatenate([rb, r]), np.concatenate([mb, m]),
                     kind=kind)


def probe_arrays(probes) -> dict:
    """Flatten a stage's Probes into npz arrays."""
    out = {}
    if probes.binned is not None:
        for k, v in probes.binned.items():
            out[f"probe_binned_{k}"] = np.asarray(v)
    if probes.energy:
        keys = probes.energy[0].keys()
        for k in keys:
            out[f"probe_energy_{k}"] = np.array([e[k] for e in probes.energy])
    if probes.snapshots:
        out["probe_snapshots_t_s"] = np.array([t for t, _ in probes.snapshots])
        out["probe_snapshots_x_m"] = np.stack([x for _, x in probes.snapshots])
    if probes.tilt:
        for k, v in probes.tilt.items():
            out[f"probe_tilt_{k}"] = np.asarray(v)
    return out


def _append_probes(path: Path, probes):
    extra = probe_arrays(probes)
    if not extra:
        return
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(extra)
    atomic_savez(path, **arrays)


def check_scene(scene: Scene, calibrate: bool = True) -> dict:
    """What a run will cost: contact time, dt, steps per stage and an estimated wall time."""
    dt = time_step(scene)
    tc = contact_time(scene)
    stages = []
    n = scene.particles.count
    for s in scene.stages:
        if isinstance(s, PourStage):
            stages.append({"kind": "pour", "max_steps": int(np.ceil(s.max_time_s / dt)),
                           "particles": n})
        elif isinstance(s, ImpactStage):
            stages.append({"kind": "impact", "steps": int(np.ceil(s.duration_s / dt)),
                           "particles": n + 1})
    rate = None
    if calibrate and scene.walls:
        sample = Scene(**{**scene.__dict__, "particles": type(scene.particles)(
            scene.particles.diameter_m, scene.particles.density_kgpm3,
            min(n, 4000), scene.particles.seed, scene.particles.dispersion), "stages": ()})
        try:
            sim = Simulation(sample, initial_state(sample))
            sim.run(20)
            t0 = time.perf_counter()
            sim.run(200)
            rate = sample.particles.count * 200 / (time.perf_counter() - t0)
        except ValueError:
            rate = None
    for st in stages:
        steps = st.get("steps", st.get("max_steps"))
        st["estimated_wall_s"] = None if rate is None else steps * st["particles"] / rate
    return {"contact_time_s": tc, "dt_s": dt, "steps_per_contact": tc / dt, "effects":
            scene.effects, "stages": stages, "particle_steps_per_s_estimate": rate,
            "threads": numba.get_num_threads()}


def run_scene(scene: Scene, out_dir, from_checkpoint=None, progress: bool = True,
              threads: int | None = None) -> dict:
    """Run every stage of ``scene`` (or those after ``from_checkpoint``) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.toml").write_text(scene.source)
    first = 0
    if from_checkpoint is not None:
        sim = load_checkpoint(from_checkpoint, scene, threads=threads)
        first = int(sim.meta.get("stage_index", -1)) + 1
    else:
        sim = Simulation(scene, initial_state(scene), threads=threads)
    summary = {"dem": __version__, "numba": numba.__version__, "numpy": np.__version__,
               "python": platform.python_version(), "scene_hash": scene.hash,
               "seed": scene.particles.seed, "threads": numba.get_num_threads(),
               "dt_s": sim.dt, "effects": scene.effects, "plan": sim.effects_plan(),
               "stages": []}
    for k, stage in enumerate(scene.stages):
        if k < first:
            continue
        info, probes = run_stage(sim, stage, progress)
        info["kind"] = stage.kind
        path = save_checkpoint(out / f"stage_{k:02d}_{stage.kind}.npz", sim,
                               {"stage_index": k, "stage_kind": stage.kind})
        _append_probes(path, probes)
        info["file"] = path.name
        summary["stages"].append(info)
        atomic_json(out / "run.json", summary)
    return summary
