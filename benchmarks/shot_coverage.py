"""Coverage of the 68 % interval of k from shots, per scatter and status, against alternatives.

Campaigns from the independent generator of the tests (tests/independent_campaigns.py: 50
plateau shots, true k = 0.034, theta_m measured 15 times with sd 0.8 deg, threshold scatter s).
For each campaign and each method, does the interval hold the true k?

- ``integrated``: what labkit reports (the likelihood integrated over s and theta_m);
- ``profile``: the profile-likelihood interval (s and theta_m maximised, -2 delta log L <= 1);
- ``separating``: for separated campaigns, the interval of k that classifies every shot;
- ``wald``: for fits, exp(log k +/- sigma) from the Hessian (the previous report).

    python benchmarks/shot_coverage.py [--campaigns 500] [--scatters 0.01,0.035,0.1,0.2]

Prints a table and writes reports/benchmarks/shot_coverage.json (with the CPU model).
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
from labkit.model import fit_k_from_shots, shot_likelihood_k  # noqa: E402
from tests.independent_campaigns import plateau_campaign  # noqa: E402

P68 = math.erf(1 / math.sqrt(2))


def _profile_interval(post):
    pl = post["profile_loglike"]
    inside = pl >= pl.max() - 0.5
    return float(post["k_profile"][inside].min()), float(post["k_profile"][inside].max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaigns", type=int, default=500)
    ap.add_argument("--scatters", default="0.01,0.035,0.1,0.2")
    ap.add_argument("--k", type=float, default=0.034)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks")
    a = ap.parse_args(argv)
    from benchmarks.startup import cpu_model

    out = {"k_true": a.k, "campaigns_per_scatter": a.campaigns, "cpu": cpu_model(),
           "nominal": P68, "rows": []}
    t0 = time.perf_counter()
    for s in (float(x) for x in a.scatters.split(",")):
        rng = np.random.default_rng([a.seed, int(s * 1e4)])
        hits: dict = {}
        for _ in range(a.campaigns):
            alpha, th, y, tm, sem = plateau_campaign(rng, k=a.k, s=s)
            fit = fit_k_from_shots(alpha, th, y, tm, theta_m_err_deg=sem)
            h = hits.setdefault(fit.status, {"integrated": [], "profile": [], "separating": [],
                                             "wald": []})
            h["integrated"].append(fit.k_low <= a.k <= fit.k_high)
            if fit.status in ("fit", "separated"):
                post = shot_likelihood_k(alpha, th, y, tm, theta_m_err_deg=sem)
                lo, hi = _profile_interval(post)
                h["profile"].append(lo <= a.k <= hi)
            if fit.status == "separated":
                lo, hi = fit.k_separating
                h["separating"].append(lo <= a.k <= hi)
            if fit.status == "fit" and np.isfinite(fit.k_err):
                sig = fit.k_err / fit.k
                h["wald"].append(fit.k * math.exp(-sig) <= a.k <= fit.k * math.exp(sig))
        for status, methods in sorted(hits.items()):
            n = len(methods["integrated"])
            row = {"scatter_mps2": s, "status": status, "n": n,
                   "binomial_sd": math.sqrt(P68 * (1 - P68) / n)}
            for m, v in methods.items():
                row[m] = float(np.mean(v)) if v else None
            out["rows"].append(row)
            print(f"s = {s:<6g} {status:10s} n = {n:4d}  " + "  ".join(
                f"{m} {row[m]:.3f}" for m in methods if row[m] is not None)
                + f"  (nominal {P68:.3f} +/- {row['binomial_sd']:.3f})", flush=True)
    out["wall_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "shot_coverage.json", json.dumps(out, indent=2) + "\n")
    print(f"written: {a.out / 'shot_coverage.json'} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
