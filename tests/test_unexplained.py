"""A wrong k and no word (issue 23, item 3): shots the block model cannot explain for any
k <= 1 are left out of the k fit and named, with the reason, on the page, in the terminal and
in manifest.csv; a fit that ends at a bound of its search says so.

Before (labkit synth --seed 1, one plateau shot mislabelled): a crater at 75 deg gave k =
0.0074 outside its own interval, a collapse at theta = 0 gave k = 1e-08 (the optimiser's
bound), and neither was named."""

import shutil

import pandas as pd
import pytest

from labkit.analysis import analyse_campaign, unexplained_shots
from labkit.cli import main


@pytest.mark.slow
@pytest.mark.parametrize("theta, outcome, why", [
    ("75", "crater", "a crater at 75 deg, at or above theta_m"),
    ("0", "collapse", "a collapse at 0 deg with alpha_peak"),
])
def test_a_mislabelled_shot_is_left_out_and_named(synth_campaign, tmp_path, capsys, theta,
                                                   outcome, why):
    src, truth = synth_campaign
    root = tmp_path / "camp"
    shutil.copytree(src, root)
    runs = pd.read_csv(root / "runs.csv", dtype=str, keep_default_na=False)
    i = runs.index[runs["W"].astype(float) == 0.0069][0]
    rid = runs.loc[i, "run_id"]
    runs.loc[i, ["theta_deg", "outcome"]] = [theta, outcome]
    runs.to_csv(root / "runs.csv", index=False)
    an = analyse_campaign(root, progress=False, n_draws=2000)
    assert list(an.excluded) == [rid] and an.excluded[rid].startswith(why)
    assert rid not in set(an.fit_shots["run_id"])
    assert any(rid in n and "cannot explain" in n for n in an.notes)
    # the k is the other shots': the same as the campaign without that row, and its 95 %
    # interval holds the truth (k = 0.034 drawn)
    alone = tmp_path / "without"
    shutil.copytree(src, alone)
    runs.drop(index=i).to_csv(alone / "runs.csv", index=False)
    ref = analyse_campaign(alone, progress=False, n_draws=2000).shot_fit
    assert an.shot_fit.k == pytest.approx(ref.k, rel=1e-9)
    assert (an.shot_fit.k_low, an.shot_fit.k_high) == pytest.approx((ref.k_low, ref.k_high),
                                                                     rel=1e-9)
    assert an.shot_fit.k95[0] < truth["k"] < an.shot_fit.k95[1]
    assert main(["report", str(root), "--out", str(tmp_path / "rep"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert rid in err and "cannot explain" in err
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "cannot explain" in page and f"no: {why}" in page
    man = pd.read_csv(tmp_path / "rep" / "manifest.csv", dtype=str, keep_default_na=False)
    row = man[(man["run_id"] == rid) & (man["kind"] == "waveform")].iloc[0]
    assert row["status"] == "accepted" and "left out of the k fit: " + why in row["reason"]


def test_the_rules_of_what_the_model_cannot_explain():
    g = 9.80665
    shots = pd.DataFrame({"run_id": ["a", "b", "c", "d", "e"],
                          "theta_deg": [70.0, 60.0, 0.0, 0.0, 60.0],
                          "outcome": ["crater", "crater", "collapse", "collapse", "collapse"],
                          "alpha_peak_mps2": [1.0, 1.0, 9.0, 10.0, 0.1]})
    out = unexplained_shots(shots, 68.4, g)
    # a: crater above theta_m; c: collapse at 0 deg below g; e: a_c at 60 deg with theta_m
    # 68.4 is g (cos 60 - sin 60 / tan 68.4) = 1.54 m/s2 > 0.1; b, d explainable
    assert sorted(out) == ["a", "c", "e"]


def test_a_fit_at_a_bound_of_its_search_is_said(synth_campaign, tmp_path, monkeypatch):
    import labkit.analysis as analysis
    from labkit.model import ShotFit

    def at_bound(*args, **kw):
        return ShotFit("fit", "maximum-likelihood probit fit; warning: ['log_k'] at a bound",
                       74, 30, k=1e-8, s_mps2=3.5, k_low=0.013, k_high=0.049)

    monkeypatch.setattr(analysis, "fit_k_from_shots", at_bound)
    src, _ = synth_campaign
    an = analysis.analyse_campaign(src, progress=False, n_draws=2000)
    note = next(n for n in an.notes if "ended at a bound" in n)
    assert "['log_k'] at a bound" in note and "k = 1e-08" in note and "quote the interval" in note


def test_a_separated_bound_says_at_which_theta_m():
    """Issue 23, item 8: the separating range is computed at one theta_m, the interval over
    theta_m's uncertainty too; the text says so (they need not overlap)."""
    import numpy as np

    from labkit.analysis import k_shots_text
    from labkit.model import fit_k_from_shots

    th = np.array([60.0, 62, 64, 66, 60, 62, 64, 66])
    a = np.array([50.0, 40, 30, 20, 5, 4, 3, 2])
    col = np.array([True] * 4 + [False] * 4)
    fit = fit_k_from_shots(a, th, col, 68.4, theta_m_err_deg=0.2)
    assert fit.status == "separated"
    text = k_shots_text(fit)
    assert "at theta_m = 68.4 deg" in text and "over theta_m's uncertainty too" in text
    fit = fit_k_from_shots(a, th, col, 68.4)
    assert "uncertainty" not in k_shots_text(fit)
    # each shot at its own theta_m (interpolated in W): the range holds at those, not at their
    # mean (a simulated campaign of two W, 36.3 and 54.3 deg, printed "at theta_m = 45.27 deg")
    tm = np.array([68.4, 68.4, 70.0, 70.0] * 2)
    fit = fit_k_from_shots(a, th, col, tm)
    assert fit.status == "separated" and fit.theta_m_per_shot
    text = k_shots_text(fit)
    assert "at each shot's own theta_m (interpolated in W, or the run sheet's; their mean 69.2 deg)" in text
    assert "at theta_m =" not in text
    from labkit.report import _bound_caption

    cap = _bound_caption(fit)
    assert "each shot's own &theta;<sub>m</sub>" in cap and "uncertainty" not in cap
    assert not fit_k_from_shots(a, th, col, np.full(8, 68.4)).theta_m_per_shot
