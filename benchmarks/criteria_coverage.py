"""Which criterion the shots prefer, and whether k's interval covers, on campaigns whose
generating criterion is known (issue 24).

Campaigns from the independent generator of the tests
(tests/independent_campaigns.py: ``criterion_campaign``: 60 plateau shots, half-sine pulses of
durations log-uniform in a range, true k = 0.034, threshold scatter s, theta_m measured 15
times; the newmark outcome from the closed-form half-sine slide, D_c = 10 nm). Each shot's
record is the pulse sampled at 50 kS/s with 6 mm/s2 white noise, tabulated by
labkit.model.pulse_features, and every criterion is fitted (labkit.model.compare_criteria).

Each family is a generating criterion, a range of durations and a design: the inclinations
the lab shoots at, in degrees below theta_m (tests/independent_campaigns.py's
CRITERION_DESIGNS, which the tests use too). A lab shoots where the outcome changes; under the
sliding block at D_c = 10 nm the boundary lies nearer theta_m than under the peak (a slide of
10 nm needs k alpha_peak 1.2-3.2 times a_c for pulses of 1-0.25 ms and 7-13 times for 0.1 ms,
at alpha_peak 5-11 m/s2), so the design
that straddles it is 0.05-2 deg below theta_m, the peak's 0.2-4 deg. The families:

- ``peak``: the peak criterion, 0.1-1 ms (the lab's range, 10x), 0.2-4 deg;
- ``newmark``: the sliding block, 0.1-1 ms, 0.05-2 deg;
- ``newmark-4x``: the sliding block, 0.25-1 ms (the issue's smallest spread, 4x), 0.05-2 deg;
- ``newmark-0.2deg``: 0.25-1 ms at the peak's design (0.2-4 deg), where most shots lie far
  from the slide's boundary (the design measured before 2026-12-18);
- ``newmark-1ms``: one duration (1 ms) for every shot, 0.05-2 deg: nothing tells the
  criteria apart;
- ``angle``: the inclination alone (issue 35: the layer gives way within 1.5 deg of theta_m,
  sd 0.2 deg, whatever the pulse), 0.05-3 deg below;
- ``newmark-adaptive``, ``peak-adaptive``, ``angle-adaptive`` (tests/independent_campaigns.py's
  ADAPTIVE_DESIGNS): 20 shots of that criterion's design above, then four rounds of 10 placed
  by labkit's adaptive design (labkit.model.design.suggest_shots: each round refits the
  criteria and shoots where they disagree most; a shot repeats a recorded shot's duration,
  with a fresh amplitude, at the suggested inclination; where nothing is suggested the round
  falls back to the family's own design, counted as ``undesigned_shots``).

    python benchmarks/criteria_coverage.py [--campaigns 40] [--workers 2] [--families ...]

Prints, per family: how often each criterion is preferred, how often the output says the
criteria cannot be told apart, and how often each criterion's 68 % interval holds the true k;
writes reports/benchmarks/criteria_coverage.json (with the CPU model and the wall time).
Campaign i of family j is drawn from its own seed [seed, j, i], so the rows do not depend on
the number of workers.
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
from labkit.model.design import suggest_shots  # noqa: E402
from tests.independent_campaigns import (  # noqa: E402
    ADAPTIVE_DESIGNS,
    CRITERION_DESIGNS,
    alpha_draws,
    criterion_campaign,
    criterion_outcomes,
)

FAMILIES = {**{k: v + (None, 0) for k, v in CRITERION_DESIGNS.items()}, **ADAPTIVE_DESIGNS}

P68 = math.erf(1 / math.sqrt(2))

#: The criteria with a k (the inclination alone has none).
K_CRITERIA = tuple(c for c in CRITERIA if c != "angle")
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


def one_campaign(args):
    """Draw campaign ``i`` of family ``j`` from its own seed and compare the criteria."""
    seed, j, i, gen, durations, below, first, rounds, k, s, d_c, n_shots = args
    rng = np.random.default_rng([seed, j, i])
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, gen, k=k, s=s, d_c=d_c,
                                                    durations=durations,
                                                    n_shots=first or n_shots, below_deg=below)
    feats = records(alpha, tau, rng)
    undesigned = 0
    for r in range(rounds):  # the adaptive design: refit, shoot where the criteria disagree
        per = (n_shots - len(y)) // (rounds - r)
        cmp = compare_criteria(feats, th, y, tm, theta_m_err_deg=sem)
        nxt = suggest_shots(cmp, feats, tm, per, rng)["shots"]
        if nxt:
            t_new = tau[[x["index"] for x in nxt]]
            th_new = np.array([x["theta_deg"] for x in nxt])
        else:  # nothing suggested (the criteria predict alike): the lab's own design
            undesigned += per
            t_new = np.exp(rng.uniform(math.log(durations[0]), math.log(durations[1]), per))
            th_new = tm - rng.uniform(below[0], below[1], per)
        a_new = alpha_draws(rng, per)
        y = np.r_[y, criterion_outcomes(rng, gen, a_new, t_new, th_new, k, s, d_c)]
        feats += records(a_new, t_new, rng)
        alpha, tau, th = np.r_[alpha, a_new], np.r_[tau, t_new], np.r_[th, th_new]
    cmp = compare_criteria(feats, th, y, tm, theta_m_err_deg=sem)
    return {"preferred": cmp["preferred"], "distinguishable": cmp["distinguishable"],
            "peak_or_time_course": cmp["peak_or_time_course"]["preferred"] or "cannot tell",
            "collapses": int(np.sum(y)), "undesigned_shots": undesigned,
            "delta_aic": cmp["delta_aic"],
            "covered": {c: bool(f["k_low"] <= k <= f["k_high"])
                        for c, f in cmp["criteria"].items() if c in K_CRITERIA},
            "bounded": {c: bool(not math.isfinite(f["k_high"]) or f.get("k_high_assumed"))
                        for c, f in cmp["criteria"].items() if c in K_CRITERIA}}


def summarise(name, gen, durations, below, first, rounds, results, n_shots):
    n = len(results)
    row = {"family": name, "generator": gen, "durations_s": list(durations),
           "below_theta_m_deg": list(below), "n": n, "shots_per_campaign": n_shots,
           "adaptive": ({"first_shots": first, "rounds": rounds} if rounds else None),
           "collapses_per_campaign": [min(r["collapses"] for r in results),
                                      float(np.median([r["collapses"] for r in results])),
                                      max(r["collapses"] for r in results)],
           "preferred": {c: sum(r["preferred"] == c for r in results) / n for c in CRITERIA},
           "indistinguishable": sum(not r["distinguishable"] for r in results) / n,
           "undesigned_shots": sum(r["undesigned_shots"] for r in results),
           "peak_or_time_course": {v: sum(r["peak_or_time_course"] == v for r in results) / n
                                   for v in ("peak", "time course", "cannot tell")},
           "coverage": {c: float(np.mean([r["covered"][c] for r in results]))
                        for c in K_CRITERIA},
           "k_bounded_below_only": {c: sum(r["bounded"][c] for r in results) / n
                                    for c in K_CRITERIA},
           "binomial_sd": math.sqrt(P68 * (1 - P68) / n)}
    p = row["preferred"][gen]
    row["preferred_binomial_sd"] = math.sqrt(max(p * (1 - p), 1e-12) / n)
    cov = (f"; k covered ({gen}'s interval) {row['coverage'][gen]:.2f} (nominal {P68:.2f} "
           f"+/- {row['binomial_sd']:.2f})" if gen in K_CRITERIA else "")
    how = (f"{first} shots {below[0]:g}-{below[1]:g} deg below, then {rounds} designed rounds"
           if rounds else f"{below[0]:g}-{below[1]:g} deg below")
    print(f"{name:15s} ({gen}, {durations[0] * 1e3:g}-{durations[1] * 1e3:g} ms, {how}; "
          f"n = {n}): preferred " + ", ".join(
              f"{c} {v:.2f}" for c, v in row["preferred"].items())
          + f"; cannot tell apart {row['indistinguishable']:.2f}; peak or time course: "
          + ", ".join(f"{v} {x:.2f}" for v, x in row["peak_or_time_course"].items())
          + cov + "; k covered by "
          + ", ".join(f"{c} {v:.2f}" for c, v in row["coverage"].items() if c != gen),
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
    ap.add_argument("--families", default=",".join(FAMILIES),
                    help=f"which families, of {','.join(FAMILIES)}")
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--name", default="criteria_coverage", help="output file's stem")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    from concurrent.futures import ProcessPoolExecutor

    from benchmarks.startup import cpu_model

    want = a.families.split(",")
    unknown = [f for f in want if f not in FAMILIES]
    if unknown:
        ap.error(f"--families: unknown {unknown}; expected some of {list(FAMILIES)}")
    out = {"k_true": a.k, "scatter_mps2": a.scatter, "critical_displacement_m":
           a.critical_displacement, "cpu": cpu_model(), "workers": a.workers,
           "nominal": P68, "shots_per_campaign": a.shots, "rows": []}
    t0 = time.perf_counter()
    names = list(FAMILIES)
    with ProcessPoolExecutor(a.workers) as pool:
        for name in want:
            gen, dur, below, first, rounds = FAMILIES[name]
            j = names.index(name)
            jobs = [(a.seed, j, i, gen, dur, below, first, rounds, a.k, a.scatter,
                     a.critical_displacement, a.shots) for i in range(a.campaigns)]
            results = list(pool.map(one_campaign, jobs))
            out["rows"].append(summarise(name, gen, dur, below, first, rounds, results,
                                         a.shots))
    out["wall_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"{a.name}.json"
    atomic_write_text(path, json.dumps(out, indent=2) + "\n")
    print(f"written: {path} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
