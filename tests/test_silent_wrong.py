"""Nothing silently wrong and nothing lost under the files labs really produce (issue 37,
items 1-9): each test's input is the issue's reproduction, on a copy of a synthetic campaign.
"""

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
