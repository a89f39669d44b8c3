"""The CLI through main([...]) and as the installed command."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    assert d["k_low"] < d["k"] < d["k_high"]


def test_k_needs_parameters(capsys):
    assert main(["k"]) == 2
    assert "--beta0" in capsys.readouterr().err


def test_k_disc_and_offcentre(capsys):
    assert main(["k", "--beta0", "0.33", "--gamma2", "1.36", "--disc-mm", "120",
                 "--impact-mm", "10,5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "disc" in d["base"] and 0 < d["k"] < 1


def test_usage_error_is_exit_2():
    with pytest.raises(SystemExit) as exc:
        main(["pick"])
    assert exc.value.code == 2


def test_synth_then_report(tmp_path, capsys):
    camp = tmp_path / "c"
    assert main(["synth", "--out", str(camp), "--seed", "3", "--W-grid", "0.0069,0.01,0.02",
                 "--duration", "0.04"]) == 0
    truth = json.loads((camp / "truth.json").read_text())
    assert truth["seed"] == 3 and truth["k"] == 0.034
    out = tmp_path / "r"
    assert main(["report", str(camp), "--out", str(out), "--draws", "5000", "--quiet"]) == 0
    html = (out / "index.html").read_text()
    assert html.count("data:image/png;base64,") == 3
    k = json.loads((out / "k.json").read_text())
    assert round(k["k_attenuation"]["linear"]["k"], 3) == 0.034
    for name in ("shots.csv", "manifest.csv", "theta_m_table.csv", "conditions.csv",
                 "k_budget.csv", "phase_theta_W.svg", "phase_alpha_theta.png", "waveforms.png"):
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
    k = json.loads((tmp_path / "demo" / "k.json").read_text())
    assert k["k_shots"]["status"] in ("fit", "separated")
    assert np.isfinite(k["k_shots"]["k"])
