"""The raw-data schemas: shipped in the package, enforced, and readable as data."""

import subprocess
import sys
import zipfile

import pytest

import raw_data_schema
from raw_data_schema import load_schema, validate_document, validate_table


@pytest.mark.parametrize("name", raw_data_schema.SCHEMA_NAMES)
def test_every_schema_loads(name):
    """Each schema is the file shipped beside the loader, and says what it is of."""
    import json
    from pathlib import Path

    doc = load_schema(name)
    on_disk = json.loads((Path(raw_data_schema.__file__).parent / f"{name}.schema.json")
                         .read_text())
    assert doc == on_disk and doc["title"] and doc["description"]
    if name in ("runs", "theta_m"):  # tables: named, typed fields
        assert all({"name", "type"} <= set(f) for f in doc["fields"])
    if name == "campaign":
        assert doc["required"] == ["setup", "accelerometer"]


def test_campaign_schema_rules():
    doc = {"setup": {"grain_diameter_mm": -1}, "accelerometer": {"sampling_rate_hz": 5e4}}
    v = validate_document(doc, "campaign", "c.toml")
    text = " | ".join(str(x) for x in v)
    assert "setup.grain_diameter_mm" in text and "container_width_mm" in text


def test_table_rules_and_line_numbers():
    header = ["run_id", "W", "theta_deg", "outcome", "waveform"]
    rows = [["a", "0.01", "30", "crater", "a.csv"], ["b", "x", "30", "crater", "b.csv"],
            ["a", "0.01", "95", "crater", "c.csv"], ["d", "0.01", "30", "", "d.csv"]]
    recs, row_v, table_v = validate_table(header, rows, "runs", "runs.csv")
    assert table_v == []
    assert recs == []  # a: duplicated; b: W text; the third: theta and duplicate; d: outcome
    msgs = {(v.line, v.field): v.message for v in row_v}
    assert msgs[(3, "W")] == "expected a number, found 'x'"
    assert msgs[(4, "theta_deg")].startswith("expected < 90")
    assert "duplicated value 'a'" in msgs[(2, "run_id")]
    assert msgs[(5, "outcome")] == "a value is required"


def test_unknown_and_missing_columns():
    _, _, tv = validate_table(["run_id", "W", "colour"], [["a", "0", "red"]], "runs", "r.csv")
    text = " ".join(v.message for v in tv)
    assert "missing required column(s)" in text and "unknown column(s) ['colour']" in text
    assert "did you mean" not in text  # nothing allowed is close to 'colour'


def test_a_misspelt_column_gets_a_did_you_mean():
    header = ["run_id", "W", "theta_dg", "outcome", "waveform"]
    _, _, tv = validate_table(header, [["a", "0", "10", "crater", "w.csv"]], "runs", "r.csv")
    text = " ".join(v.message for v in tv)
    assert "missing required column(s) ['theta_deg']" in text
    assert "unknown column(s) ['theta_dg'] ('theta_dg' -> did you mean 'theta_deg'?)" in text


@pytest.mark.slow
def test_schemas_ship_inside_the_wheel(tmp_path):
    """A non-editable install must find them: they are package data of raw_data_schema."""
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(tmp_path), str(root)], check=True)
    wheel = next(tmp_path.glob("labkit-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for n in raw_data_schema.SCHEMA_NAMES:
        assert f"raw_data_schema/{n}.schema.json" in names
    for mod in ("labkit/io/__init__.py", "labkit/cli.py", "dem/__init__.py"):
        assert mod in names


def test_a_column_in_other_case_gets_its_name_suggested():
    """Issue 37, item 13: `Run_ID` got no suggestion."""
    _, _, table_v = raw_data_schema.validate_table(
        ["Run_ID", "W", "theta_deg", "outcome", "waveform"], [["A", "0", "10", "crater", "a"]],
        "runs", "runs.csv")
    msg = " ".join(v.message for v in table_v)
    assert "'Run_ID' -> did you mean 'run_id'?" in msg
