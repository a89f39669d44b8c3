"""A batch with a corpus of malformed inputs: each rejected with its message, the rest reduced."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from labkit.campaign import ingest_campaign, write_ingest
from labkit.cli import main
from labkit.errors import InputError
from labkit.io.campaign import read_setup


def _good_csv(fs=5e4, n=2500, onset=6e-3, A=7.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    x = rng.normal(0, 6e-3, n)
    s = t - onset
    m = (s >= 0) & (s < 1e-3)
    x[m] -= A * np.sin(np.pi * s[m] / 1e-3)
    return "time_s,accel_mps2\n" + "\n".join(f"{a:.9g},{b:.9g}" for a, b in zip(t, x, strict=True)) + "\n"


BAD_WAVEFORMS = {
    "empty.csv": ("", "empty file"),
    "truncated.csv": (_good_csv()[:-30] + "\n0.0999,", None),  # message checked below
    "wrong_header.csv": ("foo,bar\n1,2\n2,3\n3,4\n", "no header row"),
    "text.csv": ("time_s,accel_mps2\n0,0\n2e-05,x1\n4e-05,0\n", "expected a number, found 'x1'"),
    "nan.csv": ("", None),  # written by the fixture: NaN samples in the middle
    "nonmono.csv": ("time_s,accel_mps2\n0,0\n2e-05,1\n1e-05,0\n3e-05,0\n",
                    "time is not increasing"),
    "rate.csv": (_good_csv(fs=2e4), "sampling rate 20000 Hz, expected 50000 Hz"),
}


@pytest.fixture
def corpus(tmp_path, synth_campaign):
    src, truth = synth_campaign
    root = tmp_path / "camp"
    shutil.copytree(src, root)
    (root / "truth.json").unlink()
    runs = pd.read_csv(root / "runs.csv", dtype=str, keep_default_na=False)
    n_good = len(runs)
    extra = []
    for i, (name, (text, _)) in enumerate(BAD_WAVEFORMS.items()):
        (root / "waveforms" / name).write_text(text)
        extra.append({"run_id": f"BAD{i}", "W": "0.01", "theta_deg": "30", "outcome": "crater",
                      "waveform": f"waveforms/{name}"})
    text = _good_csv()
    lines = text.splitlines()
    lines[50] = lines[50].split(",")[0] + ",nan"
    (root / "waveforms" / "nan.csv").write_text("\n".join(lines) + "\n")
    (root / "waveforms" / "fine.csv").write_text(_good_csv(seed=3))
    extra += [
        {"run_id": runs.run_id[0], "W": "0.01", "theta_deg": "10", "outcome": "crater",
         "waveform": "waveforms/fine.csv"},  # duplicated run_id
        {"run_id": "MISSING", "W": "0.01", "theta_deg": "10", "outcome": "crater",
         "waveform": "waveforms/nowhere.csv"},
        {"run_id": "STEEP", "W": "0.01", "theta_deg": "90", "outcome": "crater",
         "waveform": "waveforms/fine.csv"},
        {"run_id": "DRYER", "W": "-0.001", "theta_deg": "10", "outcome": "crater",
         "waveform": "waveforms/fine.csv"},
        {"run_id": "WORD", "W": "0.01", "theta_deg": "10", "outcome": "slumped",
         "waveform": "waveforms/fine.csv"},
        {"run_id": "OK1", "W": "0.01", "theta_deg": "12.5", "outcome": "crater",
         "waveform": "waveforms/fine.csv"},
    ]
    allruns = pd.concat([runs, pd.DataFrame(extra)], ignore_index=True).fillna("")
    allruns.to_csv(root / "runs.csv", index=False)
    (root / "waveforms" / "stray.txt").write_text("nobody refers to me")
    return root, n_good, runs.run_id[0]


def test_every_malformed_input_is_rejected_with_its_reason(corpus, tmp_path):
    root, n_good, dup_id = corpus
    res = ingest_campaign(root, progress=False)
    m = res.manifest
    rej = m[m.status == "rejected"]
    by_run = {r.run_id: r.reason for r in rej.itertuples() if r.run_id}
    for i, (name, (_, msg)) in enumerate(BAD_WAVEFORMS.items()):
        reason = by_run[f"BAD{i}"]
        assert name in reason
        if msg:
            assert msg in reason, reason
    assert "truncated" in by_run["BAD1"]
    assert "non-finite" in by_run["BAD4"]
    assert "nowhere.csv" in by_run["MISSING"] and "file not found" in by_run["MISSING"]
    sheet = {r.line: r.reason for r in rej.itertuples() if r.kind == "run"}
    reasons = " | ".join(sheet.values())
    assert f"duplicated value '{dup_id}'" in reasons
    assert "field 'theta_deg': expected < 90" in reasons
    assert "field 'W': expected >= 0" in reasons
    assert "field 'outcome': expected one of ['crater', 'collapse'], found 'slumped'" in reasons
    assert all("runs.csv, line" in r for r in sheet.values())
    # the good ones are all reduced: the synthetic shots except the duplicated id, plus OK1
    assert set(res.shots.run_id) >= {"OK1"}
    assert len(res.shots) == n_good - 1 + 1
    assert dup_id not in set(res.shots.run_id)
    # nothing dropped silently: each run-sheet row is accepted (in shots) or in the manifest
    n_rows = len(pd.read_csv(root / "runs.csv"))
    n_sheet_rejected = len(sheet)
    n_wave_rejected = int(((rej.kind == "waveform")).sum())
    assert len(res.shots) + n_sheet_rejected + n_wave_rejected == n_rows
    assert "waveforms/stray.txt" in set(m[m.status == "ignored"].input)
    # outputs
    out = tmp_path / "out"
    paths = write_ingest(res, out)
    shots = pd.read_csv(paths["shots"])
    assert len(shots) == len(res.shots)
    assert not list(out.glob(".*tmp"))


def test_cli_ingest_exit_status_and_messages(corpus, tmp_path, capsys):
    root, _, _ = corpus
    rc = main(["ingest", str(root), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "rejected:" in err and "Traceback" not in err
    manifest = pd.read_csv(tmp_path / "o" / "manifest.csv")
    assert (manifest.status == "rejected").sum() >= 12


def test_cli_ingest_clean_campaign_exits_0(synth_campaign, tmp_path):
    root, truth = synth_campaign
    assert main(["ingest", str(root), "--out", str(tmp_path / "o"), "--quiet"]) == 0


def test_alpha_peak_recovered_for_every_synthetic_shot(synth_campaign):
    root, truth = synth_campaign
    res = ingest_campaign(root, progress=False)
    t = pd.DataFrame(truth["shots"]).set_index("run_id")
    s = res.shots.set_index("run_id")
    assert set(s.index) == set(t.index)
    err = (s.alpha_peak_mps2 - t.alpha_peak_true_mps2).abs()
    assert (err <= 4 * s.noise_rms_mps2).all(), err.max()
    assert ((s.onset_s - t.onset_true_s).abs() < 1e-4).all()
    assert set(t.format) == {"canonical", "picoscope", "daq_tab", "mseed"}


def _write(root, toml=None, runs=None, theta=None):
    root.mkdir(parents=True, exist_ok=True)
    if toml is not None:
        (root / "campaign.toml").write_text(toml)
    if runs is not None:
        (root / "runs.csv").write_text(runs)
    if theta is not None:
        (root / "theta_m.csv").write_text(theta)


GOOD_TOML = """[setup]
grain_diameter_mm = 0.4
container_width_mm = 98
container_length_mm = 148
layer_thickness_mm = 28
projectile_diameter_mm = 6
projectile_mass_g = 0.11
impact_speed_mps = 32.0
impact_speed_err_mps = 0.6
[accelerometer]
sampling_rate_hz = 50000
"""


@pytest.mark.parametrize("toml,runs,msg", [
    (GOOD_TOML.replace("grain_diameter_mm = 0.4\n", ""), "run_id\n",
     "line 1: [setup] needs the key(s) 'grain_diameter_mm'"),
    (GOOD_TOML.replace("sampling_rate_hz = 50000", 'sampling_rate_hz = 50000\nunit = "mV"'),
     "run_id\n", "sensitivity_mV_per_mps2"),
    (GOOD_TOML + "colour = 3\n", "run_id\n", "unknown key"),
    ("[setup\n", "run_id\n", "not valid TOML"),
    (GOOD_TOML, "run_id,W,theta\nA,0,1\n", "missing required column(s) ['theta_deg', 'outcome', 'waveform']"),
    (GOOD_TOML, "", "empty file"),
])
def test_unreadable_campaign_is_exit_2_with_message(tmp_path, capsys, toml, runs, msg):
    root = tmp_path / "c"
    _write(root, toml, runs, "W,theta_m_deg\n0.01,68\n")
    rc = main(["ingest", str(root), "--out", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def test_setup_is_converted_to_si(tmp_path):
    _write(tmp_path, GOOD_TOML)
    s, _ = read_setup(tmp_path / "campaign.toml")
    assert s.grain_diameter_m == pytest.approx(4e-4)
    assert s.projectile_mass_kg == pytest.approx(1.1e-4)
    assert s.gravity_mps2 == pytest.approx(9.80665)
    with pytest.raises(InputError, match="missing"):
        read_setup(tmp_path / "nope.toml")


def test_manifest_json_free_of_nan(corpus, tmp_path):
    """The corpus holds rows without a line (the campaign's files) and a record of NaN samples:
    the manifest, as JSON, holds no NaN (json.dumps accepts NaN unless told not to)."""
    root, _, _ = corpus
    res = ingest_campaign(root, progress=False)
    records = res.manifest.to_dict(orient="records")
    assert any(r["line"] in ("", None) for r in records)  # the rows that would carry a NaN
    assert any("non-finite" in str(r["reason"]) for r in records)
    json.dumps(records, allow_nan=False)
    with pytest.raises(ValueError):  # the check itself can fail
        json.dumps([{"line": float("nan")}], allow_nan=False)


# ------------------------------------------------------------ real lab files (issue 12, part 3)
def _mini_campaign(root, runs_text, theta_text="W,theta_m_deg\n0.01,68\n0.01,69\n", toml=GOOD_TOML):
    (root / "waveforms").mkdir(parents=True, exist_ok=True)
    (root / "campaign.toml").write_text(toml)
    (root / "runs.csv").write_text(runs_text)
    (root / "theta_m.csv").write_text(theta_text)
    for i in range(3):
        (root / "waveforms" / f"s{i}.csv").write_text(_good_csv(seed=i))
    return root


def test_european_run_sheet_semicolons_and_decimal_commas(tmp_path):
    runs = ("run_id;W;theta_deg;outcome;waveform\n"
            "E1;0,0069;60,5;crater;waveforms/s0.csv\n"
            "E2;0,01;67;collapse;waveforms/s1.csv\n")
    root = _mini_campaign(tmp_path / "eu", runs, "W;theta_m_deg\n0,01;68,2\n0,01;69,1\n")
    res = ingest_campaign(root, progress=False)
    assert res.n_rejected == 0
    assert list(res.shots.W) == [0.0069, 0.01]
    assert list(res.shots.theta_deg) == [60.5, 67.0]
    assert list(res.theta_m.theta_m_deg) == [68.2, 69.1]


def test_unparseable_run_sheet_says_the_separator_once(tmp_path, capsys):
    runs = "run_id|W|theta_deg|outcome|waveform\nE1|0.01|60|crater|waveforms/s0.csv\n"
    root = _mini_campaign(tmp_path / "pipe", runs)
    assert main(["ingest", str(root), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "found '|'" in err and "',', ';' or a tab" in err
    assert err.count("missing required column") == 0 and err.count("\n") == 1


def test_misspelt_campaign_key_says_where_and_the_nearest_key(tmp_path, capsys):
    toml = GOOD_TOML.replace("layer_thickness_mm", "layer_thicknes_mm")
    root = _mini_campaign(tmp_path / "typo", "run_id,W,theta_deg,outcome,waveform\n", toml=toml)
    assert main(["ingest", str(root), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "line 5: unknown key 'layer_thicknes_mm' in [setup]" in err
    assert "did you mean 'layer_thickness_mm'?" in err
    assert "Additional properties" not in err


@pytest.mark.parametrize("where", ["dotdot", "absolute", "symlink"])
def test_waveform_outside_the_campaign_is_rejected_and_not_read(tmp_path, where):
    outside = tmp_path / "x.csv"
    outside.write_text(_good_csv(seed=9))
    root = tmp_path / "deep" / "camp"
    if where == "dotdot":
        path = "../../x.csv"
    elif where == "absolute":
        path = str(outside)
    else:
        (root / "waveforms").mkdir(parents=True)
        (root / "waveforms" / "link.csv").symlink_to(outside)
        path = "waveforms/link.csv"
    runs = ("run_id,W,theta_deg,outcome,waveform\n"
            f"IN,0.01,60,crater,waveforms/s0.csv\nOUT,0.01,60,crater,{path}\n")
    _mini_campaign(root, runs)
    import labkit.campaign as lc

    opened = []
    real = lc.read_waveform
    lc.read_waveform = lambda p, **kw: (opened.append(str(p)), real(p, **kw))[1]
    try:
        res = ingest_campaign(root, progress=False)
    finally:
        lc.read_waveform = real
    assert list(res.shots.run_id) == ["IN"]
    rej = res.manifest[res.manifest.status == "rejected"].iloc[0]
    assert rej.run_id == "OUT" and rej.line == 3
    assert "runs.csv line 3 (run_id 'OUT')" in rej.reason
    assert "resolves outside the campaign folder" in rej.reason
    assert not any("x.csv" in p or "link.csv" in p for p in opened)
    # a named data root lets it in
    res2 = ingest_campaign(root, progress=False, data_roots=[tmp_path])
    assert sorted(res2.shots.run_id) == ["IN", "OUT"]


def test_missing_waveform_and_bad_row_name_run_id_and_line(tmp_path):
    runs = ("run_id,W,theta_deg,outcome,waveform\n"
            "A1,0.01,60,crater,waveforms/s0.csv\n"
            "A2,0.01,60,crater,waveforms/gone.csv\n"
            "A3,0.01,95,crater,waveforms/s1.csv\n")
    root = _mini_campaign(tmp_path / "m", runs)
    res = ingest_campaign(root, progress=False)
    rej = res.manifest[res.manifest.status == "rejected"].set_index("run_id")
    assert rej.loc["A2", "reason"] == ("runs.csv line 3 (run_id 'A2'): waveforms/gone.csv: "
                                       "file not found")
    assert rej.loc["A3", "line"] == 4
    assert rej.loc["A3", "reason"].startswith("runs.csv, line 4 (run_id 'A3'): field 'theta_deg'")
    # paths one way: relative to the campaign, never absolute
    assert str(root) not in " ".join(res.manifest.reason)


def test_a_time_column_in_the_wrong_unit_says_the_likely_cause(tmp_path):
    """Issue 23, item 8: a 'Time (ms)' header over values in seconds read as a 5e7 Hz record;
    ingest now says it looks like a unit 1000x off, naming the column."""
    import numpy as np

    root = tmp_path / "c"
    t = np.arange(2000) / 5e4
    x = np.random.default_rng(1).normal(0, 6e-3, t.size)
    x[1000:1050] -= 8.2 * np.sin(np.pi * np.arange(50) / 50)
    _mini_campaign(root, "run_id,W,theta_deg,outcome,waveform\nA,0.01,60,crater,waveforms/a.csv\n")
    body = "Time (ms),accel_mps2\n" + "\n".join(f"{a:.9g},{b:.9g}" for a, b in zip(t, x, strict=True))
    (root / "waveforms" / "a.csv").write_text(body + "\n")
    ing = ingest_campaign(root, progress=False)
    reason = ing.manifest.set_index("run_id").loc["A", "reason"]
    assert "sampling rate 5e+07 Hz" in reason and "1000x the campaign's rate" in reason
    assert "'Time (ms)'" in reason and "seconds read as ms?" in reason


def test_water_contents_in_percent_or_beyond_the_pendular_regime_are_said(tmp_path, capsys):
    """Issue 25, item 8: W = 0.69 (0.69 % written as a percentage) was accepted silently."""
    import numpy as np

    root = tmp_path / "c"
    _mini_campaign(root, "run_id,W,theta_deg,outcome,waveform\n"
                         "A,0.69,60,crater,waveforms/a.csv\nB,0.05,60,crater,waveforms/b.csv\n"
                         "C,0.0069,60,crater,waveforms/c.csv\n")
    t = np.arange(2000) / 5e4
    x = np.random.default_rng(1).normal(0, 6e-3, t.size)
    x[1000:1050] -= 8.2 * np.sin(np.pi * np.arange(50) / 50)
    (root / "waveforms" / "a.csv").write_text(
        "time_s,accel_mps2\n" + "\n".join(f"{a:.9g},{b:.9g}" for a, b in zip(t, x, strict=True)))
    for other in ("b.csv", "c.csv"):  # one record per shot (issue 37, item 6)
        shutil.copy(root / "waveforms" / "a.csv", root / "waveforms" / other)
    ing = ingest_campaign(root, progress=False)
    assert len(ing.notes) == 2
    assert "W = 0.69 in runs.csv: above 0.1; did you write W in percent?" in ing.notes[0]
    assert "W = 0.05: beyond the pendular regime" in ing.notes[1]
    assert main(["ingest", str(root), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "warning: W = 0.69" in err and "did you write W in percent?" in err
    # a campaign of the paper's W: nothing said
    _mini_campaign(tmp_path / "d", "run_id,W,theta_deg,outcome,waveform\n"
                                   "C,0.0069,60,crater,waveforms/a.csv\n")
    shutil.copy(root / "waveforms" / "a.csv", tmp_path / "d" / "waveforms" / "a.csv")
    assert ingest_campaign(tmp_path / "d", progress=False).notes == []


def test_a_blank_data_line_is_called_a_blank_line(tmp_path):
    """Issue 25, item 8: a blank line between data rows was reported as 'time is missing'."""
    from labkit.errors import InputError
    from labkit.io import read_waveform

    p = tmp_path / "a.csv"
    p.write_text("time_s,accel_mps2\n0,1\n1e-5,2\n\n3e-5,4\n4e-5,5\n")
    with pytest.raises(InputError) as exc:
        read_waveform(p)
    msg = str(exc.value)
    assert "a blank line among the data rows" in msg and "line 4" in msg
    p.write_text("time_s,accel_mps2\n0,1\n1e-5,2\n,3\n3e-5,4\n")
    with pytest.raises(InputError, match="time is missing"):
        read_waveform(p)


def test_criteria_features_are_tabulated_only_when_asked(synth_campaign):
    """The criteria's pulse features (96 Newmark integrations and impulses a record) are
    computed in the ingest's workers for the report and `labkit criteria`; `labkit ingest`,
    which never uses them, asks for none. The shots, the manifest and alpha_peak do not
    depend on it."""
    from labkit.campaign import ingest_campaign

    root, _ = synth_campaign
    with_f = ingest_campaign(root, progress=False)
    without = ingest_campaign(root, progress=False, criteria_features=False)
    assert without.pulses == {}
    n_acc = int((with_f.manifest["status"] == "accepted").sum())
    assert len(with_f.pulses) == len(with_f.shots) and len(with_f.shots) > 0 and n_acc > 0
    pd.testing.assert_frame_equal(with_f.shots, without.shots)
    pd.testing.assert_frame_equal(with_f.manifest, without.manifest)
