"""The CLI through main([...]) and as the installed command."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from obspy import Stream, Trace

from labkit.attenuation import AttenuationLaw
from labkit.cli import main
from labkit.io import write_lab_csv
from labkit.synth import SynthConfig, synth_waveform


def _labkit_exe():
    exe = Path(sys.executable).parent / "labkit"
    return str(exe) if exe.exists() else shutil.which("labkit")


@pytest.fixture
def shot_csv(tmp_path, rng):
    t, x = synth_waveform(8.0, 7e-3, SynthConfig(duration_s=0.05), rng)
    return write_lab_csv(tmp_path / "shot.csv", t, x)


def test_pick_json(shot_csv, capsys):
    assert main(["pick", str(shot_csv), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("alpha_peak_mps2", "t_peak_s", "onset_s", "baseline_mps2", "noise_rms_mps2",
                "snr", "polarity", "flags"):
        assert key in d
    assert d["alpha_peak_mps2"] == pytest.approx(8.0, rel=5e-3)
    assert d["polarity"] == "negative" and d["flags"] == []


def test_pick_multi_trace_gives_a_list(tmp_path, rng, capsys):
    trs = []
    for A in (5.0, 9.0):
        _, x = synth_waveform(A, 7e-3, SynthConfig(duration_s=0.05), rng)
        tr = Trace(data=x)
        tr.stats.sampling_rate = 5e4
        trs.append(tr)
    p = tmp_path / "two.mseed"
    Stream(trs).write(str(p), format="MSEED", encoding="FLOAT64")
    assert main(["pick", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [round(x["alpha_peak_mps2"]) for x in d] == [5, 9]


def test_pick_bad_file_is_a_message_not_a_traceback(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("time_s,accel_mps2\n0,1\n1e-5,2\n0.5e-5,3\n")
    assert main(["pick", str(p)]) == 2
    err = capsys.readouterr().err
    assert "labkit: error:" in err and "line 4" in err and "Traceback" not in err


@pytest.mark.parametrize("header,hint", [("Time (ms)", True), ("Time (s)", False)])
def test_pick_says_a_time_column_in_seconds_under_a_ms_header(tmp_path, capsys, header, hint):
    """Issue 23, item 8: a 70 ms record written in seconds under 'Time (ms)' reads as 0.07 ms at
    5e7 Hz and leaves no room for a baseline; the message names the likely cause. Control: the
    same numbers under 'Time (s)' reduce to the pulse written (8 m/s2)."""
    import numpy as np

    t = np.arange(-0.02, 0.05, 2e-5)
    a = np.random.default_rng(1).normal(0, 0.006, t.size) - 8 * np.exp(-((t - 0.001) / 2e-4) ** 2)
    f = tmp_path / "shot.csv"
    f.write_text(f"{header},Acceleration (m/s2)\n"
                 + "".join(f"{x:.6f},{y:.6f}\n" for x, y in zip(t, a, strict=True)))
    rc = main(["pick", str(f), "--json"])
    cap = capsys.readouterr()
    if hint:
        assert rc != 0
        # read at 5e7 Hz, the pulse (17 samples wide at half its height) is narrower than the
        # shortest pulse's width asks (1,667 samples) and the record shorter than a baseline
        # (250,000): either refusal names the likely cause
        assert "no room for a baseline" in cap.err or "no impact found" in cap.err
        assert "the whole record is 0.07 ms long, sampled at 5e+07 Hz" in cap.err
        assert "'Time (ms)' may hold values in another unit" in cap.err
    else:
        assert rc == 0, cap.err
        assert json.loads(cap.out)["alpha_peak_mps2"] == pytest.approx(8.0, rel=0.01)


def test_k_json_paper_values(capsys):
    rc = main(["k", "--beta0", "0.33", "--beta0-err", "0.05", "--gamma2", "1.36",
               "--gamma2-err", "0.05", "--grain-mm", "0.4", "--thickness-mm", "28",
               "--base-mm", "98x148", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert round(d["k"], 3) == 0.034 and d["method"] == "linear"
    assert d["k_low"] < d["k"] < d["k_high"] and d["k_err"] > 0


def test_k_montecarlo_and_attenuation_file(tmp_path, capsys):
    law = AttenuationLaw.from_errors(0.33, 0.05, 1.36, 0.05)
    p = law.write_json(tmp_path / "attenuation.json")
    assert main(["k", "--attenuation", str(p), "--method", "montecarlo", "--draws", "20000",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "montecarlo" and d["n_draws"] == 20000
    # the median and the 68 % interval of an independent Monte Carlo (tests/test_model.py),
    # within 3 % (these quantiles' sampling error at 2e4 draws: ~1 %)
    from tests.test_model import montecarlo_k_reference

    med, lo, hi = montecarlo_k_reference()
    assert (d["k"], d["k_low"], d["k_high"]) == pytest.approx((med, lo, hi), rel=0.03)


def test_k_without_parameters_uses_the_papers_law(capsys):
    assert main(["k"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("k = 0.03393 +/- 0.00885") and "Takizawa" in out
    # the paper fitted its law over 10 < z~ < 20 and applies it at Z/d_g = 70: said, not hidden
    assert "extrapolates it: the law was fitted over 10 < z~ < 20" in out
    assert "as the paper does for its lab layer" in out


def test_k_inside_the_laws_fit_range_has_no_extrapolation_note(capsys):
    assert main(["k", "--thickness-mm", "6", "--grain-mm", "0.4"]) == 0  # Z/d_g = 15
    assert "extrapolates" not in capsys.readouterr().out
    assert main(["k", "--thickness-mm", "2.9", "--grain-mm", "0.4"]) == 0  # Z/d_g = 7.25
    assert "this layer has Z/d_g = 7.25 (the paper applies it" in capsys.readouterr().out


@pytest.mark.parametrize("args,msg", [
    (["--attenuation", "a.json", "--beta0", "0.3"],
     "give either --attenuation FILE or --beta0, not both"),
    (["--beta0", "0.3"], "--beta0 needs --gamma2 too"),
    (["--base-mm", "98*148"], "did you mean '98x148'?"),
    (["--thickness-mm", "-28"], "--thickness-mm: expected > 0 mm, got -28"),
    (["--grain-mm", "0"], "--grain-mm: expected > 0 mm, got 0"),
    (["--method", "montecarlo", "--draws", "500"],
     "--draws 500 is too few for a 0.6827 interval"),
    (["--method", "montecarlo", "--draws", "500", "--level", "0.95"], "use --draws 40000"),
    (["--impact-mm", "60,0"], "--impact-mm 60,0 lies outside the base"),
])
def test_k_usage_errors_speak_the_users_units(args, msg, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    AttenuationLaw.from_errors(0.33, 0.05, 1.36, 0.05).write_json(tmp_path / "a.json")
    try:
        rc = main(["k", *args])
    except SystemExit as exc:  # argparse's own type errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert msg in err, err
    assert "thickness_m" not in err and "Traceback" not in err


def test_k_disc_and_offcentre(capsys):
    assert main(["k", "--beta0", "0.33", "--gamma2", "1.36", "--disc-mm", "120",
                 "--impact-mm", "10,5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "disc" in d["base"]
    # the Gaussian's mean over the 120 mm disc around the off-centre impact by 2-D quadrature
    # (tests/test_model.py), at the CLI's default layer (28 mm of 0.4 mm grains)
    from tests.test_model import _quad_disc

    beta = 0.33 * (28 / 0.4) ** -1.36
    assert d["k"] == pytest.approx(_quad_disc(beta, 0.4e-3, 0.06, 0.01, 0.005), rel=1e-6)


def test_usage_error_is_exit_2():
    with pytest.raises(SystemExit) as exc:
        main(["pick"])
    assert exc.value.code == 2


@pytest.mark.slow
def test_synth_then_report(tmp_path, capsys):
    camp = tmp_path / "c"
    assert main(["synth", "--out", str(camp), "--seed", "3", "--W-grid", "0.0069,0.01,0.02",
                 "--duration", "0.04"]) == 0
    truth = json.loads((camp / "truth.json").read_text())
    assert truth["seed"] == 3 and truth["k"] == 0.034
    out = tmp_path / "r"
    assert main(["report", str(camp), "--out", str(out), "--draws", "5000", "--quiet"]) == 0
    html = (out / "index.html").read_text()
    # the two phase diagrams, the example waveforms, the criteria figure (issue 24) and the
    # inclination alone's (issue 35)
    assert html.count("data:image/png;base64,") == 5
    k = json.loads((out / "k.json").read_text())
    assert round(k["k_attenuation"]["linear"]["k"], 3) == 0.034
    for name in ("shots.csv", "manifest.csv", "theta_m_table.csv", "conditions.csv",
                 "k_budget.csv", "phase_theta_W.svg", "phase_alpha_theta.png", "waveforms.png",
                 "criteria.json", "criteria_shots.csv", "criteria.png", "criteria_angle.png"):
        assert (out / name).stat().st_size > 0


def test_synth_is_deterministic(tmp_path):
    for d in ("a", "b"):
        assert main(["synth", "--out", str(tmp_path / d), "--seed", "11", "--duration",
                     "0.03", "--W-grid", "0.01"]) == 0
    for name in ("runs.csv", "theta_m.csv", "truth.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    wa = sorted((tmp_path / "a" / "waveforms").iterdir())
    assert wa and all(p.read_bytes() == (tmp_path / "b" / "waveforms" / p.name).read_bytes()
                      for p in wa if p.suffix != ".mseed")


def test_installed_command(shot_csv, tmp_path):
    exe = _labkit_exe()
    assert exe, "the labkit command is not installed"
    r = subprocess.run([exe, "pick", str(shot_csv), "--json"], capture_output=True, text=True,
                       check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["alpha_peak_mps2"] == pytest.approx(8.0, rel=5e-3)
    r = subprocess.run([exe, "--version"], capture_output=True, text=True, check=False)
    assert r.returncode == 0 and "labkit" in r.stdout
    r = subprocess.run([exe, "ingest", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "not a folder" in r.stderr


@pytest.mark.slow
def test_demo_runs_end_to_end(tmp_path):
    exe = _labkit_exe()
    r = subprocess.run([exe, "demo", "--out", str(tmp_path / "demo"), "--quiet"],
                       capture_output=True, text=True, check=False, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "report:" in r.stdout
    assert (tmp_path / "demo" / "index.html").exists()
    k = json.loads((tmp_path / "demo" / "k.json").read_text())["k_shots"]
    truth = json.loads((tmp_path / "demo" / "campaign" / "truth.json").read_text())
    # the demo's campaign (seed fixed) has both outcomes near the boundary: a fit, whose 68 %
    # interval holds the k the shots were drawn with (measured: 0.0337, 0.0296-0.0376 around
    # the true 0.034), as does the theta_m plateau within its standard error (68.37 +/- 0.14)
    assert k["status"] == "fit" and k["n"] == 74
    assert k["k_low"] < truth["k"] < k["k_high"]
    assert k["k"] == pytest.approx(truth["k"], rel=0.1)


def test_pick_several_files_and_globs(tmp_path, rng, capsys):
    for i, A in enumerate((5.0, 9.0)):
        t, x = synth_waveform(A, 7e-3, SynthConfig(duration_s=0.05), rng)
        write_lab_csv(tmp_path / f"s{i}.csv", t, x)
    (tmp_path / "bad.csv").write_text("time_s,accel_mps2\n0,1\n")
    assert main(["pick", str(tmp_path / "s*.csv"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [round(x["alpha_peak_mps2"]) for x in d] == [5, 9]
    assert d[0]["file"].endswith("s0.csv")
    # one bad among good ones: the good ones are still reduced, exit 1, the bad one named
    rc = main(["pick", str(tmp_path / "s0.csv"), str(tmp_path / "bad.csv"),
               str(tmp_path / "none*.mseed")])
    assert rc == 1
    cap = capsys.readouterr()
    assert "alpha_peak = 5" in cap.out
    assert "bad.csv" in cap.err and "no file matches this pattern" in cap.err
    assert "1 trace(s) reduced, 2 rejected" in cap.err


def _six_shot_campaign(root, theta_m_rows):
    from tests.test_ingest import GOOD_TOML, _good_csv

    (root / "waveforms").mkdir(parents=True)
    (root / "campaign.toml").write_text(GOOD_TOML)
    rows = ["run_id,W,theta_deg,outcome,waveform"]
    for i, (w, th, out) in enumerate([(0.0049, 60, "crater"), (0.0049, 62, "crater"),
                                      (0.0049, 64, "collapse"), (0.0049, 66, "collapse"),
                                      (0.01, 60, "crater"), (0.01, 67, "collapse")]):
        (root / "waveforms" / f"s{i}.csv").write_text(_good_csv(seed=i, A=6.0 + i))
        rows.append(f"S{i},{w},{th},{out},waveforms/s{i}.csv")
    (root / "runs.csv").write_text("\n".join(rows) + "\n")
    (root / "theta_m.csv").write_text("W,theta_m_deg\n" + "".join(f"{w},{t}\n" for w, t in
                                                                  theta_m_rows))
    return root


@pytest.mark.slow
def test_report_says_what_the_w_range_excludes(tmp_path, capsys):
    tm = [(0.0049, 66.0), (0.0049, 66.4), (0.01, 68.2), (0.01, 68.6), (0.02, 68.4), (0.02, 68.3)]
    root = _six_shot_campaign(tmp_path / "six", tm)
    assert main(["report", str(root), "--out", str(tmp_path / "r"), "--draws", "10000",
                 "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "4 of 6 shots (W = 0.0049) lie outside the plateau range 0.0069 <= W <= 0.02" in cap.err
    assert "k from the shots uses 2 of the 6 shots" in cap.err
    html = (tmp_path / "r" / "index.html").read_text()
    assert "4 of 6 shots (W = 0.0049) lie outside" in html
    assert html.count("<a href='shots/") == 6 and (tmp_path / "r" / "shots" / "S0.png").exists()
    # the range is an option: with it widened every shot counts
    assert main(["report", str(root), "--out", str(tmp_path / "r2"), "--draws", "10000",
                 "--quiet", "--w-range", "0.004,0.02", "--theta-m", "interpolate"]) == 0
    cap = capsys.readouterr()
    assert "lie outside" not in cap.err and "uses 6 of the 6 shots" in cap.err
    assert "interpolated linearly" in cap.err


@pytest.mark.slow
def test_inconsistent_plateau_is_warned(tmp_path, capsys):
    # per-W means 66.2, 68.4, 68.35 with standard errors ~0.2: ~10 s.e. apart
    tm = [(0.0069, 66.0), (0.0069, 66.4), (0.0069, 66.2), (0.01, 68.2), (0.01, 68.6),
          (0.01, 68.4), (0.02, 68.4), (0.02, 68.3), (0.02, 68.35)]
    root = _six_shot_campaign(tmp_path / "tilt", tm)
    assert main(["report", str(root), "--out", str(tmp_path / "r"), "--draws", "10000",
                 "--quiet", "--w-range", "0.004,0.02"]) == 0
    err = capsys.readouterr().err
    assert "theta_m is not flat over 0.004 <= W <= 0.02" in err and "chi2 =" in err
    assert "use --theta-m interpolate" in err
    # with it, the note says what the fit does instead of asking for it
    assert main(["report", str(root), "--out", str(tmp_path / "r2"), "--draws", "10000",
                 "--quiet", "--w-range", "0.004,0.02", "--theta-m", "interpolate"]) == 0
    err = capsys.readouterr().err
    assert "theta_m is not flat" in err and "use --theta-m interpolate" not in err
    assert "the shot fit uses theta_m(W) interpolated instead" in err


def test_separated_shots_are_printed_as_a_bound(tmp_path, capsys):
    tm = [(0.01, 68.2), (0.01, 68.6), (0.02, 68.4), (0.02, 68.3)]
    root = _six_shot_campaign(tmp_path / "sep", tm)
    assert main(["report", str(root), "--out", str(tmp_path / "r"), "--draws", "10000",
                 "--quiet", "--w-range", "0.004,0.02", "--theta-m", "interpolate"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "k from the shots" in ln)
    assert " < k < " in line and "a bound" in line, line
    k = json.loads((tmp_path / "r" / "k.json").read_text())["k_shots"]
    assert k["status"] == "separated" and k["k"] is None


def test_the_main_job_writes_where_git_does_not_track():
    """`labkit demo` (the README's main job) writes reports/demo/: running it must leave a
    clone clean, so that folder is ignored and nothing tracked lives there."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    r = subprocess.run(["git", "-C", str(root), "check-ignore", "-q", "reports/demo/index.html"],
                       check=False)
    assert r.returncode == 0, "reports/demo/ is not ignored"
    tracked = subprocess.run(["git", "-C", str(root), "ls-files", "reports/demo"],
                             capture_output=True, text=True, check=False).stdout
    assert tracked == ""


