"""Nothing silently wrong and nothing lost under the files labs really produce (issue 37,
items 1-9): each test's input is the issue's reproduction, on a copy of a synthetic campaign.
"""

import os
import shutil

import pandas as pd
import pytest

from labkit.cli import main


@pytest.fixture
def camp(synth_campaign, tmp_path):
    """A fresh copy of the small synthetic campaign, to break."""
    src, _ = synth_campaign
    root = tmp_path / "camp"
    shutil.copytree(src, root)
    return root


def _lines(path):
    return path.read_text().splitlines()


def _write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")


def _manifest(out):
    return pd.read_csv(out / "manifest.csv", dtype=str, keep_default_na=False)


# -- item 1: an unclosed quote swallowed the rest of the sheet --------------------------------

def test_an_unclosed_quote_in_a_notes_cell_is_refused_with_its_line(camp, tmp_path, capsys):
    """Before: `sed -i '11s/synthetic$/"synthetic, sensor re-glued/' runs.csv` gave "10 shots
    accepted, 0 rejected", exit 0: the quoted cell swallowed every later row."""
    lines = _lines(camp / "runs.csv")
    assert lines[10].endswith("synthetic")
    lines[10] = lines[10][: -len("synthetic")] + '"synthetic, sensor re-glued'
    _write_lines(camp / "runs.csv", lines)
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "runs.csv, line 11: a quoted cell (column 6) opens on this line" in err
    assert f"swallows {len(lines) - 11} line(s)" in err and "from line 12" in err
    assert not (tmp_path / "out" / "shots.csv").exists()


def test_an_unclosed_quote_over_128_kib_is_refused_without_a_traceback(camp, tmp_path, capsys):
    """Before: the same quote in a sheet over 128 KiB raised `_csv.Error: field larger than
    field limit (131072)`."""
    lines = _lines(camp / "runs.csv")
    lines[10] = lines[10][: -len("synthetic")] + '"synthetic, sensor re-glued'
    filler = lines[12].split(",")
    lines += [",".join([f"X{i:05d}"] + filler[1:]) for i in range(3000)]
    _write_lines(camp / "runs.csv", lines)
    assert (camp / "runs.csv").stat().st_size > 128 * 1024
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "runs.csv, line 11: cannot read the row that starts here" in err


def test_a_note_on_two_lines_is_read_and_later_lines_keep_their_numbers(camp, tmp_path):
    """A closed quoted cell may hold a line break (a spreadsheet writes one); the rows after it
    keep their true line numbers (issue 37, item 13: they were off by one)."""
    lines = _lines(camp / "runs.csv")
    lines[10] = lines[10][: -len("synthetic")] + '"synthetic, sensor\nre-glued"'
    bad = lines[20].split(",")
    bad[2] = "zz"
    lines[20] = ",".join(bad)
    _write_lines(camp / "runs.csv", lines)
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out)
    rej = m[m.status == "rejected"]
    assert list(rej.line) == ["22"]  # line 21 of the sheet before the break, now 22
    assert rej.reason.iloc[0].startswith(f"runs.csv, line 22 (run_id '{bad[0]}')")
    shots = pd.read_csv(out / "shots.csv", keep_default_na=False)
    rid = lines[10].split(",")[0]
    assert shots.set_index("run_id").loc[rid, "notes"] == "synthetic, sensor\nre-glued"


# -- item 2: the first acceleration-like column was taken -------------------------------------

def _csv_waveform(camp):
    """A run whose waveform is a plain time_s,accel_mps2 CSV: (run_id, its path)."""
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    r = runs[runs.waveform.str.fullmatch(r"waveforms/S\d+\.csv")].iloc[0]
    return r.run_id, camp / r.waveform


def _three_axes(path):
    """Rewrite a time_s,accel_mps2 file as acc_x, acc_y, acc_z with the shot on acc_z."""
    t, a = pd.read_csv(path).to_numpy().T
    pd.DataFrame({"time_s": t, "acc_x [m/s^2]": a / 10, "acc_y [m/s^2]": a / 20,
                  "acc_z [m/s^2]": a}).to_csv(path, index=False, float_format="%.9g")


def _alpha(out, rid):
    shots = pd.read_csv(out / "shots.csv", dtype={"run_id": str})
    return float(shots.set_index("run_id").loc[rid, "alpha_peak_mps2"])


