"""The same scene as a LAMMPS input, for the side-by-side benchmark (benchmarks/dem_throughput.py).

Nothing here imports LAMMPS: :func:`write_lammps` writes a data file and an input script from a
:class:`dem.scene.Scene` and a state; :func:`run_lammps` runs them with the ``lmp`` executable of
the optional ``bench`` extra (PyPI ``lammps[mpi]``, whose wheel has the GRANULAR package) and
reads the loop time from the log.

What maps to what (LAMMPS 22 Jul 2025, ``units si``):

- hooke: ``pair_style gran/hooke`` (``gran/hooke/history`` with friction), F_n = k_n delta -
  m* gamma_n v_n, so gamma_n = eta / m* = c_e sqrt(k_n / m*) [1/s] (dem.contact.hooke_force);
  gamma_t = gamma_n / 2 and k_t = ratio k_n as in our kernels; frictionless: xmu = 0 (LAMMPS
  still evaluates its tangential damping, capped at zero).
- hertz: ``gran/hertz/history``, F_n = sqrt(R* delta) (k_n delta - m* gamma_n v_n), so k_n =
  4/3 E* [Pa]. LAMMPS' damping is not Tsuji's: gamma_n is chosen so that the two damping forces
  agree at an overlap of 1 % of the diameter (a benchmark of speed, not of the same physics).
- walls: ``fix wall/gran`` with m* = m_i (as ours), so gamma_n(wall) = c_e sqrt(k_n / m);
  planes with an axis-aligned normal (``xplane``/``yplane``/``zplane``) and the vertical
  cylinder (``zcylinder``). Other planes raise ``NotImplementedError`` naming the wall.
- the Verlet skin and its rebuild rule (any particle moved > skin/2): ``neighbor SKIN bin`` and
  ``neigh_modify delay 0 every 1 check yes``. Gravity: ``fix gravity``.
- cohesion (capillary bridges) has no counterpart in LAMMPS' GRANULAR package: refused.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .contact import damping_factor_hertz, damping_factor_hooke, effective_modulus
from .files import atomic_write_text

#: the overlap [fraction of d] at which LAMMPS' Hertz damping is matched to Tsuji's
HERTZ_DAMPING_MATCH_OVERLAP = 0.01


def _pair_and_walls(scene, m_pair: float, r_pair: float, m_wall: float) -> tuple[str, list[str]]:
    """pair_style line and the wall/gran arguments (without the geometry)."""
    c = scene.contact
    fr = scene.friction
    mu_pp = fr.mu_pp if fr else 0.0
    mu_pw = fr.mu_pw if fr else 0.0
    ratio = fr.tangential_stiffness_ratio if fr else 2.0 / 7.0
    m_eff = m_pair / 2.0
    if c.law == "hooke":
        kn = c.stiffness_Npm
        ce = damping_factor_hooke(c.restitution)
        g_pp = ce * math.sqrt(kn / m_eff)
        g_pw = ce * math.sqrt(kn / m_wall)
        style = "gran/hooke/history" if fr else "gran/hooke"
        wall_style = "hooke/history" if fr else "hooke"
    else:
        estar = effective_modulus(c.youngs_modulus_Pa, c.poisson_ratio)
        kn = 4.0 / 3.0 * estar
        de = damping_factor_hertz(c.restitution)
        delta = HERTZ_DAMPING_MATCH_OVERLAP * 2.0 * r_pair

        def gamma(m, reff):  # de sqrt(2 E* sqrt(R delta) m) = sqrt(R delta) m gamma
            sq = math.sqrt(reff * delta)
            return de * math.sqrt(2.0 * estar * sq * m) / (sq * m)
        g_pp = gamma(m_eff, r_pair / 2.0)
        g_pw = gamma(m_wall, r_pair)
        style, wall_style = "gran/hertz/history", "hertz/history"
    kt = ratio * kn
    pair = f"pair_style {style} {kn:.10g} {kt:.10g} {g_pp:.10g} {0.5 * g_pp:.10g} {mu_pp:g} 1"
    wall = [wall_style, f"{kn:.10g}", f"{kt:.10g}", f"{g_pw:.10g}", f"{0.5 * g_pw:.10g}",
            f"{mu_pw:g}", "1"]
    return pair, wall


def _wall_geometry(scene) -> list[str]:
    geo = []
    for k, w in enumerate(scene.walls):
        if w.type == "cylinder":
            geo.append(f"zcylinder {w.radius_m:.10g}")
        elif w.type == "plane":
            n = np.asarray(w.normal, float)
            axis = int(np.argmax(np.abs(n)))
            if np.count_nonzero(np.abs(n) > 1e-12) != 1:
                raise NotImplementedError(f"walls[{k}]: a plane with normal {list(w.normal)} has "
                                          "no axis-aligned fix wall/gran counterpart")
            p = w.point_m[axis]
            lo, hi = (f"{p:.10g}", "NULL") if n[axis] > 0 else ("NULL", f"{p:.10g}")
            geo.append(f"{'xyz'[axis]}plane {lo} {hi}")
        elif w.type == "box":
            lo, hi = w.lower_m, w.upper_m
            geo += [f"xplane {lo[0]:.10g} {hi[0]:.10g}", f"yplane {lo[1]:.10g} {hi[1]:.10g}",
                    f"zplane {lo[2]:.10g} {'NULL' if w.roofless else f'{hi[2]:.10g}'}"]
    return geo


def probe_commands(axis_xy, surface_z: float, r_width: float, z_width: float, nr: int, nz: int,
                   every: int, gz: float, out_file: str = "az.txt") -> list[str]:
    """LAMMPS commands for our ``binned_peak`` probe (dem.stages.run_with_probes): the mean
    vertical contact acceleration (gravity excluded) per (r, z) bin, every ``every`` steps,
    written by ``fix ave/chunk`` to ``out_file``.

    The bins are ours exactly (kernels.probes._binned_mean_az): kr = floor(r / r_width),
    kz = floor((surface_z - z) / z_width) with surface_z - z >= 0, chunk id kz nr + kr + 1 (0:
    no bin). LAMMPS' f_z at the end of a step holds the contact and wall forces and the
    gravity of ``fix gravity``: the contact acceleration is f_z / m - g_z."""
    ax, ay = axis_xy
    return [
        f"variable pr_r atom sqrt((x-({ax:.12g}))^2+(y-({ay:.12g}))^2)",
        f"variable pr_dz atom {surface_z:.12g}-z",
        f"variable pr_kr atom floor(v_pr_r/{r_width:.12g})",
        f"variable pr_kz atom floor(v_pr_dz/{z_width:.12g})",
        f"variable pr_id atom (v_pr_dz>=0)*(v_pr_kz<{nz})*(v_pr_kr<{nr})*(v_pr_kz*{nr}+v_pr_kr+1)",
        "compute pr_bins all chunk/atom v_pr_id nchunk every ids every compress no discard yes",
        f"variable pr_az atom fz/mass-({gz:.12g})",
        f"fix pr_ave all ave/chunk {every} 1 {every} pr_bins v_pr_az norm sample ave one "
        f"file {out_file}",
    ]


def read_probe(path, nr: int, nz: int) -> dict:
    """The output of :func:`probe_commands`: per sample, the mean acceleration and count per
    bin; returns {'steps', 'mean' (S, nr, nz), 'count' (S, nr, nz), 'max_down', 'max_up'
    (nr, nz)} with the running extremes of the mean as our probe keeps them (NaN-free bins
    only)."""
    steps, means, counts = [], [], []
    lines = Path(path).read_text().splitlines()
    k = 0
    while k < len(lines):
        ln = lines[k].strip()
        k += 1
        if not ln or ln.startswith("#"):
            continue
        ts, nch, _ = ln.split()[:3]
        nch = int(nch)
        mean = np.full(nr * nz, np.nan)
        cnt = np.zeros(nr * nz)
        for row in lines[k:k + nch]:
            cid, n, val = row.split()[:3]
            cid, n = int(cid), float(n)
            if 1 <= cid <= nr * nz and n > 0:
                mean[cid - 1] = float(val)
                cnt[cid - 1] = n
        k += nch
        steps.append(int(ts))
        # chunk id kz nr + kr + 1 -> [kr, kz]
        means.append(mean.reshape(nz, nr).T)
        counts.append(cnt.reshape(nz, nr).T)
    m = np.array(means)
    with np.errstate(invalid="ignore"):
        max_down = np.where(np.isfinite(m), -m, -np.inf).max(0)
        max_up = np.where(np.isfinite(m), m, -np.inf).max(0)
    return {"steps": np.array(steps), "mean": m, "count": np.array(counts),
            "max_down": max_down, "max_up": max_up}


def write_lammps(scene, x, v, r, m, out_dir, dt: float, skin: float, warmup: int,
                 steps: int, after: tuple[str, ...] = (), before: tuple[str, ...] = ()) -> Path:
    """Write ``bed.data`` and ``in.bench`` into out_dir; returns the input's path.

    x, v: (N, 3) [m], [m/s]; r, m: (N,) [m], [kg] (active particles only); dt [s]; skin [m].
    The input runs ``warmup`` steps, then ``steps`` timed ones (its second "Loop time"), then
    the LAMMPS commands ``after`` (e.g. prints of final velocities, for tests); ``before``: the
    commands set up before the runs (a probe: :func:`probe_commands`)."""
    if scene.cohesion is not None:
        raise NotImplementedError("cohesion: LAMMPS' GRANULAR package has no capillary bridge")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = len(r)
    d = 2.0 * r
    rho = m / (math.pi / 6.0 * d**3)
    pad = 2.0 * float(d.max())
    lo = x.min(0) - pad
    hi = x.max(0) + pad
    for w in scene.walls:  # the box must hold the walls
        if w.type == "cylinder":
            lo[:2] = np.minimum(lo[:2], -w.radius_m - pad)
            hi[:2] = np.maximum(hi[:2], w.radius_m + pad)
    lines = ["dem scene for LAMMPS (dem.lammps)", "", f"{n} atoms", "1 atom types",
             f"{lo[0]:.12g} {hi[0]:.12g} xlo xhi", f"{lo[1]:.12g} {hi[1]:.12g} ylo yhi",
             f"{lo[2]:.12g} {hi[2]:.12g} zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d[i]:.17g} {rho[i]:.17g} {x[i, 0]:.17g} {x[i, 1]:.17g} {x[i, 2]:.17g}"
              for i in range(n)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {v[i, 0]:.17g} {v[i, 1]:.17g} {v[i, 2]:.17g} 0 0 0" for i in range(n)]
    atomic_write_text(out / "bed.data", "\n".join(lines) + "\n")
    pair, wall = _pair_and_walls(scene, float(np.median(m)), float(np.median(r)), float(np.median(m)))
    g = np.asarray(scene.gravity_mps2, float)
    gmag = float(np.linalg.norm(g))
    script = ["# written by dem.lammps from the dem scene " + scene.hash, "units si",
              "atom_style sphere", "atom_modify map array", "boundary f f m",
              "processors * * 1",  # split across the bed, not along the (tall) z axis
              "comm_modify vel yes", "read_data bed.data", pair, "pair_coeff * *",
              f"neighbor {skin:.10g} bin", "neigh_modify delay 0 every 1 check yes",
              "fix integrate all nve/sphere"]
    if gmag > 0:
        gv = g / gmag
        script.append(f"fix gravity all gravity {gmag:.10g} vector {gv[0]:.10g} {gv[1]:.10g} "
                      f"{gv[2]:.10g}")
    for k, geo in enumerate(_wall_geometry(scene)):
        script.append(f"fix wall{k} all wall/gran {' '.join(wall)} {geo}")
    script += [f"timestep {dt:.10g}", "thermo_modify lost ignore", f"thermo {max(steps, 1)}",
               *before, f"run {warmup}", f"run {steps}", *after]
    atomic_write_text(out / "in.bench", "\n".join(script) + "\n")
    return out / "in.bench"


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_loop_times(log: str) -> list[dict]:
    """Every "Loop time of T on P procs for N steps with M atoms" line of a LAMMPS log."""
    return [{"wall_s": float(a), "procs": int(b), "steps": int(c), "atoms": int(d)}
            for a, b, c, d in _LOOP.findall(log)]


def find_lmp() -> str | None:
    """The ``lmp`` executable of the ``bench`` extra (beside this Python, or on PATH)."""
    here = Path(sys.executable).parent / "lmp"
    return str(here) if here.exists() else shutil.which("lmp")


def run_lammps(in_path, ranks: int = 1, timeout: float = 1800.0, min_runs: int = 2) -> dict:
    """Run an input written by :func:`write_lammps` on ``ranks`` MPI ranks (one OpenMP thread
    each); returns the timed run's loop time, steps and atoms, and particle-steps per second.
    Raises RuntimeError with the log's tail if LAMMPS fails."""
    lmp = find_lmp()
    if lmp is None:
        raise RuntimeError("no lmp executable: pip install -e '.[bench]' (PyPI lammps[mpi])")
    in_path = Path(in_path)
    cmd = [lmp, "-in", in_path.name, "-log", "log.lammps", "-screen", "none"]
    if ranks > 1:
        mpiexec = Path(lmp).parent / "mpiexec"
        cmd = [str(mpiexec) if mpiexec.exists() else "mpiexec", "-n", str(ranks), *cmd]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=in_path.parent, env=env, capture_output=True, text=True,
                       timeout=timeout)
    wall = time.perf_counter() - t0
    log = (in_path.parent / "log.lammps")
    text = log.read_text() if log.exists() else ""
    loops = parse_loop_times(text)
    if p.returncode != 0 or len(loops) < min_runs:
        tail = "\n".join((text or p.stdout + p.stderr).splitlines()[-15:])
        raise RuntimeError(f"LAMMPS failed on {in_path} (exit {p.returncode}):\n{tail}")
    timed = loops[-1]
    return {**timed, "ranks": ranks, "process_wall_s": wall,
            "particle_steps_per_s": timed["atoms"] * timed["steps"] / timed["wall_s"],
            "lammps_version": _version(text)}


