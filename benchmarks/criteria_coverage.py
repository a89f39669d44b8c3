"""Which criterion the shots prefer, and whether k's interval covers, on campaigns whose
generating criterion is known (issue 24).

Campaigns from the independent generator of the tests
(tests/independent_campaigns.py: ``criterion_campaign``: 60 plateau shots, half-sine pulses of
durations log-uniform in 0.25-1 ms (4x), true k = 0.034, threshold scatter s, theta_m
measured 15 times; the newmark outcome from the closed-form half-sine slide, D_c = 10 nm).
Each shot's record is the pulse sampled at 50 kS/s with 6 mm/s2 white noise, tabulated by
labkit.model.pulse_features, and every criterion is fitted (labkit.model.compare_criteria).
A third family has one duration (1 ms) for every shot, generated under newmark.

    python benchmarks/criteria_coverage.py [--campaigns 40] [--scatter 0.02] [--shots 60]

Prints, per family: how often each criterion is preferred, how often the output says the
criteria cannot be told apart, and how often each criterion's 68 % interval holds the true k;
writes reports/benchmarks/criteria_coverage.json (with the CPU model).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from labkit.atomic import atomic_write_text  # noqa: E402
from labkit.model import CRITERIA, compare_criteria, pulse_features  # noqa: E402
from tests.independent_campaigns import criterion_campaign  # noqa: E402

P68 = math.erf(1 / math.sqrt(2))
FS = 5e4
NOISE = 6e-3


def records(alpha, tau, rng, length_s=5e-3):
    """Each shot's record from its onset: the half-sine, then rest, with white noise."""
    t = np.arange(int(round(length_s * FS))) / FS
    out = []
    for a, T in zip(alpha, tau, strict=True):
        x = np.where(t < T, a * np.sin(np.pi * t / T), 0.0) + rng.normal(0, NOISE, t.size)
        out.append(pulse_features(x, FS))
    return out


def one_family(name, gen, durations, n, seed, k, s, d_c, n_shots=60):
    rng = np.random.default_rng(seed)
    pref = {c: 0 for c in CRITERIA}
    indistinct = 0
    cover = {c: [] for c in CRITERIA}
    bounded = {c: 0 for c in CRITERIA}
    for _ in range(n):
        alpha, tau, th, y, tm, sem = criterion_campaign(rng, gen, k=k, s=s, d_c=d_c,
                                                        durations=durations, n_shots=n_shots)
        cmp = compare_criteria(records(alpha, tau, rng), th, y, tm, theta_m_err_deg=sem)
        pref[cmp["preferred"]] += 1
        indistinct += not cmp["distinguishable"]
        for c, f in cmp["criteria"].items():
            cover[c].append(f["k_low"] <= k <= f["k_high"])
            bounded[c] += not math.isfinite(f["k_high"]) or bool(f.get("k_high_assumed"))
    row = {"family": name, "generator": gen, "durations_s": list(durations), "n": n,
           "shots_per_campaign": n_shots,
           "preferred": {c: v / n for c, v in pref.items()},
           "indistinguishable": indistinct / n,
           "coverage": {c: float(np.mean(v)) for c, v in cover.items()},
           "k_bounded_below_only": {c: v / n for c, v in bounded.items()},
           "binomial_sd": math.sqrt(P68 * (1 - P68) / n)}
    print(f"{name:22s} n = {n}: preferred " + ", ".join(
        f"{c} {v:.2f}" for c, v in row["preferred"].items())
        + f"; cannot tell apart {row['indistinguishable']:.2f}; k covered ({gen}'s interval) "
        f"{row['coverage'][gen]:.2f} (nominal {P68:.2f} +/- {row['binomial_sd']:.2f}); "
        "others " + ", ".join(f"{c} {v:.2f}" for c, v in row["coverage"].items() if c != gen),
        flush=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaigns", type=int, default=40)
    ap.add_argument("--scatter", type=float, default=0.02)
    ap.add_argument("--k", type=float, default=0.034)
    ap.add_argument("--critical-displacement", type=float, default=1e-8)
    ap.add_argument("--seed", type=int, default=24)
    ap.add_argument("--shots", type=int, default=60, help="shots per campaign")
    ap.add_argument("--families", default="peak,newmark,newmark-1ms",
                    help="which families, of peak,newmark,newmark-1ms")
    ap.add_argument("--name", default="criteria_coverage", help="output file's stem")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    from benchmarks.startup import cpu_model

    out = {"k_true": a.k, "scatter_mps2": a.scatter, "critical_displacement_m":
           a.critical_displacement, "cpu": cpu_model(), "nominal": P68, "rows": []}
    t0 = time.perf_counter()
    fams = [("peak, 0.25-1 ms", "peak", (0.25e-3, 1e-3)),
            ("newmark, 0.25-1 ms", "newmark", (0.25e-3, 1e-3)),
            ("newmark, 1 ms only", "newmark", (1e-3, 1e-3))]
    keys = ["peak", "newmark", "newmark-1ms"]
    want = a.families.split(",")
    for i, (name, gen, dur) in enumerate(fams):
        if keys[i] not in want:
            continue
        out["rows"].append(one_family(name, gen, dur, a.campaigns, [a.seed, i], a.k,
                                      a.scatter, a.critical_displacement, a.shots))
    out["wall_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    out["shots_per_campaign"] = a.shots
    path = a.out / f"{a.name}.json"
    atomic_write_text(path, json.dumps(out, indent=2) + "\n")
    print(f"written: {path} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