@pytest.mark.parametrize("header", ["axes", "trigger"])
def test_several_acceleration_columns_are_an_error_that_names_them(camp, tmp_path, header):
    """Before: `time_s,acc_x [m/s^2],acc_y [m/s^2],acc_z [m/s^2]` was read as acc_x (alpha
    1.17 instead of 11.67), `time_s,Channel A [V],Channel B [m/s^2]` read the trigger."""
    rid, path = _csv_waveform(camp)
    ref = tmp_path / "ref"
    main(["ingest", str(camp), "--out", str(ref), "--quiet"])
    truth = _alpha(ref, rid)
    if header == "axes":
        _three_axes(path)
        names, key = "['acc_x [m/s^2]', 'acc_y [m/s^2]', 'acc_z [m/s^2]']", "acc_z"
    else:
        t, a = pd.read_csv(path).to_numpy().T
        trig = (t > t[len(t) // 3]) * 5.0
        pd.DataFrame({"time_s": t, "Channel A [V]": trig, "Channel B [m/s^2]": a}).to_csv(
            path, index=False, float_format="%.9g")
        names, key = "['Channel A [V]', 'Channel B [m/s^2]']", "Channel B"
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out).set_index("run_id")
    assert m.loc[rid, "status"] == "rejected"
    assert f"could be the acceleration: {names}" in m.loc[rid, "reason"]
    assert "accelerometer.channel" in m.loc[rid, "reason"]
    # the campaign key chooses one; every other lab CSV of the campaign must have it too
    toml = camp / "campaign.toml"
    toml.write_text(toml.read_text().replace("[accelerometer]",
                                             f'[accelerometer]\nchannel = "{key}"'))
    main(["ingest", str(camp), "--out", str(out), "--quiet"])
    m = _manifest(out).set_index("run_id")
    assert m.loc[rid, "status"] == "accepted"
    assert _alpha(out, rid) == pytest.approx(truth, rel=1e-6)
    others = m[(m.kind == "waveform") & m.input.str.endswith(".csv") & (m.index != rid)]
    assert len(others) and (others.status == "rejected").all()
    assert f"no column named '{key}' (accelerometer.channel)" in others.reason.iloc[0]


def test_pick_reads_the_channel_it_is_told(camp, capsys):
    _, path = _csv_waveform(camp)
    _three_axes(path)
    assert main(["pick", str(path), "--json"]) == 2
    assert "3 columns could be the acceleration" in capsys.readouterr().err
    assert main(["pick", str(path), "--channel", "acc_z [m/s^2]", "--json"]) == 0
    z = capsys.readouterr().out
    assert main(["pick", str(path), "--channel", "acc_x", "--json"]) == 0
    x = capsys.readouterr().out
    import json
    assert json.loads(z)["alpha_peak_mps2"] == pytest.approx(
        10 * json.loads(x)["alpha_peak_mps2"], rel=1e-4)


# -- item 3: ObsPy read waveform paths as glob patterns ---------------------------------------

def _scale_mseed(path, factor):
    from obspy import read

    st = read(str(path))  # (a plain name here: this test's own files)
    st[0].data = (st[0].data * factor).astype(st[0].data.dtype)
    st.write(str(path), format="MSEED")


def test_a_campaign_folder_with_brackets_reads_its_own_miniseed_files(synth_campaign, tmp_path):
    """Before: in `camp [t]` beside `camp t`, a shot's alpha came from `camp t/waveforms/...`
    (outside the campaign) while shots.csv recorded the intended file's SHA-256; in `camp [wet]`
    every miniSEED shot was rejected."""
    src, _ = synth_campaign
    ours, other = tmp_path / "camp [t]", tmp_path / "camp t"
    shutil.copytree(src, ours)
    shutil.copytree(src, other)
    mseed = sorted(p.name for p in (other / "waveforms").glob("*.mseed"))
    assert mseed
    for name in mseed:
        _scale_mseed(other / "waveforms" / name, 2.0)
    ref = tmp_path / "ref"
    main(["ingest", str(src), "--out", str(ref), "--quiet"])
    out = tmp_path / "out"
    main(["ingest", str(ours), "--out", str(out), "--quiet"])
    a = pd.read_csv(ref / "shots.csv").set_index("run_id")
    b = pd.read_csv(out / "shots.csv").set_index("run_id")
    m = _manifest(out)
    assert not (m.status == "rejected").any()
    is_mseed = b.waveform.str.endswith(".mseed")
    assert is_mseed.sum() == len(mseed)
    assert b.alpha_peak_mps2.to_dict() == pytest.approx(a.alpha_peak_mps2.to_dict(), rel=1e-9)
    assert (b.sha256 == a.sha256).all()
    # and a folder whose brackets match nothing at all
    wet = tmp_path / "camp [wet]"
    shutil.copytree(src, wet)
    assert main(["ingest", str(wet), "--out", str(tmp_path / "wet"), "--quiet"]) == 0


def test_a_bracketed_file_name_does_not_read_a_symbolic_link_out_of_the_campaign(camp,
                                                                                 tmp_path):
    """Before: `waveforms/X[1].mseed` read `waveforms/X1.mseed`, a link out of the campaign,
    past the self-contained check."""
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    i = int(runs.index[runs.waveform.str.endswith(".mseed")][0])
    rid, rel = runs.loc[i, "run_id"], runs.loc[i, "waveform"]
    ref = tmp_path / "ref"
    main(["ingest", str(camp), "--out", str(ref), "--quiet"])
    outside = tmp_path / "elsewhere.mseed"
    shutil.copy(camp / rel, outside)
    _scale_mseed(outside, 3.0)
    (camp / rel).rename(camp / "waveforms" / "X[1].mseed")
    (camp / "waveforms" / "X1.mseed").symlink_to(outside)
    runs.loc[i, "waveform"] = "waveforms/X[1].mseed"
    runs.to_csv(camp / "runs.csv", index=False)
    out = tmp_path / "out"
    main(["ingest", str(camp), "--out", str(out), "--quiet"])
    m = _manifest(out).set_index("input")
    assert m.loc["waveforms/X[1].mseed", "status"] == "accepted"
    assert _alpha(out, rid) == pytest.approx(_alpha(ref, rid), rel=1e-9)


# -- item 4: theta written in radians ---------------------------------------------------------

def test_angles_in_radians_are_said(camp, tmp_path, capsys):
    """Before: theta_deg and theta_m_deg in radians gave a k far from the truth, exit 0, and
    notes of "a collapse at 1.19 deg" with no hint."""
    import numpy as np

    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    runs["theta_deg"] = [f"{np.radians(float(x)):.4f}" for x in runs.theta_deg]
    runs.to_csv(camp / "runs.csv", index=False)
    th = pd.read_csv(camp / "theta_m.csv")
    th["theta_m_deg"] = np.radians(th.theta_m_deg).round(4)
    th.to_csv(camp / "theta_m.csv", index=False)
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    err = capsys.readouterr().err
    for col, name in (("theta_deg", "runs.csv"), ("theta_m_deg", "theta_m.csv")):
        assert f"warning: every {col} in {name} is between" in err
    assert err.count("did you write them in radians?") == 2


def test_angles_in_degrees_are_not_called_radians(camp):
    from labkit.campaign import ingest_campaign

    ing = ingest_campaign(camp, progress=False)
    assert not any("radians" in n for n in ing.notes)


# -- item 5: --out the campaign folder rewrote its raw files ----------------------------------

@pytest.mark.parametrize("cmd", ["ingest", "report"])
@pytest.mark.parametrize("where", [".", "waveforms", "waveforms/.."])
def test_an_out_folder_among_the_campaign_files_is_refused(camp, capsys, cmd, where):
    """Before: `labkit ingest X --out X` rewrote the raw theta_m.csv (a rejected row deleted
    from the raw file)."""
    before = {p: p.read_bytes() for p in camp.rglob("*") if p.is_file()}
    out = camp / where
    assert main([cmd, str(camp), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    if where == "waveforms":
        assert "--out lies inside the campaign folder" in err and "and holds" in err
    else:
        assert "--out is the campaign folder" in err
    after = {p: p.read_bytes() for p in camp.rglob("*") if p.is_file()}
    assert after == before


def test_a_new_folder_inside_the_campaign_is_allowed(camp):
    """dem's guide writes `labkit report runs/wet --out runs/wet/labkit`: a folder that holds
    none of the campaign's inputs."""
    before = {p: p.read_bytes() for p in camp.rglob("*") if p.is_file()}
    assert main(["ingest", str(camp), "--out", str(camp / "labkit"), "--quiet"]) == 0
    after = {p: p.read_bytes() for p in camp.rglob("*")
             if p.is_file() and "labkit" not in p.parts}
    assert after == before


def test_write_ingest_refuses_the_campaign_folder(camp):
    from labkit.campaign import ingest_campaign, write_ingest
    from labkit.errors import InputError

    ing = ingest_campaign(camp, progress=False)
    with pytest.raises(InputError, match="is the campaign folder"):
        write_ingest(ing, camp)


# -- item 6: one waveform named by several shots ----------------------------------------------

def test_one_waveform_named_by_several_shots_rejects_them_all_naming_each(camp, tmp_path):
    """Before: three run_ids naming one file were all accepted, exit 0, no word."""
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    first = runs.waveform.iloc[0]
    runs.loc[2, "waveform"] = first
    runs.loc[6, "waveform"] = "./" + first
    runs.to_csv(camp / "runs.csv", index=False)
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out)
    rej = m[m.status == "rejected"].set_index("run_id")
    ids = [runs.run_id[i] for i in (0, 2, 6)]
    assert sorted(rej.index) == sorted(ids)
    for rid in ids:
        assert "the same file is the waveform of 3 shots" in rej.loc[rid, "reason"]
        assert all(f"'{other}' (line" in rej.loc[rid, "reason"] for other in ids)
    shots = pd.read_csv(out / "shots.csv", dtype=str)
    assert not set(ids) & set(shots.run_id)


# -- item 8: nan, inf and 1e-300 in campaign.toml ---------------------------------------------

def _set_key(camp, key, value):
    toml = camp / "campaign.toml"
    lines = toml.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.split("=")[0].strip() == key)
    lines[i] = f"{key} = {value}"
    toml.write_text("\n".join(lines) + "\n")
    return i + 1


@pytest.mark.parametrize("key", ["grain_diameter_mm", "gravity_mps2", "container_width_mm",
                                 "layer_thickness_mm", "sampling_rate_hz"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e-300", "1e300"])
def test_a_non_finite_or_absurd_set_up_number_is_refused_with_its_key(camp, tmp_path, capsys,
                                                                      key, value):
    """Before: `sampling_rate_hz = nan` switched the rate check off (exit 0); grain, gravity,
    width or thickness at nan/inf/1e-300 failed late with "math domain error", lmfit's NaN
    text or a traceback, naming neither the file nor the key."""
    line = _set_key(camp, key, value)
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"campaign.toml, line {line}: key '" in err and f".{key}'" in err
    if value in ("nan", "inf", "-inf"):
        assert "is not a finite number" in err
    else:
        assert "minimum" in err or "maximum" in err


def test_a_layer_thinner_than_a_grain_is_refused(camp, tmp_path, capsys):
    line = _set_key(camp, "layer_thickness_mm", "0.1")
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"campaign.toml, line {line}: key 'setup.layer_thickness_mm' (0.1)" in err
    assert "Z/d_g = 0.25 grains: expected 1 to 100000" in err


def test_nan_in_the_reduction_table_is_refused(camp, tmp_path, capsys):
    toml = camp / "campaign.toml"
    toml.write_text(toml.read_text() + "\n[reduction]\npulse_window_s = inf\n")
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "key 'reduction.pulse_window_s': inf is not a finite number" in \
        capsys.readouterr().err


# -- item 9: one shot with alpha_peak = inf ---------------------------------------------------

def test_one_shot_of_huge_samples_is_rejected_and_the_report_is_written(camp, tmp_path):
    """Before: samples x 1e300 gave alpha_peak = inf at ingest, exit 0; `report` then exited 2
    with lmfit's (or matplotlib's) text, named no shot and wrote no tables."""
    rid, path = _csv_waveform(camp)
    d = pd.read_csv(path)
    d["accel_mps2"] *= 1e300
    d.to_csv(path, index=False, float_format="%.9g")
    out = tmp_path / "rep"
    assert main(["report", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out).set_index("run_id")
    assert m.loc[rid, "status"] == "rejected"
    assert "samples beyond 1e+09 m/s2" in m.loc[rid, "reason"]
    assert f"run_id '{rid}'" in m.loc[rid, "reason"] and "line 2" in m.loc[rid, "reason"]
    for name in ("index.html", "k.json", "shots.csv", "k_table.csv"):
        assert (out / name).exists()
    assert rid not in set(pd.read_csv(out / "shots.csv", dtype=str).run_id)


def test_a_reduction_with_non_finite_numbers_is_a_rejection(monkeypatch):
    from labkit import campaign
    from labkit.errors import ReductionError
    from labkit.reduce import PeakResult

    res = PeakResult(float("inf"), 0.0, 0.0, 0.0, 1.0, float("inf"), -1)
    with pytest.raises(ReductionError, match="alpha_peak_mps2 = inf"):
        campaign._check_finite(res)


# -- item 13 (in part): epoch time stamps, exclude = FALSE, 1_5 -------------------------------

def test_unix_epoch_time_stamps_are_read_as_uniform(camp, tmp_path):
    """Before: a time column of Unix-epoch seconds was rejected as "not uniformly sampled"
    (float64 keeps ~0.2 us of 1.7e9 s: rounding read as jitter)."""
    from labkit.io.waveform import read_waveform
    from labkit.reduce import reduce_trace

    _, path = _csv_waveform(camp)
    d = pd.read_csv(path)
    step_us = round(1e6 * (d.time_s[1] - d.time_s[0]))
    epoch = tmp_path / "epoch.csv"
    epoch.write_text("time_s,accel_mps2\n" + "".join(
        f"1734567890.{i * step_us:06d},{a!r}\n" for i, a in enumerate(d.accel_mps2)))
    tr = read_waveform(epoch)[0]
    assert tr.stats.sampling_rate == pytest.approx(1e6 / step_us, rel=1e-12)
    assert tr.stats.labkit.time_origin_s == pytest.approx(1734567890.0)
    ref = read_waveform(path)[0]
    assert reduce_trace(tr).alpha_peak_mps2 == pytest.approx(
        reduce_trace(ref).alpha_peak_mps2, rel=1e-9)


def test_exclude_false_does_not_exclude_a_shot(camp, tmp_path):
    """Before: `exclude = FALSE` (a spreadsheet's boolean column) counted as a reason."""
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    runs["exclude"] = ["FALSE", "no", "0", "sensor knocked"] + ["false"] * (len(runs) - 4)
    runs.to_csv(camp / "runs.csv", index=False)
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 0
    m = _manifest(out)
    w = m[m.kind == "waveform"].set_index("run_id")
    assert list(w.status[w.status == "excluded"].index) == [runs.run_id[3]]
    assert w.loc[runs.run_id[3], "reason"] == "excluded: sensor knocked"


@pytest.mark.parametrize("value", ["1_5", "6_0.5"])
def test_an_underscore_in_a_number_is_not_a_digit_group(camp, tmp_path, value):
    """Before: `1_5` in runs.csv was read as 15 (Python's float accepts digit groups)."""
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    runs.loc[4, "theta_deg"] = value
    runs.to_csv(camp / "runs.csv", index=False)
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out)
    rej = m[m.status == "rejected"]
    assert list(rej.run_id) == [runs.run_id[4]]
    assert f"field 'theta_deg': expected a number, found '{value}'" in rej.reason.iloc[0]


# -- items 10-12 (in part): encodings, a FIFO, a deeply nested TOML ---------------------------

@pytest.mark.parametrize("name", ["runs.csv", "campaign.toml", "theta_m.csv"])
def test_utf16_and_utf8_with_bom_are_read(camp, tmp_path, name):
    """Excel writes both; UTF-16 gave "'utf-8' codec can't decode byte 0xff"."""
    ref = tmp_path / "ref"
    main(["ingest", str(camp), "--out", str(ref), "--quiet"])
    text = (camp / name).read_text()
    for enc in ("utf-16", "utf-8-sig"):
        (camp / name).write_bytes(text.encode(enc))
        out = tmp_path / enc
        assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 0
        assert (out / "shots.csv").read_text() == (ref / "shots.csv").read_text()


def test_a_latin1_run_sheet_names_its_file_and_line(camp, tmp_path, capsys):
    """Before: "'utf-8' codec can't decode byte 0xb0 in position 79", no file, no line."""
    lines = _lines(camp / "runs.csv")
    lines[3] = lines[3][: -len("synthetic")] + "tilt 0.5°"
    (camp / "runs.csv").write_bytes(("\n".join(lines) + "\n").encode("latin-1"))
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "runs.csv, line 4: not UTF-8: byte 0xb0 ('°' in Latin-1)" in err


@pytest.mark.parametrize("name", ["runs.csv", "campaign.toml"])
def test_a_fifo_as_a_table_is_refused_unread(camp, tmp_path, capsys, name):
    """Before: a FIFO as runs.csv or campaign.toml blocked forever."""
    (camp / name).unlink()
    os.mkfifo(camp / name)
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert f"{name}: not a regular file" in capsys.readouterr().err


def test_a_deeply_nested_toml_is_refused_without_a_traceback(camp, tmp_path, capsys):
    """Before: a RecursionError traceback."""
    toml = camp / "campaign.toml"
    toml.write_text(toml.read_text() + "\n[campaign2]\nx = " + "[" * 50000 + "]" * 50000 + "\n")
    assert main(["ingest", str(camp), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "campaign.toml" in err


def test_a_lowpass_above_nyquist_is_said_in_words(camp, capsys):
    """Before: scipy's "Digital filter critical frequencies must be 0 < Wn < 1"."""
    _, path = _csv_waveform(camp)
    assert main(["pick", str(path), "--lowpass-hz", "30000"]) == 2
    err = capsys.readouterr().err
    assert "lowpass_hz = 30000 Hz is at or above the record's Nyquist frequency (25000 Hz" in err


def test_messages_show_numbers_not_numpy_reprs(tmp_path):
    """Before: "time is not increasing: np.float64(1e-05) after np.float64(2e-05)"."""
    from labkit.errors import InputError
    from labkit.io.labcsv import read_lab_csv

    p = tmp_path / "w.csv"
    p.write_text("time_s,accel_mps2\n0,1\n2e-5,2\n1e-5,3\n3e-5,1\n4e-5,1\n")
    with pytest.raises(InputError) as exc:
        read_lab_csv(p)
    assert "time is not increasing: 1e-05 after 2e-05" in str(exc.value)
    assert "np.float64" not in str(exc.value)


def test_a_record_over_the_size_limit_is_rejected_unread(camp, tmp_path):
    """Before: a 2 GB sparse CSV took 6.4 GB of memory (a sparse .mseed ran past 300 s)."""
    rid, path = _csv_waveform(camp)
    with open(path, "r+b") as fh:  # a sparse file: 300 MB that take no room on disk
        fh.truncate(300_000_000)
    out = tmp_path / "out"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    m = _manifest(out).set_index("run_id")
    assert m.loc[rid, "status"] == "rejected"
    assert "300 MB, over the 256 MB a record may have (accelerometer.max_record_mb" in \
        m.loc[rid, "reason"]
    toml = camp / "campaign.toml"
    toml.write_text(toml.read_text().replace("[accelerometer]",
                                             "[accelerometer]\nmax_record_mb = 0.001"))
    main(["ingest", str(camp), "--out", str(out), "--quiet"])
    m = _manifest(out)
    assert (m[m.kind == "waveform"].status == "rejected").all()


def test_a_gzipped_miniseed_in_a_bracketed_folder_is_read(synth_campaign, tmp_path):
    """ObsPy opens compressed files itself only when given a name; labkit gives it bytes and
    opens them first (test_public_records reads Kinemetrics .evt.gz the same way)."""
    import gzip

    from labkit.io.waveform import read_waveform

    src, _ = synth_campaign
    mseed = next((src / "waveforms").glob("*.mseed"))
    d = tmp_path / "camp [gz]"
    d.mkdir()
    (d / "x[1].mseed.gz").write_bytes(gzip.compress(mseed.read_bytes()))
    got, want = read_waveform(d / "x[1].mseed.gz")[0], read_waveform(mseed)[0]
    assert (got.data == want.data).all() and got.stats.sampling_rate == want.stats.sampling_rate
