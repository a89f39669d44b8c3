"""The committed record of the simulated wet campaign (reports/dem_wet/) as a regression check
that needs no simulation: what its pages say is what its tables give.

- labkit's k from the shots, refitted from the committed shots.csv (each shot against its own
  layer's slip angle), is the k the page and k.json quote, its maximum inside its interval;
- the inclination alone is the preferred criterion, as statsmodels' probit fits it;
- the campaign's design (issue 21, item 0): with k from the attenuation law, k alpha_peak / a_c
  runs from >= 10x below the block model's critical acceleration a_c to >= 3x above it;
- the outcome against the distance below each layer's own slip angle, from runs.csv's notes.
"""

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from labkit.analysis import interval_note
from labkit.campaign import fit_mask
from labkit.model import collapse_margin, fit_k_from_shots

REC = Path(__file__).resolve().parents[1] / "reports" / "dem_wet"


@pytest.fixture(scope="module")
def record():
    shots = pd.read_csv(REC / "labkit" / "shots.csv")
    runs = pd.read_csv(REC / "campaign" / "runs.csv")
    runs["slip_deg"] = runs["notes"].str.extract(r"slip angle ([0-9.]+) deg").astype(float)
    shots = shots.merge(runs[["run_id", "slip_deg"]], on="run_id")
    k = json.loads((REC / "labkit" / "k.json").read_text())
    theta_m = pd.read_csv(REC / "campaign" / "theta_m.csv")
    return shots, theta_m, k


def test_the_records_k_from_the_shots_refits_from_its_tables(record):
    """Read with --theta-m shot (each shot against its own layer's slip angle, runs.csv's
    theta_m_deg; labkit 2026-12-22): the refit from shots.csv is k.json's, and its maximum lies
    inside its own interval. Before issue 35 the interval came from a grid three decades
    below 4 x the largest flip: '0.0216, 68 % interval 0.156-0.159', the maximum outside."""
    shots, theta_m, k = record
    wet = shots[(shots["W"] >= 0.0025) & (shots["W"] <= 0.02)]
    wet = wet[fit_mask(wet)]
    # less the shots the block model cannot explain for any k <= 1 (named in the manifest)
    man = pd.read_csv(REC / "labkit" / "manifest.csv")
    out = set(man.loc[man["reason"].fillna("").str.contains("left out of the k fit"), "run_id"])
    assert len(out) == 8
    wet = wet[~wet["run_id"].isin(out)]
    # each shot's theta_m is its own layer's slip angle (runs.csv's notes say the same)
    assert (wet["theta_m_deg"] - wet["slip_deg"]).abs().max() < 0.006
    fit = fit_k_from_shots(wet["alpha_peak_mps2"], wet["theta_deg"], wet["outcome"] == "collapse",
                           wet["theta_m_deg"].to_numpy())
    ks = k["k_shots"]
    assert fit.n == ks["n"] == 136
    assert fit.k == pytest.approx(ks["k"], rel=1e-6)
    assert (fit.k_low, fit.k_high) == pytest.approx((ks["k_low"], ks["k_high"]), rel=1e-6)
    assert ks["bound"] == "two-sided" and ks["prior"] == "k uniform on (0, 1]"
    assert fit.k_low <= fit.k <= fit.k_high
    assert interval_note(fit) is None
    page = (REC / "labkit" / "index.html").read_text()
    assert "lies outside its own" not in page


def test_the_record_is_explained_by_the_inclination_alone(record):
    """The committed criteria.json: the inclination alone (each shot's distance below its own
    layer's slip angle) is preferred, and its fit is statsmodels' probit on the committed
    criteria_shots.csv (log L to 1e-6; issue 35 measured -ln L 14.5 on 144 shots, here 136
    with the 8 the block model cannot explain left out); every pulse criterion's AIC lies
    more than 50 above it."""
    sm = pytest.importorskip("statsmodels.api")
    import numpy as np

    cj = json.loads((REC / "labkit" / "criteria.json").read_text())
    assert cj["preferred"] == "angle" and cj["selection"]["pulse_matters"] is False
    per = pd.read_csv(REC / "labkit" / "criteria_shots.csv")
    y = (per["outcome"] == "collapse").to_numpy(float)
    d = (per["theta_deg"] - per["theta_m_deg"]).to_numpy()
    res = sm.Probit(y, np.column_stack([np.ones_like(d), d])).fit(disp=0, method="newton",
                                                                  tol=1e-12)
    ang = cj["criteria"]["angle"]
    assert ang["loglik"] == pytest.approx(res.llf, abs=1e-6)
    assert ang["threshold"] == pytest.approx(res.params[0] / res.params[1], rel=1e-5)
    for name in ("peak", "newmark", "impulse", "arias"):
        assert cj["criteria"][name]["aic"] - ang["aic"] > 50


