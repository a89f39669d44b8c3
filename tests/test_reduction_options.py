"""Every reduction option reaches the reduction (issue 22): each CLI option of labkit ingest,
and each key of campaign.toml's [reduction] table, changes what it should in shots.csv.

The record: 50 kS/s, a baseline of 4.5 m/s2 that drifts at 2 m/s3, white noise of 6 mm/s2,
a 1 ms half-sine pulse of -8.2 m/s2 (the paper's mean) at 20 ms, ringing after it."""

import shutil

import numpy as np
import pandas as pd
import pytest

from labkit.cli import main
from labkit.reduce import ReductionParams, params_from_setup
from tests.test_ingest import GOOD_TOML

FS = 5e4


def _campaign(root, rng, toml_extra=""):
    (root / "waveforms").mkdir(parents=True)
    t = np.arange(int(0.06 * FS)) / FS
    x = 4.5 + 2.0 * t + rng.normal(0, 6e-3, t.size)
    s = t - 0.02
    on = (s >= 0) & (s < 1e-3)
    x[on] -= 8.2 * np.sin(np.pi * s[on] / 1e-3)
    ring = s >= 1e-3
    x[ring] += 1.0 * np.sin(2 * np.pi * 3e3 * (s[ring] - 1e-3)) * np.exp(-(s[ring] - 1e-3) / 2e-3)
    pd.DataFrame({"time_s": t, "accel_mps2": x}).to_csv(root / "waveforms" / "a.csv",
                                                         index=False, float_format="%.9g")
    (root / "runs.csv").write_text("run_id,W,theta_deg,outcome,waveform\n"
                                   "S1,0.0069,60,crater,waveforms/a.csv\n")
    (root / "theta_m.csv").write_text("W,theta_m_deg\n0.0069,65\n")
    (root / "campaign.toml").write_text(GOOD_TOML + 'unit = "m/s^2"\ntime_unit = "s"\n'
                                        + toml_extra)
    return root


def _row(root, tmp, *opts):
    out = tmp / ("o" + "_".join(o.strip("-") for o in opts)[:40])
    if out.exists():
        shutil.rmtree(out)
    assert main(["ingest", str(root), "--out", str(out), "--quiet", *opts]) == 0
    return pd.read_csv(out / "shots.csv").iloc[0]


@pytest.fixture
def camp(tmp_path, rng):
    return _campaign(tmp_path / "camp", rng)


@pytest.mark.parametrize("opts, check", [
    # a higher threshold: a later onset
    (["--onset-sigma", "200"], lambda a, b: b.onset_s > a.onset_s),
    # the linear baseline follows the drift: its level at the onset differs from the mean's
    # by about half the window's drift (2 m/s3 x 5 ms / 2 = 5 mm/s2)
    (["--baseline", "linear"], lambda a, b: abs(b.baseline_mps2 - a.baseline_mps2) > 3e-3),
    # a longer baseline window (15 ms, not 5 and its 200-sample floor): an older, lower level
    # (the drift: ~2 m/s3 x 5 ms)
    (["--baseline-window-ms", "15"], lambda a, b: b.baseline_mps2 < a.baseline_mps2 - 5e-3),
    # a 2 kHz low-pass reshapes the pulse and its 3 kHz ringing: another peak (+0.8 %)
    (["--lowpass-hz", "2000"],
     lambda a, b: abs(b.alpha_peak_mps2 / a.alpha_peak_mps2 - 1) > 5e-3),
    # no sub-sample refinement: the top sample itself, another value
    (["--no-refine"], lambda a, b: b.alpha_peak_mps2 != a.alpha_peak_mps2),
    # a min SNR above this record's (~1,400): flagged low_snr
    # (b["flags"]: a Series' .flags is pandas' own attribute)
    (["--min-snr", "1e5"], lambda a, b: "low_snr" in str(b["flags"]) and "low_snr" not in
     str(a["flags"])),
    # a search window ending before the pulse's top: the peak within it, sin(0.2 pi) of the
    # top (the refinement reads no sample beyond the window; it did, and gave the top)
    (["--search-window-ms", "0.2"],
     lambda a, b: b.alpha_peak_mps2 < 0.65 * a.alpha_peak_mps2),
    # the pulse window: the first pulse's peak is read within it
    (["--pulse-window-ms", "0.3"], lambda a, b: b.first_pulse_mps2 < 0.9 * a.first_pulse_mps2),
])
def test_each_cli_option_changes_what_it_should(camp, tmp_path, opts, check):
    a = _row(camp, tmp_path)
    b = _row(camp, tmp_path, *opts)
    assert check(a, b), (opts, a.to_dict(), b.to_dict())


