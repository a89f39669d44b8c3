"""Nothing a campaign names writes outside --out (issue 23, item 2): a run_id is not a file name.

Before: a run_id `../../ESCAPED` or an absolute path wrote the shot's PNG outside the report's
folder, a 300-character run_id aborted the report ([Errno 36] File name too long: no page, no
manifest), and `#`, `?`, `%` broke the page's links.
"""

import shutil
from pathlib import Path
from urllib.parse import unquote

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.cli import main
from labkit.figures import SAFE_NAME_MAX, shot_file_name

HOSTILE = ["../../ESCAPED", "/tmp/ABSOLUTE", "x" * 300, "a#b?c%d", "..", ".hidden", "spaced id",
           "ünï-cødé", "C:\\win\\path", "a/b"]


@settings(max_examples=300, deadline=None)
@given(st.text(min_size=1, max_size=400))
def test_every_run_id_gets_a_file_name_that_stays_in_its_folder(rid):
    name = shot_file_name(rid)
    assert "/" not in name and "\\" not in name and not name.startswith(".")
    assert len(name.encode("utf-8")) <= 255  # every common file system's limit
    assert name.endswith(".png")
    # two run_ids that differ get two names (a safe run_id keeps its own)
    assert shot_file_name(rid + "x") != name


def test_a_safe_run_id_keeps_its_name():
    for rid in ("S01", "DEM-W0069-s1-00", "run_3.b", "x" * SAFE_NAME_MAX):
        assert shot_file_name(rid) == rid + ".png"
    assert shot_file_name("x" * (SAFE_NAME_MAX + 1)) != "x" * (SAFE_NAME_MAX + 1) + ".png"


@pytest.mark.slow
def test_a_report_of_hostile_run_ids_writes_only_inside_out(synth_campaign, tmp_path):
    src, _ = synth_campaign
    root = tmp_path / "deep" / "deeper" / "camp"
    shutil.copytree(src, root)
    runs = pd.read_csv(root / "runs.csv", dtype=str, keep_default_na=False)
    runs.loc[: len(HOSTILE) - 1, "run_id"] = HOSTILE
    runs.to_csv(root / "runs.csv", index=False)
    out = tmp_path / "deep" / "deeper" / "rep"
    before = {p for p in tmp_path.rglob("*")}
    assert main(["report", str(root), "--out", str(out), "--quiet"]) in (0, 1)
    new = {p for p in tmp_path.rglob("*")} - before
    outside = [p for p in new if out not in p.parents and p != out]
    assert outside == [], outside
    assert not Path("/tmp/ABSOLUTE.png").exists()
    page = (out / "index.html").read_text()
    manifest = pd.read_csv(out / "manifest.csv", dtype=str, keep_default_na=False)
    for rid in HOSTILE:
        assert rid in set(manifest["run_id"])
        f = out / "shots" / shot_file_name(rid)
        assert f.exists(), rid
        # the page links the run_id to that file (URL-encoded where it must be)
        href = f"shots/{shot_file_name(rid)}"
        assert any(unquote(h) == href for h in _hrefs(page)), rid


def _hrefs(page: str) -> list[str]:
    import re

    return re.findall(r"href='([^']+)'", page)


@pytest.mark.parametrize("rid", ["a#b", "c?d", "e%f"])
def test_links_of_odd_characters_resolve(rid):
    from urllib.parse import quote

    name = shot_file_name(rid)
    assert quote(name) == name  # nothing left for a browser to read as a fragment or a query


def test_run_ids_that_differ_only_in_case_get_distinct_names():
    """Issue 37, item 13: `S01` and `s01` would be one figure on a case-insensitive file
    system (macOS, Windows): each gets a hashed name, and a run_id without a twin keeps its."""
    from labkit.figures import case_clashes

    clashes = case_clashes(["S01", "s01", "S02"])
    names = [shot_file_name(r, clashes=clashes) for r in ("S01", "s01", "S02")]
    assert len({n.casefold() for n in names}) == 3
    assert names[2] == "S02.png"
