"""runs.csv's exclude column (issue 25, item 7): a shot excluded with a reason stays in the
manifest and on the page as 'excluded: REASON' and leaves every fit and count; a record with
non-finite samples says how to repair or exclude it."""

import shutil

import pandas as pd
import pytest

from labkit.analysis import analyse_campaign
from labkit.cli import main


def _campaign(synth_campaign, tmp_path):
    root, truth = synth_campaign
    camp = tmp_path / "c"
    shutil.copytree(root, camp)
    return camp, truth


@pytest.mark.slow
def test_an_excluded_shot_is_said_and_left_out_of_every_fit_and_count(synth_campaign,
                                                                       tmp_path, capsys):
    camp, _ = _campaign(synth_campaign, tmp_path)
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    plateau = runs[runs["W"].astype(float) >= 0.0069]
    knocked, broken = plateau["run_id"].iloc[0], plateau["run_id"].iloc[1]
    runs["exclude"] = ""
    runs.loc[runs["run_id"] == knocked, "exclude"] = "sensor knocked during the shot"
    runs.loc[runs["run_id"] == broken, "exclude"] = "file truncated by the scope"
    runs.to_csv(camp / "runs.csv", index=False)
    wf = runs.loc[runs["run_id"] == broken, "waveform"].iloc[0]
    (camp / wf).write_text("time_s,accel_mps2\n0.0,nan\n")  # unreadable: excluded anyway
    before = analyse_campaign(synth_campaign[0], progress=False, n_draws=2000)
    an = analyse_campaign(camp, progress=False, n_draws=2000)
    m = an.ingest.manifest.set_index("run_id")
    assert m.loc[knocked, "status"] == "excluded"
    assert m.loc[knocked, "reason"] == "excluded: sensor knocked during the shot"
    assert m.loc[broken, "status"] == "excluded"
    assert m.loc[broken, "reason"].startswith("excluded: file truncated by the scope (its "
                                              "record could not be reduced either")
    assert an.ingest.n_rejected == 0
    # out of every fit and count
    assert knocked not in set(an.fit_shots["run_id"]) and broken not in set(an.fit_shots["run_id"])
    assert an.shot_fit.n == before.shot_fit.n - 2
    assert an.conditions["n_shots"].sum() == before.conditions["n_shots"].sum() - 2
    assert any("excluded by the run sheet" in n and knocked in n and broken in n
               for n in an.notes)
    # on the page, and the report's exit status is 0 (nothing was rejected)
    assert main(["report", str(camp), "--out", str(tmp_path / "r"), "--quiet",
                 "--draws", "2000"]) == 0
    html = (tmp_path / "r" / "index.html").read_text()
    assert "Excluded by the run sheet" in html
    assert "no: excluded: sensor knocked during the shot" in html


def test_a_non_finite_record_says_how_to_repair_or_exclude_it(synth_campaign, tmp_path):
    camp, _ = _campaign(synth_campaign, tmp_path)
    runs = pd.read_csv(camp / "runs.csv", dtype=str, keep_default_na=False)
    wf = runs["waveform"].iloc[0]
    lines = (camp / wf).read_text().splitlines()
    # a canonical or lab CSV: replace a data value by NaN; a binary format: skip this test
    if not wf.endswith((".csv", ".txt")):
        wf = next(w for w in runs["waveform"] if w.endswith(".csv"))
        lines = (camp / wf).read_text().splitlines()
    i = len(lines) // 2
    cells = lines[i].split(",")
    cells[-1] = "nan"
    lines[i] = ",".join(cells)
    (camp / wf).write_text("\n".join(lines) + "\n")
    an = analyse_campaign(camp, progress=False, n_draws=2000)
    rej = an.ingest.manifest[an.ingest.manifest["status"] == "rejected"]
    assert len(rej) == 1
    assert "non-finite" in rej["reason"].iloc[0]
    assert "exclude column" in rej["reason"].iloc[0]
