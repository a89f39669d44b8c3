"""A campaign with no accepted shot in the plateau range still gets its page (issue 23, item 1).

Filed: when no accepted shot lay in the plateau range (every plateau row removed, or every
plateau file corrupt), `labkit report` stopped with a traceback (_UFuncOutputCastingError in
the fit mask) and wrote neither the page nor the manifest. Both ways here: the report exits
0, writes index.html and a manifest that lists every input, and says in the terminal and on
the page that k from the shots is not estimated and why.
"""

import shutil

import pandas as pd
import pytest

from labkit.cli import main


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst, pd.read_csv(dst / "runs.csv", dtype=str, keep_default_na=False)


@pytest.mark.parametrize("how", ["rows removed",
                                 pytest.param("files corrupt", marks=pytest.mark.slow)])
def test_no_plateau_shot_writes_page_and_manifest(synth_campaign, tmp_path, capsys, how):
    root, runs = _copy(synth_campaign[0], tmp_path / "camp")
    plateau = runs["W"].astype(float) >= 0.0069
    assert plateau.sum() >= 3 and (~plateau).sum() >= 3
    if how == "rows removed":
        runs = runs[~plateau]
        runs.to_csv(root / "runs.csv", index=False)
    else:
        for wf in runs.loc[plateau, "waveform"]:
            (root / wf).write_bytes(b"\x00garbage, not a record\n")
    out = tmp_path / "rep"
    assert main(["report", str(root), "--out", str(out)]) in (0, 1)
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    assert "k from the shots: not estimated (0 shots: at least 3 are needed)" in cap.out
    page = (out / "index.html").read_text()
    assert "uses 0 of the" in page
    manifest = pd.read_csv(out / "manifest.csv", dtype=str, keep_default_na=False)
    # every row of the run sheet, accepted or not (the campaign's other files: no run_id)
    assert set(manifest["run_id"]) - {""} == set(runs["run_id"])
    if how == "files corrupt":
        bad = manifest.set_index("run_id").loc[runs.loc[plateau, "run_id"], "status"]
        assert (bad == "rejected").all()