def _version(log: str) -> str:
    m = re.search(r"LAMMPS \(([^)]*)\)", log)
    return m.group(1) if m else "unknown"


def impact_in_lammps(bed_path, impact_npz, out_dir, ranks: int = 2,
                     timeout: float = 3600.0) -> dict:
    """One of our impacts, rerun in LAMMPS from the same bed: the bed's checkpoint (positions,
    velocities), the projectile where and how fast ours started (``projectile_start_m``,
    ``speed_mps`` of the impact file), the scene's law, walls, gravity and time step, for the
    same duration, with our binned probe (:func:`probe_commands`, the impact's own bins).

    Returns {'max_down' (nr, nz) [m/s2], 'max_up', 'probe' (read_probe), the run's timing}."""
    import json

    from .scene import parse_scene

    with np.load(bed_path, allow_pickle=False) as z:
        text = str(z["scene_toml"])
        x, v, r, m = (np.asarray(z[k], float) for k in ("x", "v", "r", "m"))
        active = np.asarray(z["active"], bool)
    scene = parse_scene(json.loads(text), text)
    with np.load(impact_npz, allow_pickle=False) as imp:
        p0 = np.asarray(imp["projectile_start_m"], float)
        speed = float(imp["speed_mps"])
        dt = float(imp["dt_s"])
        steps = int(imp["steps"])
        nr, nz = imp["max_down"].shape
        axis = np.asarray(imp["axis_xy_m"], float)
        zs = float(imp["surface_z_m"])
        rw, zw = float(imp["r_width_m"]), float(imp["z_width_m"])
    d = scene.particles.diameter_m
    x = np.vstack([x[active], p0[None]])
    v = np.vstack([v[active], [[0.0, 0.0, -speed]]])
    r = np.append(r[active], 0.5 * d)
    m = np.append(m[active], scene.particles.mean_mass_kg)
    bp = scene.probes.get("binned_peak")
    every = bp.every if bp is not None else 5
    gz = float(scene.gravity_mps2[2])
    probe = probe_commands(axis, zs, rw, zw, nr, nz, every, gz)
    skin = 0.2 * d  # the engine's default Verlet skin
    inp = write_lammps(scene, x, v, r, m, out_dir, dt, skin, 0, steps, before=tuple(probe))
    run = run_lammps(inp, ranks=ranks, timeout=timeout)
    res = read_probe(Path(out_dir) / "az.txt", nr, nz)
    return {"max_down": res["max_down"], "max_up": res["max_up"], "probe": res, **run}
