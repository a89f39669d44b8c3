"""Start-up and whole-process costs of labkit, as ratios against a bare Python process.

Three pairs, each timed as whole processes, A and B alternating, median of ``--repeat`` (5):

1. ``labkit --version`` and ``labkit --help`` against ``python -c "import numpy"``
   (target: within 2x);
2. ``labkit pick FILE`` (a 0.2 s miniSEED shot at 50 kS/s) against a bare Python process that
   reads the same file with ``obspy.read`` (target: within 1.5x);
3. ``labkit ingest`` of 500 canonical 0.2 s shots (``time_s,accel_mps2``) against a bare
   Python loop that reads the same files with ``pandas.read_csv`` (target: within 1.5x).

Each pair is timed idle and beside one CPU-bound process (a shared laptop or node: the
``--busy`` section, on by default), and the figures go to ``reports/benchmarks/startup.json``
with the CPU model.

    python benchmarks/startup.py [--repeat 5] [--shots 500] [--no-busy]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dem.threads import cpu_model  # noqa: F401 (one definition; the other benchmarks import it here)

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
LABKIT = str(Path(PY).parent / "labkit")


def make_inputs(root: Path, n_shots: int) -> tuple[Path, Path]:
    """A miniSEED shot and a campaign of ``n_shots`` canonical CSV shots."""
    import numpy as np
    import pandas as pd
    from obspy import Trace

    from labkit.synth import SynthConfig, synth_waveform

    cfg = SynthConfig(duration_s=0.2)
    rng = np.random.default_rng(5)
    t, x = synth_waveform(8.0, 7e-3, cfg, rng)
    tr = Trace(data=x)
    tr.stats.sampling_rate = cfg.sampling_rate_hz
    mseed = root / "shot.mseed"
    tr.write(str(mseed), format="MSEED", encoding="FLOAT64")
    camp = root / "campaign"
    (camp / "waveforms").mkdir(parents=True)
    rows = []
    for i in range(n_shots):
        t, x = synth_waveform(float(rng.gamma(7.47, 1.098)), float(rng.uniform(5e-3, 10e-3)),
                              cfg, rng)
        p = camp / "waveforms" / f"s{i:05d}.csv"
        with open(p, "w") as fh:
            fh.write("time_s,accel_mps2\n")
            np.savetxt(fh, np.column_stack([t, x]), fmt="%.9g", delimiter=",")
        rows.append({"run_id": f"s{i:05d}", "W": 0.01, "theta_deg": 30.0, "outcome": "crater",
                     "waveform": f"waveforms/{p.name}"})
    pd.DataFrame(rows).to_csv(camp / "runs.csv", index=False)
    (camp / "theta_m.csv").write_text("W,theta_m_deg\n0.01,68.4\n")
    (camp / "campaign.toml").write_text(
        "[setup]\ngrain_diameter_mm = 0.4\ncontainer_width_mm = 98\ncontainer_length_mm = 148\n"
        "layer_thickness_mm = 28\nprojectile_diameter_mm = 6\nprojectile_mass_g = 0.11\n"
        "impact_speed_mps = 32.0\nimpact_speed_err_mps = 0.6\n[accelerometer]\n"
        "sampling_rate_hz = 50000\n")
    return mseed, camp


def _run(cmd) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{cmd} exited {r.returncode}: {r.stderr.decode()[-400:]}")
    return dt


def pair(a, b, repeat: int) -> dict:
    """Whole-process wall times of commands a and b, alternating after one warm-up each."""
    _run(a)
    _run(b)
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(_run(a))
        tb.append(_run(b))
    ratios = [x / y for x, y in zip(ta, tb, strict=True)]
    return {"a_s": ta, "b_s": tb, "a_median_s": statistics.median(ta),
            "b_median_s": statistics.median(tb), "ratio_median": statistics.median(ratios)}


def _burn(stop):
    x = 0
    while not stop.is_set():
        for i in range(100_000):
            x += i * i


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--shots", type=int, default=500)
    ap.add_argument("--no-busy", action="store_true", help="skip the run beside a busy core")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="labkit-startup-"))
    try:
        mseed, camp = make_inputs(tmp, a.shots)
        bare_read = [PY, "-c", f"import obspy; obspy.read({str(mseed)!r})"]
        bare_loop = [PY, "-c", "import glob, pandas\n"
                     f"for f in sorted(glob.glob({str(camp / 'waveforms' / '*.csv')!r})):\n"
                     "    pandas.read_csv(f).to_numpy()"]
        cases = {
            "version": ([LABKIT, "--version"], [PY, "-c", "import numpy"], 2.0),
            "help": ([LABKIT, "--help"], [PY, "-c", "import numpy"], 2.0),
            "pick": ([LABKIT, "pick", str(mseed)], bare_read, 1.5),
            "ingest": ([LABKIT, "ingest", str(camp), "--out", str(tmp / "out"), "--quiet"],
                       bare_loop, 1.5),
        }
        sections = {"idle": None} if a.no_busy else {"idle": None, "one_busy_core": True}
        result = {"cpu": cpu_model(), "cores": os.cpu_count(),
                  "affinity": len(os.sched_getaffinity(0)), "python": platform.python_version(),
                  "repeat": a.repeat, "shots": a.shots, "sections": {}}
        for name, busy in sections.items():
            stop = burner = None
            if busy:
                stop = multiprocessing.Event()
                burner = multiprocessing.Process(target=_burn, args=(stop,), daemon=True)
                burner.start()
            try:
                rows = {}
                for case, (ca, cb, target) in cases.items():
                    r = pair(ca, cb, a.repeat)
                    r.update(target_ratio=target, met=r["ratio_median"] <= target,
                             a=" ".join(Path(c).name if i == 0 else c for i, c in
                                        enumerate(ca))[:160],
                             b=" ".join(cb)[:160])
                    rows[case] = r
                    print(f"[{name}] {case:8s} labkit {r['a_median_s']:6.3f} s, bare "
                          f"{r['b_median_s']:6.3f} s: ratio {r['ratio_median']:.2f} (target "
                          f"<= {target:g}: {'met' if r['met'] else 'NOT met'})", flush=True)
            finally:
                if burner is not None:
                    stop.set()
                    burner.join(5)
            result["sections"][name] = rows
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    a.out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from labkit.atomic import atomic_write_text

    atomic_write_text(a.out / "startup.json", json.dumps(result, indent=2) + "\n")
    print(f"written: {a.out / 'startup.json'} ({result['cpu']})")
    return result


if __name__ == "__main__":
    main()
