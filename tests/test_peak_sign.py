"""alpha_peak read on the declared polarity's side (``peak_sign = 'declared'``, issue 21 item 2:
why ``polarity`` fired on a third of the simulated campaign's shots, and its fix).

The cause: the simulated record is the base grains' net vertical contact acceleration. The
pulse from above presses them down, then the glued beads push them back up; the grains start
and end at rest, so both lobes carry the same impulse and either may be the taller (measured:
the downward lobe taller in 61 of the 177 records of reports/dem_wet, in 21 of the 30 of a
3-grain layer). Read as the largest excursion of either sign, alpha_peak switched between the
two lobes from shot to shot, and a third of the shots carried a flag that said nothing. The
paper's DEM observable, and so k from the law, is one side: the downward peak (dem.bed.fit), also
the sign of the lab's spike (paper: "negative (downwards)").

The records: 50 kS/s, 6 mm/s2 of white noise, a baseline of 4.5 m/s2, a downward half-sine of
5 m/s2 over 0.4 ms followed by an upward one of 7 m/s2 over 0.3 ms (about the same impulse).
"""

import numpy as np
import pandas as pd
import pytest

from labkit.campaign import ingest_campaign
from labkit.cli import main
from labkit.reduce import POLARITY_OPPOSITE_RATIO, ReductionParams, reduce_samples
from raw_data_schema import validate_document
from tests.test_ingest import GOOD_TOML

FS = 5e4
DOWN, UP = 5.0, 7.0  # [m/s2]


def _biphasic(rng, down=DOWN, up=UP, n=int(0.05 * FS), onset=0.01, noise=6e-3):
    t = np.arange(n) / FS
    x = 4.5 + rng.normal(0, noise, n)
    s = t - onset
    a = (s >= 0) & (s < 4e-4)
    x[a] -= down * np.sin(np.pi * s[a] / 4e-4)
    b = (s >= 4e-4) & (s < 7e-4)
    x[b] += up * np.sin(np.pi * (s[b] - 4e-4) / 3e-4)
    return t, x


def test_the_declared_side_is_read_and_the_other_kept(rng):
    t, x = _biphasic(rng)
    # the largest excursion of either sign: the upward lobe, flagged against a negative spike
    big = reduce_samples(x, FS, params=ReductionParams(expected_polarity=-1))
    assert big.alpha_peak_mps2 == pytest.approx(UP, rel=5e-3)
    assert big.polarity == 1 and "polarity" in big.flags
    # on the declared side: the downward lobe, within 0.5 %, no flag, the other side beside it
    res = reduce_samples(x, FS, params=ReductionParams(expected_polarity=-1,
                                                       peak_sign="declared"))
    assert res.alpha_peak_mps2 == pytest.approx(DOWN, rel=5e-3)
    assert res.polarity == -1 and res.flags == ()
    assert res.extra["opposite_peak_mps2"] == pytest.approx(UP, rel=5e-3)
    assert res.t_peak_s == pytest.approx(0.01 + 2e-4, abs=2 / FS)
    # declared positive: the upward lobe, and the downward one as the opposite
    pos = reduce_samples(x, FS, params=ReductionParams(expected_polarity=1, peak_sign="declared"))
    assert pos.alpha_peak_mps2 == pytest.approx(UP, rel=5e-3)
    assert pos.extra["opposite_peak_mps2"] == pytest.approx(DOWN, rel=5e-3)


def test_a_record_whose_declared_side_is_small_is_flagged(rng):
    """A sensor mounted the other way: the declared side less than 1/2 of the other."""
    t, x = _biphasic(rng, down=0.8 * UP / POLARITY_OPPOSITE_RATIO)
    res = reduce_samples(x, FS, params=ReductionParams(expected_polarity=-1,
                                                       peak_sign="declared"))
    assert res.alpha_peak_mps2 < UP / POLARITY_OPPOSITE_RATIO and "polarity" in res.flags
    t, x = _biphasic(rng, down=0.6 * UP)  # 0.6: comparable lobes, no flag
    res = reduce_samples(x, FS, params=ReductionParams(expected_polarity=-1,
                                                       peak_sign="declared"))
    assert "polarity" not in res.flags


def test_bad_peak_sign_is_refused():
    with pytest.raises(ValueError, match="peak_sign"):
        ReductionParams(peak_sign="both")
    with pytest.raises(ValueError, match="needs a polarity"):
        ReductionParams(expected_polarity=0, peak_sign="declared")
    assert validate_document({"reduction": {"peak_sign": "both"}}, "campaign", "c.toml")
    assert not [v for v in validate_document({"reduction": {"peak_sign": "declared"}},
                                             "campaign", "c.toml") if "peak_sign" in str(v)]


def test_campaign_toml_and_the_cli_reach_the_reduction(tmp_path, rng):
    root = tmp_path / "camp"
    (root / "waveforms").mkdir(parents=True)
    t, x = _biphasic(rng)
    pd.DataFrame({"time_s": t, "accel_mps2": x}).to_csv(root / "waveforms" / "a.csv",
                                                         index=False, float_format="%.9g")
    (root / "runs.csv").write_text("run_id,W,theta_deg,outcome,waveform\n"
                                   "S1,0.0069,60,crater,waveforms/a.csv\n")
    (root / "theta_m.csv").write_text("W,theta_m_deg\n0.0069,65\n")
    toml = GOOD_TOML + 'unit = "m/s^2"\ntime_unit = "s"\npolarity = "negative"\n'
    (root / "campaign.toml").write_text(toml)
    s = ingest_campaign(root, progress=False).shots.set_index("run_id")
    assert s.loc["S1", "alpha_peak_mps2"] == pytest.approx(UP, rel=5e-3)
    # (and ringing: the larger excursion comes after the first pulse, the downward one)
    assert s.loc["S1", "flags"].split(";") == ["polarity", "ringing"]
    (root / "campaign.toml").write_text(toml + '[reduction]\npeak_sign = "declared"\n')
    s = ingest_campaign(root, progress=False).shots.set_index("run_id")
    assert s.loc["S1", "alpha_peak_mps2"] == pytest.approx(DOWN, rel=5e-3)
    assert s.loc["S1", "flags"] == ""
    assert s.loc["S1", "opposite_peak_mps2"] == pytest.approx(UP, rel=5e-3)
    # the CLI's --peak-sign overrides the file's
    assert main(["ingest", str(root), "--out", str(tmp_path / "o"), "--quiet",
                 "--peak-sign", "largest"]) == 0
    s = pd.read_csv(tmp_path / "o" / "shots.csv").set_index("run_id")
    assert s.loc["S1", "alpha_peak_mps2"] == pytest.approx(UP, rel=5e-3)
