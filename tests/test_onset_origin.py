"""The impact at the record's time 0 (ReductionParams.onset_method = 'origin'): a triggered
record, or a simulated shot that knows when its projectile touches, is read at the impact
instead of at the first excursion that stands above the noise.

Found on the simulated campaigns (2026-12-18): a slow shot's pulse (a 0.012 m/s projectile)
does not stand 8 noise sigmas above the sensor's noise, and the threshold onset then took the
layer's own motion 55 ms later for the impact: of the committed records, 35 of 177 shots of
the wet campaign and 8 of 15 of the 12-grain layers had their onset more than 5 ms after the
projectile touched (up to 147 ms), alpha_peak read from that later motion."""

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from labkit.errors import InputError, ReductionError
from labkit.io import read_waveform
from labkit.reduce import ReductionParams, reduce_samples, reduce_trace

FS = 5e4
DATA = Path(__file__).parent / "data"


def _record(seed=0):
    """0.2 s at 50 kS/s from t = -20 ms: 6 mm/s2 noise, a weak downward half-sine of 0.03
    m/s2 (5 sigma) over 0.4 ms at t = 0.2 ms, and the layer's motion later: a 1.2 m/s2 swing
    over 2 ms at t = 55 ms."""
    t = -0.02 + np.arange(10_000) / FS
    x = 9.0 + np.random.default_rng(seed).normal(0, 6e-3, t.size)
    s = t - 2e-4
    on = (s >= 0) & (s < 4e-4)
    x[on] -= 0.03 * np.sin(np.pi * s[on] / 4e-4)
    s = t - 0.055
    on = (s >= 0) & (s < 2e-3)
    x[on] -= 1.2 * np.sin(np.pi * s[on] / 2e-3)
    return t, x


def test_origin_reads_the_weak_impact_where_threshold_takes_the_later_motion():
    t, x = _record()
    kw = dict(expected_polarity=-1, peak_sign="declared", search_window_s=4e-3)
    thr = reduce_samples(x, FS, t[0], ReductionParams(**kw))
    assert thr.onset_s == pytest.approx(0.055, abs=2e-4)  # the control: the later motion
    assert thr.alpha_peak_mps2 == pytest.approx(1.2, rel=0.02)
    org = reduce_samples(x, FS, t[0], ReductionParams(onset_method="origin", **kw))
    assert org.onset_s == pytest.approx(0.0, abs=1 / FS)
    assert org.t_peak_s == pytest.approx(4e-4, abs=1e-4)  # the half-sine's top
    # the weak pulse's top plus the noise at it: within 4 noise sigmas of 0.03
    assert abs(org.alpha_peak_mps2 - 0.03) < 4 * 6e-3
    assert org.baseline_mps2 == pytest.approx(9.0, abs=3e-3)
    assert org.baseline_window_s[1] <= 0.0  # the baseline is the lead's, before the impact


def test_origin_needs_samples_before_time_zero():
    t, x = _record()
    p = ReductionParams(onset_method="origin")
    with pytest.raises(ReductionError, match="time 0 .* lies outside it"):
        reduce_samples(x, FS, 0.001, p)  # a record that starts after its impact
    with pytest.raises(ReductionError, match="time 0"):
        reduce_samples(x, FS, -1.0, p)  # one that ends before it
    with pytest.raises(ValueError, match="onset_method"):
        ReductionParams(onset_method="trigger")


@pytest.mark.parametrize("run_id,thr_onset_s,thr_alpha,alpha", [
    ("DEM-W0069-s2-01", 0.0547948, 1.19970, 0.14710),
    ("DEM-W0069-s2-05", 0.0556948, 1.50117, 0.07098)])
