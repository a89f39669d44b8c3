"""A one-record command imports what it needs when it needs it (issue 36): ``labkit pick``
loads neither scipy.constants (0.37 s) nor scipy.ndimage (0.72 s); the values and the
running maximum that replaced them equal scipy's. (How fast: benchmarks/startup.py.)"""

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from obspy import Trace
from scipy import constants as sc
from scipy.ndimage import maximum_filter1d

from labkit import constants
from labkit.reduce import trailing_max
from labkit.synth import SynthConfig, synth_waveform


def test_constants_equal_scipys():
    assert constants.STANDARD_GRAVITY_MPS2 == sc.g
    assert constants.MM_TO_M == sc.milli
    assert constants.G_TO_KG == sc.gram
    assert constants.TIME_UNITS_TO_S["ms"] == sc.milli
    assert constants.TIME_UNITS_TO_S["us"] == constants.TIME_UNITS_TO_S["µs"] == sc.micro
    assert constants.ACCEL_UNITS_TO_MPS2["g"] == sc.g
    assert constants.ACCEL_UNITS_TO_MPS2["mm/s2"] == sc.milli
    assert constants.VOLTAGE_UNITS_TO_V["mv"] == sc.milli


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=300), st.integers(2, 400))
def test_trailing_max_is_scipys_trailing_filter(values, n):
    a = np.array(values)
    ref = maximum_filter1d(a, n, origin=(n - 1) // 2, mode="nearest")
    assert np.array_equal(trailing_max(a, n), ref)
    # and what it says: the largest of the trailing n samples
    i = len(a) - 1
    assert trailing_max(a, n)[i] == a[max(0, i - n + 1):].max()


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    root = tmp_path_factory.mktemp("startup")
    cfg = SynthConfig(duration_s=0.05)
    t, x = synth_waveform(8.0, 7e-3, cfg, np.random.default_rng(5))
    csv = root / "shot.csv"
    with open(csv, "w") as fh:
        fh.write("time_s,accel_mps2\n")
        np.savetxt(fh, np.column_stack([t, x]), fmt="%.9g", delimiter=",")
    tr = Trace(data=x)
    tr.stats.sampling_rate = cfg.sampling_rate_hz
    mseed = root / "shot.mseed"
    tr.write(str(mseed), format="MSEED", encoding="FLOAT64")
    return {"csv": csv, "mseed": mseed}


@pytest.mark.parametrize("kind", ["csv", "mseed"])
def test_pick_of_one_record_imports_neither_scipy_constants_nor_ndimage(records, kind):
    code = ("import json, sys\n"
            "from labkit.cli import main\n"
            f"rc = main(['pick', {str(records[kind])!r}, '--json'])\n"
            "print(json.dumps({'rc': rc, 'scipy': sorted(m for m in sys.modules\n"
            "                  if m.split('.')[:2] in (['scipy', 'constants'], ['scipy', 'ndimage']))}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    out = r.stdout.strip().splitlines()
    picked = json.loads("\n".join(out[:-1]))
    assert abs(picked["alpha_peak_mps2"] - 8.0) < 0.2  # the pick ran on the record
    tail = json.loads(out[-1])
    assert tail["rc"] == 0
    assert tail["scipy"] == []