def test_onset_method_stalta_reaches_the_reduction(camp, tmp_path, rng):
    """On an impulsive pulse the STA/LTA trigger and the threshold agree (to the sample:
    measured); on a record shorter than the LTA window (5 ms) only STA/LTA refuses, with its
    own reason."""
    a, b = _row(camp, tmp_path), _row(camp, tmp_path, "--onset-method", "stalta")
    assert abs(b.onset_s - a.onset_s) <= 2 / FS
    short = tmp_path / "short"
    _campaign(short, rng)
    df = pd.read_csv(short / "waveforms" / "a.csv")
    df[(df.time_s > 0.017) & (df.time_s < 0.021)].to_csv(short / "waveforms" / "a.csv",
                                                           index=False)
    out = tmp_path / "os"
    assert main(["ingest", str(short), "--out", str(out), "--quiet",
                 "--onset-method", "stalta"]) == 1
    assert "shorter than the LTA window" in (out / "manifest.csv").read_text()


def test_data_root_admits_waveforms_outside_the_campaign(camp, tmp_path):
    """runs.csv names ../disk/waveforms/a.csv: refused as outside the campaign, admitted with
    --data-root naming that folder."""
    elsewhere = tmp_path / "disk" / "waveforms"
    elsewhere.parent.mkdir()
    shutil.move(str(camp / "waveforms"), str(elsewhere))
    runs = (camp / "runs.csv").read_text().replace("waveforms/a.csv", "../disk/waveforms/a.csv")
    (camp / "runs.csv").write_text(runs)
    out = tmp_path / "o1"
    assert main(["ingest", str(camp), "--out", str(out), "--quiet"]) == 1
    assert "resolves outside the campaign folder" in (out / "manifest.csv").read_text()
    assert main(["ingest", str(camp), "--out", str(out), "--quiet", "--data-root",
                 str(tmp_path / "disk")]) == 0
    assert pd.read_csv(out / "shots.csv").iloc[0]["run_id"] == "S1"


@pytest.mark.parametrize("key, value", [
    ("onset_method", '"stalta"'), ("onset_threshold_sigma", "12.0"), ("lead_fraction", "0.3"),
    ("baseline_window_s", "0.002"), ("baseline_window_samples", "100"),
    ("baseline_gap_s", "0.0005"), ("baseline_gap_samples", "5"), ("baseline_min_s", "0.002"),
    ("baseline_min_samples", "60"), ("search_window_s", "0.003"), ("pulse_window_s", "0.002"),
    ("pulse_window_samples", "7"), ("baseline_mode", '"linear"'), ("lowpass_hz", "5000.0"),
    ("refine_peak", "false"), ("min_snr", "20.0"), ("peak_sign", '"declared"'),
    ("min_pulse_samples", "4"), ("min_pulse_s", "0.0002"),
])
def test_each_reduction_key_of_campaign_toml_reaches_the_parameters(tmp_path, rng, key, value):
    """Each key of the schema's [reduction] table: read from campaign.toml into
    ReductionParams with its value (not the default), and the campaign ingests."""
    import tomllib

    from labkit.io.campaign import read_setup

    root = _campaign(tmp_path / "camp", rng, f"[reduction]\n{key} = {value}\n")
    setup, _ = read_setup(root / "campaign.toml")
    p = params_from_setup(setup)
    want = tomllib.loads(f"v = {value}")["v"]
    assert getattr(p, key) == want != getattr(ReductionParams(), key)
    assert main(["ingest", str(root), "--out", str(tmp_path / "o"), "--quiet"]) == 0


def test_every_schema_key_is_tested_here():
    import json
    from pathlib import Path

    import raw_data_schema

    schema = json.loads((Path(raw_data_schema.__file__).parent / "campaign.schema.json")
                        .read_text())
    keys = set(schema["properties"]["reduction"]["properties"])
    tested = {k for k, _ in test_each_reduction_key_of_campaign_toml_reaches_the_parameters
              .pytestmark[0].args[1]}
    assert keys == tested


def test_the_onset_methods_are_the_same_everywhere():
    """The CLI spells the onset methods out (it imports no scientific package at start-up), the
    schema lists them as data: both are labkit.reduce.ONSET_METHODS, which ReductionParams
    accepts."""
    import json
    from pathlib import Path

    import raw_data_schema
    from labkit.cli import _parser
    from labkit.reduce import ONSET_METHODS

    schema = json.loads((Path(raw_data_schema.__file__).parent / "campaign.schema.json")
                        .read_text())
    assert tuple(schema["properties"]["reduction"]["properties"]["onset_method"]["enum"]) \
        == ONSET_METHODS
    for cmd in ("pick", "ingest", "report", "criteria"):
        sub = next(a for a in _parser(cmd)._actions if a.dest == "cmd").choices[cmd]
        acts = [a for a in sub._actions if "--onset-method" in a.option_strings]
        assert [tuple(a.choices) for a in acts] == [ONSET_METHODS], cmd
    for m in ONSET_METHODS:
        assert ReductionParams(onset_method=m).onset_method == m
