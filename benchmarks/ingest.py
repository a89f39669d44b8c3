"""Ingest throughput: `labkit ingest` against a bare pandas.read_csv of the same files.

The bare parse is one process; ``labkit ingest`` reduces shots in one worker process per core
(the default), and is also timed in one process so both figures are on record.

1,000 shots of 0.2 s at 50 kS/s, written as lab CSV (time_s,accel_mps2). Prints shots per
second for both and the overhead of ours over the bare parse (target: at most 25 %), and
writes reports/benchmarks/ingest.json and ingest.csv.

    python benchmarks/ingest.py [--shots 1000] [--repeat 3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from labkit import __version__
from labkit.atomic import atomic_write_text
from labkit.campaign import ingest_campaign, write_ingest
from labkit.synth import SynthConfig, synth_waveform

ROOT = Path(__file__).resolve().parents[1]


def make_campaign(root: Path, n: int, duration_s: float = 0.2, seed: int = 0) -> list[Path]:
    cfg = SynthConfig(duration_s=duration_s)
    rng = np.random.default_rng(seed)
    (root / "waveforms").mkdir(parents=True, exist_ok=True)
    files, rows = [], []
    for i in range(n):
        t, x = synth_waveform(float(rng.gamma(7.47, 1.098)), float(rng.uniform(5e-3, 10e-3)),
                              cfg, rng)
        p = root / "waveforms" / f"s{i:05d}.csv"
        body = np.column_stack([t, x])
        with open(p, "w") as fh:
            fh.write("time_s,accel_mps2\n")
            np.savetxt(fh, body, fmt="%.9g", delimiter=",")
        files.append(p)
        rows.append({"run_id": f"s{i:05d}", "W": 0.01, "theta_deg": 30.0, "outcome": "crater",
                     "waveform": f"waveforms/{p.name}"})
    pd.DataFrame(rows).to_csv(root / "runs.csv", index=False)
    (root / "theta_m.csv").write_text("W,theta_m_deg\n0.01,68.4\n")
    (root / "campaign.toml").write_text(
        "[setup]\ngrain_diameter_mm = 0.4\ncontainer_width_mm = 98\ncontainer_length_mm = 148\n"
        "layer_thickness_mm = 28\nprojectile_diameter_mm = 6\nprojectile_mass_g = 0.11\n"
        "impact_speed_mps = 32.0\nimpact_speed_err_mps = 0.6\n[accelerometer]\n"
        "sampling_rate_hz = 50000\n")
    return files


def bare_parse(files) -> float:
    t0 = time.perf_counter()
    for p in files:
        df = pd.read_csv(p)
        _ = df.to_numpy()
    return time.perf_counter() - t0


def ours(root, out, workers=None) -> float:
    t0 = time.perf_counter()
    res = ingest_campaign(root, progress=False, workers=workers)
    write_ingest(res, out)
    assert res.n_rejected == 0 and len(res.shots) > 0
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shots", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, default=None, help="keep the generated campaign here")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="labkit-bench-"))
    root = a.keep or tmp / "campaign"
    try:
        files = make_campaign(root, a.shots)
        # warm the page cache and imports once, then interleave the two, best of `repeat`
        bare_parse(files[:50])
        ours_t, bare_t, serial_t = [], [], []
        for _ in range(a.repeat):
            bare_t.append(bare_parse(files))
            ours_t.append(ours(root, tmp / "out"))
            serial_t.append(ours(root, tmp / "out", workers=1))
        b, o, s1 = min(bare_t), min(ours_t), min(serial_t)
        result = {
            "shots": a.shots, "samples_per_shot": 10_000, "format": "time_s,accel_mps2",
            "bare_read_csv_shots_per_s": a.shots / b, "labkit_ingest_shots_per_s": a.shots / o,
            "bare_read_csv_s": b, "labkit_ingest_s": o, "overhead_fraction": o / b - 1.0,
            "target_overhead_fraction": 0.25, "repeat": a.repeat, "all_bare_s": bare_t,
            "all_ingest_s": ours_t, "workers": os.cpu_count(),
            "labkit_ingest_1_worker_shots_per_s": a.shots / s1, "labkit_ingest_1_worker_s": s1,
            "overhead_fraction_1_worker": s1 / b - 1.0, "all_ingest_1_worker_s": serial_t,
            "labkit": __version__, "pandas": pd.__version__,
            "python": platform.python_version(), "machine": platform.machine(),
            "processor": platform.processor(),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"bare pandas.read_csv : {result['bare_read_csv_shots_per_s']:8.1f} shots/s "
          f"({b:.2f} s for {a.shots})")
    print(f"labkit ingest        : {result['labkit_ingest_shots_per_s']:8.1f} shots/s "
          f"({o:.2f} s for {a.shots})")
    print(f"labkit ingest, 1 proc: {result['labkit_ingest_1_worker_shots_per_s']:8.1f} shots/s "
          f"({s1:.2f} s for {a.shots})")
    print(f"overhead             : {100 * result['overhead_fraction']:+.1f} % with "
          f"{os.cpu_count()} worker processes (target <= +25 %), "
          f"{100 * result['overhead_fraction_1_worker']:+.1f} % in one process")
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "ingest.json", json.dumps(result, indent=2) + "\n")
    atomic_write_text(a.out / "ingest.csv", pd.DataFrame([{k: v for k, v in result.items()
                                                           if not isinstance(v, list)}]).to_csv(index=False))
    print(f"written: {a.out / 'ingest.json'}")
    return result


if __name__ == "__main__":
    main()