@pytest.mark.parametrize("args, msg", [
    (["--beta0", "1e308", "--gamma2", "1"], "expected 0 < beta0 <= 100"),
    (["--grain-mm", "1e300"], "Z/d_g = 2.8e-299 grains: expected 1 to 100000"),
    (["--thickness-mm", "1e-9"], "Z/d_g = 2.5e-09 grains"),
    (["--beta0", "0.33", "--gamma2", "1.36", "--beta0-err", "inf"], "expected a finite number"),
    (["--impact-mm", "nan,0"], "expected finite numbers, got 'nan,0'"),
    (["--beta0", "0.33", "--gamma2", "nan"], "expected a finite number, got nan"),
    (["--method", "montecarlo", "--draws", "1000000000000"], "more than half this machine's memory"),
    (["--method", "montecarlo", "--draws", "0"], "expected a whole number of draws >= 1, got 0"),
    (["--level", "inf"], "expected a finite number"),
])
def test_k_refuses_numbers_outside_their_range_with_a_message(capsys, args, msg):
    """Issue 23, item 6: each of these ended in an OverflowError or MemoryError traceback, or
    printed nan with exit 0."""
    try:
        rc = main(["k", *args])
    except SystemExit as exc:  # argparse's own usage errors exit 2
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err, err


def test_k_says_what_large_errors_do(capsys):
    """Draws discarded by the Monte Carlo (beta0 <= 0) are said in the text output, not only
    in --json; a linear interval that runs below 0 says first-order propagation fails there."""
    assert main(["k", "--beta0", "0.33", "--gamma2", "1.36", "--beta0-err", "1",
                 "--method", "montecarlo"]) == 0
    out = capsys.readouterr().out
    # beta0 ~ N(0.33, 1): P(beta0 <= 0) = Phi(-0.33) = 37.07 %; of 1e5 draws within 3 sd
    import re

    n = int(re.search(r"note: (\d+) of 100000 draws", out).group(1))
    assert abs(n - 37070) < 3 * math.sqrt(1e5 * 0.3707 * 0.6293)
    assert main(["k", "--beta0", "0.33", "--gamma2", "1.36", "--beta0-err", "100"]) == 0
    err = capsys.readouterr().err
    assert "runs below 0" in err and "use --method montecarlo" in err


def test_messages_carry_no_numpy_repr(tmp_path, capsys):
    """Issue 25, item 8: a message printed 'np.float64(0.02998)'; a W range without theta_m now
    lists theta_m.csv's W as numbers."""
    camp = tmp_path / "c"
    assert main(["synth", "--out", str(camp), "--seed", "1"]) == 0
    capsys.readouterr()
    assert main(["report", str(camp), "--out", str(tmp_path / "r"), "--quiet",
                 "--w-range", "0.03,0.05"]) == 2
    err = capsys.readouterr().err
    assert "theta_m.csv has W = 0, 0.0025" in err and "np.float64" not in err