def test_two_simulated_slow_shots_are_read_at_their_impact(tmp_path, run_id, thr_onset_s,
                                                           thr_alpha, alpha):
    """Two shots of the 6-grain depth study (reports/dem_depth; projectiles at 0.012 and 0.023
    m/s; the simulated accelerometer: Gaussian 6 mm/s2 noise, 50 kS/s, 10 kHz), read with their
    campaign's [reduction] (declared side, 3.94 ms window). With the threshold onset (the
    control) alpha_peak was the layer's motion 55 ms after the touch; at the origin it is the
    impact's pulse, 1 ms after (the second one's under the noise's 10 sigmas: flagged)."""
    src = DATA / f"{run_id}.csv.gz"
    with gzip.open(src) as f, open(tmp_path / f"{run_id}.csv", "wb") as g:
        shutil.copyfileobj(f, g)
    tr = read_waveform(tmp_path / f"{run_id}.csv")[0]
    kw = dict(expected_polarity=-1, peak_sign="declared", search_window_s=0.00394019,
              pulse_window_s=0.00394019)
    thr = reduce_trace(tr.copy(), ReductionParams(**kw))
    assert thr.onset_s == pytest.approx(thr_onset_s, abs=2e-5)
    assert thr.alpha_peak_mps2 == pytest.approx(thr_alpha, rel=1e-4)
    org = reduce_trace(tr.copy(), ReductionParams(onset_method="origin", **kw))
    assert 0 <= org.onset_s < 1 / FS
    assert 0 < org.t_peak_s < 2e-3
    assert org.alpha_peak_mps2 == pytest.approx(alpha, rel=1e-3)
    assert ("low_snr" in org.flags) == (org.snr < 10)


def test_a_campaign_declares_it_and_the_cli_takes_it(tmp_path, capsys):
    """[reduction] onset_method = 'origin' in campaign.toml reaches the reduction (the
    simulated campaigns write it); --onset-method origin on the command line too; a record
    without samples before its time 0 is then rejected with the reason."""
    from labkit.campaign import ingest_campaign
    from labkit.cli import main
    from labkit.io import write_lab_csv
    from labkit.synth import write_campaign

    root = tmp_path / "c"
    write_campaign(root, seed=3)
    toml = (root / "campaign.toml").read_text()
    assert "onset_method" not in toml
    t, x = _record()
    write_lab_csv(root / "waveforms" / "slow.csv", t, x)
    runs = (root / "runs.csv").read_text().splitlines()
    head = runs[0].split(",")
    row = dict.fromkeys(head, "")
    row.update(run_id="SLOW", W="0.01", theta_deg="60", outcome="crater",
               waveform="waveforms/slow.csv")
    (root / "runs.csv").write_text("\n".join(runs + [",".join(row[h] for h in head)]) + "\n")
    ing = ingest_campaign(root, progress=False, reduction={"search_window_s": 4e-3})
    slow = ing.shots.set_index("run_id").loc["SLOW"]
    assert slow["onset_s"] == pytest.approx(0.055, abs=2e-4)
    (root / "campaign.toml").write_text(toml.replace("[reduction]", "[reduction]\nonset_method = \"origin\"")
                                        if "[reduction]" in toml else
                                        toml + "\n[reduction]\nonset_method = \"origin\"\n")
    ing = ingest_campaign(root, progress=False, reduction={"search_window_s": 4e-3})
    assert ing.params.onset_method == "origin"
    slow = ing.shots.set_index("run_id").loc["SLOW"]
    assert abs(slow["onset_s"]) <= 1 / FS
    assert main(["pick", str(root / "waveforms" / "slow.csv"), "--json", "--onset-method",
                 "origin", "--search-window-ms", "4"]) == 0
    import json

    assert abs(json.loads(capsys.readouterr().out)["onset_s"]) <= 1 / FS
    late = tmp_path / "late.csv"
    write_lab_csv(late, t + 0.03, x)  # starts after its time 0
    with pytest.raises(InputError, match="time 0"):
        reduce_trace(read_waveform(late)[0], ReductionParams(onset_method="origin"))