def test_the_shots_straddle_the_block_models_boundary_with_k_from_the_law(record):
    shots, _, k = record
    k_law = k["k_attenuation"]["linear"]["k"]
    wet = shots[shots["W"] > 0]
    ratio = k_law * wet["alpha_peak_mps2"] / collapse_margin(wet["theta_deg"],
                                                                 wet["slip_deg"])
    assert ratio.min() < 0.1 and ratio.max() > 3.0  # from 10x below a_c to 3x above it
    # read at the impact (onset_method = 'origin'): 83 of the 144 wet shots below the
    # boundary, 41 more than 3x above it (read at the first excursion above the noise, which
    # took some slow shots' later motion for their pulse, more than 30 % were on each side)
    assert ((ratio < 1).sum(), (ratio > 3).sum(), len(wet)) == (83, 41, 144)


def test_the_outcome_against_the_distance_below_the_slip_angle(record):
    """As the README says: within 2.5 deg nearly all collapse, 2.5-3.5 deg only the strongest,
    beyond 3.5 deg none; at 2.5-3.5 deg the collapses have the largest peaks."""
    shots, _, _ = record
    wet = shots[shots["W"] > 0].copy()
    wet["dist"] = wet["slip_deg"] - wet["theta_deg"]
    col = wet["outcome"] == "collapse"
    near, band, far = (wet["dist"] < 2.5), (wet["dist"] >= 2.5) & (wet["dist"] < 3.5), \
        (wet["dist"] >= 3.5)
    assert (col[near].sum(), near.sum()) == (33, 35)
    assert (col[band].sum(), band.sum()) == (4, 29)
    assert col[far].sum() == 0 and far.sum() == 80
    # in that band, per W, one threshold on alpha_peak separates the outcomes with at most
    # one error (1, 0, 1), where ignoring the peak costs 1, 1, 2 (the downward side read)
    from dem.wetlayer.campaign_report import outcome_by_distance

    errors = []
    for W in (0.0025, 0.0069, 0.02):
        sel = [{"theta_deg": r.theta_deg, "outcome": r.outcome, "a": r.alpha_peak_mps2,
                "slip": r.slip_deg} for r in wet[wet["W"] == W].itertuples()]
        rows = outcome_by_distance(sel, lambda s: s["slip"], lambda s: s["a"],
                                   edges=(2.5, 3.5))
        errors.append((rows[0]["misclassified by it"], rows[0]["misclassified ignoring the peak"]))
    assert errors == [(1, 1), (0, 1), (1, 2)]
    # (the guide that reports it says so too)
    guide = REC.parents[1] / "docs" / "guide" / "simulated_campaign.md"
    assert re.search(r"2\.5-3\.5 deg: 4 of 29", guide.read_text())


def test_the_record_reads_the_declared_downward_side(record):
    """Issue 21, item 2: the record is read on its declared side (the downward one, the
    attenuation law's observable); the upward lobe, kept beside it, is the taller in about
    two thirds of the records, and only those where it exceeds the downward one by more than
    2x keep the polarity flag: 5 of 192 read at the impact (14 of 177 read at the first
    excursion above the noise; reading the larger lobe flagged 61)."""
    import tomllib

    shots, _, _ = record
    toml = tomllib.loads((REC / "campaign" / "campaign.toml").read_text())
    assert toml["accelerometer"]["polarity"] == "negative"
    assert toml["reduction"]["peak_sign"] == "declared"
    assert (shots["polarity"] == "negative").all()
    ratio = shots["opposite_peak_mps2"] / shots["alpha_peak_mps2"]
    flagged = shots["flags"].fillna("").str.split(";").apply(lambda f: "polarity" in f)
    assert ((ratio > 2) == flagged).all() and flagged.sum() == 5
    assert (ratio > 1).sum() == 115
    assert toml["reduction"]["onset_method"] == "origin"
    assert (shots["onset_s"].abs() < 1e-4).all()  # every shot read at its impact


def test_the_papers_dem_on_record_agrees_with_the_paper():
    """reports/dem_paper/attenuation.json (four beds of the paper's scene, `dem reproduce
    --preset paper --beds 4`): beta0 and gamma2, the two parameters k depends on, within 2
    sigma of the paper's (0.33 +/- 0.05, 1.36 +/- 0.05; both errors combined), and k for the
    lab's geometry within 1 sigma of the paper's 0.034 +/- 0.013 (paper, Sec. 4.2). alpha0 and
    gamma1 (they cancel out of k) are not compared: the absolute level goes as sqrt(k_n)."""
    import math

    from labkit.attenuation import AttenuationLaw
    from labkit.model import k_from_attenuation

    doc = json.loads((REC.parent / "dem_paper" / "attenuation.json").read_text())
    p = doc["parameters"]
    for name, (paper, err) in {"beta0": (0.33, 0.05), "gamma2": (1.36, 0.05)}.items():
        both = math.hypot(err, p[name]["stderr"])
        assert abs(p[name]["value"] - paper) < 2 * both, (name, p[name])
    assert doc["valid"] and doc["n_beds"] == 4
    k = k_from_attenuation(AttenuationLaw.read_json(REC.parent / "dem_paper" / "attenuation.json"))
    assert abs(k.k - 0.034) < math.hypot(0.013, k.k_err)
