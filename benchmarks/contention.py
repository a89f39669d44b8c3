"""The engine on a shared machine: idle, and beside one CPU-bound process, alternating.

Sections (each prints its figures; all go to reports/benchmarks/contention.json with the CPU):

1. ``sweep``: on an idle machine, steps per second of dense scenes of 216-15,625 particles on
   1 and 2 threads (what sets dem.threads.SERIAL_BELOW);
2. ``tiny``: a 2-particle scene, default threads against one thread, idle and busy (target:
   within 2x of one thread);
3. ``quick``: ``dem reproduce --preset quick`` as a whole process, idle and busy, alternating
   (target: the busy run within 2.5x of the idle one);
4. ``paper``: the paper bed's impact phase (steps 200-2200 after the projectile, as
   benchmarks/dem_throughput.py), the default (governed) threads and a fixed two, idle and
   busy; and idle, default against fixed two (target: the default not slower by more than 3 %).

The busy process is a Python loop in a separate process (one core's worth of work).

    python benchmarks/contention.py [--repeat 3] [--bed BED_NPZ] [--skip sweep,quick,...]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.startup import cpu_model  # noqa: E402

PY = sys.executable
DEM = str(Path(PY).parent / "dem")


def _burn(stop):
    x = 0
    while not stop.is_set():
        for i in range(200_000):
            x += i * i


class Busy:
    """One CPU-bound process beside the measurement, while the block runs."""

    def __enter__(self):
        self.stop = multiprocessing.Event()
        self.p = multiprocessing.Process(target=_burn, args=(self.stop,), daemon=True)
        self.p.start()
        time.sleep(0.3)
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.p.join(5)
        if self.p.is_alive():
            self.p.terminate()


def _in_child(code: str) -> dict:
    """Run a measurement in a fresh process (its own numba thread pool); JSON on its stdout."""
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return json.loads(r.stdout.strip().splitlines()[-1])


SWEEP = """
import json, time, sys, numpy as np
sys.path.insert(0, {root!r})
from dem.scene import parse_scene
from dem.simulation import Simulation
from dem.state import State
n, th = {n}, {th}
side = int(round(n ** (1 / 3))); d = 0.01; a = 0.995 * d
g = np.arange(side) * a
X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + d
L = side * a + 2 * d
doc = {{"particles": {{"diameter_m": d, "mass_kg": 1e-3, "count": len(x)}},
       "contact": {{"law": "hooke", "stiffness_Npm": 2e7, "restitution": 0.9}},
       "gravity": {{"vector_mps2": [0, 0, 0]}},
       "walls": [{{"type": "box", "lower_m": [0.5 * d] * 3, "upper_m": [L, L, L]}}],
       "time": {{"dt_s": 3e-7}}}}
sc = parse_scene(doc, json.dumps(doc))
rng = np.random.default_rng(1)
best = 1e9
for _ in range(3):
    st = State.new(x, np.full(len(x), d / 2), np.full(len(x), 1e-3), v=rng.normal(0, 0.05, x.shape))
    sim = Simulation(sc, st, threads=th)
    sim.run(50)
    t0 = time.perf_counter(); sim.run({steps}); best = min(best, (time.perf_counter() - t0) / {steps})
print(json.dumps({{"n": len(x), "threads": th, "s_per_step": best}}))
"""

TINY = """
import json, time, sys, numpy as np
sys.path.insert(0, {root!r})
from dem.scene import parse_scene
from dem.simulation import Simulation
from dem.state import State
doc = {{"particles": {{"diameter_m": 0.01, "mass_kg": 1e-3, "count": 2}},
       "contact": {{"law": "hooke", "stiffness_Npm": 2e5, "restitution": 0.8}},
       "walls": [{{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]}}],
       "time": {{"dt_fraction": 0.03, "max_speed_mps": 2.0}}}}
sc = parse_scene(doc, json.dumps(doc))
x = np.array([[0.0, 0, 0.006], [0.0, 0, 0.0165]])
th = {th}
sim = Simulation(sc, State.new(x, np.full(2, 0.005), np.full(2, 1e-3)), threads=th)
sim.run(500)
t0 = time.perf_counter(); sim.run(20000); dt = (time.perf_counter() - t0) / 20000
print(json.dumps({{"threads": th if th else "default", "s_per_step": dt,
                  "governor": sim.governor.describe()}}))
"""

PAPER = """
import json, sys, time
sys.path.insert(0, {root!r})
from benchmarks.dem_throughput import impact_start
from dem.stages import run_with_probes
th = {th}
sc, sim, pos, zs = impact_start({bed!r}, {count}, "hooke", threads=th)
run_with_probes(sim, 200, pos[:2], zs)
t0 = time.perf_counter()
run_with_probes(sim, {steps}, pos[:2], zs)
wall = time.perf_counter() - t0
print(json.dumps({{"threads": th if th else "default", "wall_s": wall,
                  "particle_steps_per_s": sim.state.n * {steps} / wall,
                  "governor": sim.governor.describe()}}))
"""


def sweep(repeat: int) -> list[dict]:
    rows = []
    for n in (216, 512, 1000, 2197, 4096, 8000, 15625):
        res = {th: _in_child(SWEEP.format(root=str(ROOT), n=n, th=th, steps=600))["s_per_step"]
               for th in (1, 2)}
        rows.append({"n": n, "s_per_step_1": res[1], "s_per_step_2": res[2],
                     "speedup_2_over_1": res[1] / res[2]})
        print(f"[sweep] n = {n:6d}: 1 thread {res[1] * 1e3:.4f} ms/step, 2 threads "
              f"{res[2] * 1e3:.4f} ms/step, 2/1 = {res[1] / res[2]:.2f}", flush=True)
    return rows


def tiny(repeat: int) -> dict:
    out = {}
    for label, busy in (("idle", False), ("busy", True)):
        vals = {"default": [], "1": []}
        for _ in range(repeat):
            for th, key in ((None, "default"), (1, "1")):
                if busy:
                    with Busy():
                        vals[key].append(_in_child(TINY.format(root=str(ROOT), th=th))["s_per_step"])
                else:
                    vals[key].append(_in_child(TINY.format(root=str(ROOT), th=th))["s_per_step"])
        med = {k: statistics.median(v) for k, v in vals.items()}
        out[label] = {"default_s_per_step": med["default"], "one_thread_s_per_step": med["1"],
                      "ratio_default_over_one": med["default"] / med["1"]}
        print(f"[tiny] {label}: default {med['default'] * 1e6:.2f} us/step, one thread "
              f"{med['1'] * 1e6:.2f} us/step: ratio {med['default'] / med['1']:.2f} (target <= 2)",
              flush=True)
    return out


def quick(repeat: int) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="dem-quick-"))
    times = {"idle": [], "busy": []}
    for k in range(repeat):
        for label in ("idle", "busy"):
            out = tmp / f"{label}_{k}"
            cmd = [DEM, "reproduce", "--preset", "quick", "--out", str(out), "--report",
                   str(tmp / f"rep_{label}_{k}"), "--quiet"]
            t0 = time.perf_counter()
            if label == "busy":
                with Busy():
                    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
            else:
                r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
            if r.returncode not in (0, 1):
                raise RuntimeError(r.stderr[-2000:])
            times[label].append(time.perf_counter() - t0)
            print(f"[quick] {label} run {k + 1}: {times[label][-1]:.1f} s", flush=True)
    ratios = [b / i for i, b in zip(times["idle"], times["busy"], strict=True)]
    res = {"idle_s": times["idle"], "busy_s": times["busy"],
           "ratio_median": statistics.median(ratios), "target": 2.5}
    print(f"[quick] busy / idle: {res['ratio_median']:.2f} (target <= 2.5)", flush=True)
    return res


def paper(repeat: int, bed: str, count: int, steps: int) -> dict:
    runs = {}
    for label in ("idle", "busy"):
        for th in (None, 2):
            key = f"{label}_{'default' if th is None else 'fixed2'}"
            runs[key] = []
    for _ in range(repeat):
        for label in ("idle", "busy"):
            for th in (None, 2):
                key = f"{label}_{'default' if th is None else 'fixed2'}"
                code = PAPER.format(root=str(ROOT), th=th, bed=bed, count=count, steps=steps)
                if label == "busy":
                    with Busy():
                        r = _in_child(code)
                else:
                    r = _in_child(code)
                runs[key].append(r["particle_steps_per_s"])
                print(f"[paper] {key}: {r['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s "
                      f"({r['governor']['steps_at']})", flush=True)
    best = {k: max(v) for k, v in runs.items()}
    res = {"runs": runs, "best": best,
           "idle_default_over_fixed2": best["idle_default"] / best["idle_fixed2"],
           "busy_over_idle_default": best["busy_default"] / best["idle_default"],
           "busy_over_idle_fixed2": best["busy_fixed2"] / best["idle_fixed2"]}
    print(f"[paper] idle, default / fixed 2 threads: {res['idle_default_over_fixed2']:.3f} "
          f"(target >= 0.97); busy / idle: default {res['busy_over_idle_default']:.2f}, fixed 2 "
          f"{res['busy_over_idle_fixed2']:.2f}", flush=True)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bed", default=None, help="the paper bed's bed.npz (default: "
                                                "benchmarks/.cache, made if missing)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--skip", default="", help="sections to skip: sweep,tiny,quick,paper")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    skip = set(filter(None, a.skip.split(",")))
    res = {"cpu": cpu_model(), "cores": os.cpu_count(), "affinity": len(os.sched_getaffinity(0)),
           "repeat": a.repeat}
    prev = a.out / "contention.json"
    if prev.exists():  # sections not run this time are kept from the previous run
        res.update({k: v for k, v in json.loads(prev.read_text()).items()
                    if k in ("sweep", "tiny", "quick", "paper")})
    if "sweep" not in skip:
        res["sweep"] = sweep(a.repeat)
    if "tiny" not in skip:
        res["tiny"] = tiny(a.repeat)
    if "quick" not in skip:
        res["quick"] = quick(a.repeat)
    if "paper" not in skip:
        bed = a.bed
        if bed is None:
            from benchmarks.dem_throughput import make_bed

            bed = str(make_bed(32768, ROOT / "benchmarks" / ".cache"))
        with np.load(bed) as z:
            count = int((z["kind"] == 0).sum())
        res["paper"] = paper(a.repeat, bed, count, a.steps)
    a.out.mkdir(parents=True, exist_ok=True)
    from labkit.atomic import atomic_write_text

    atomic_write_text(a.out / "contention.json", json.dumps(res, indent=2, default=float) + "\n")
    print(f"written: {a.out / 'contention.json'} ({res['cpu']})")


if __name__ == "__main__":
    main()
