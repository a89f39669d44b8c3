"""The --out folder of a report is consistent (issue 37, item 7).

Before: two reports into one --out at once mixed two campaigns' files (both exit 0); a kill -9
left the old index.html and k.json beside new figures, with no marker; per-shot figures of
shots no longer accepted survived reruns.
"""

import fcntl
import json
import os

import pytest

from labkit import report
from labkit.analysis import analyse_campaign
from labkit.report import REPORT_MARKER, STAGING_PREFIX, write_report
from labkit.synth import SynthConfig, write_campaign

TINY = SynthConfig(W_grid=(0.0069, 0.020), theta_grid_deg=(40.0, 60.0), theta_offsets_deg=(0.5,),
                   shots_min=2, shots_max=2, n_theta_m=3, duration_s=0.03,
                   formats=("canonical",))


@pytest.fixture
def tiny(tmp_path):
    root = tmp_path / "camp"
    write_campaign(root, seed=3, cfg=TINY)
    return root


def _analysis(root):
    return analyse_campaign(root, progress=False, n_draws=2000)


def _marker(out):
    return json.loads((out / REPORT_MARKER).read_text())


def test_a_rerun_removes_the_figures_of_shots_it_no_longer_has(tiny, tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "my_notes.txt").write_text("mine")  # a file labkit did not write: kept
    write_report(_analysis(tiny), out)
    first = _marker(out)
    assert first["complete"] and "index.html" in first["files"]
    assert set(first["files"]) == {p.relative_to(out).as_posix() for p in out.rglob("*")
                                   if p.is_file()} - {REPORT_MARKER, "my_notes.txt"}
    shots = sorted(f for f in first["files"] if f.startswith("shots/"))
    lines = (tiny / "runs.csv").read_text().splitlines()
    gone = lines.pop(1).split(",")[0]
    (tiny / "runs.csv").write_text("\n".join(lines) + "\n")
    assert f"shots/{gone}.png" in shots
    write_report(_analysis(tiny), out)
    second = _marker(out)
    assert not (out / "shots" / f"{gone}.png").exists()
    assert sorted(f for f in second["files"] if f.startswith("shots/")) == \
        [s for s in shots if s != f"shots/{gone}.png"]
    assert (out / "my_notes.txt").read_text() == "mine"
    assert not list(out.glob(STAGING_PREFIX + "*"))


def _fake_writer(tag, fail_after=None):
    """A report writer that writes three files (and fails after ``fail_after`` of them)."""
    def write(a, out, *, title=None, command=""):
        paths = {}
        for k, name in enumerate(["index.html", "k.json", "shots/S1.png"]):
            if fail_after is not None and k == fail_after:
                raise RuntimeError("killed")
            p = out / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(tag)
            paths[name] = p
        return paths
    return write


class _Fake:
    """An Analysis as far as write_report's folder mechanics read it."""

    def __init__(self, root):
        from labkit.io.campaign import load_campaign

        self.ingest = type("I", (), {"campaign": load_campaign(root)})()


def test_a_report_that_dies_while_writing_leaves_the_old_one_whole(tiny, tmp_path, monkeypatch):
    out = tmp_path / "rep"
    a = _Fake(tiny)
    monkeypatch.setattr(report, "_write_report_files", _fake_writer("old"))
    paths = write_report(a, out)
    assert paths["index.html"] == out / "index.html"
    monkeypatch.setattr(report, "_write_report_files", _fake_writer("new", fail_after=2))
    with pytest.raises(RuntimeError):
        write_report(a, out)
    assert {n: (out / n).read_text() for n in ("index.html", "k.json", "shots/S1.png")} == \
        dict.fromkeys(("index.html", "k.json", "shots/S1.png"), "old")
    assert _marker(out)["complete"]
    assert not list(out.glob(STAGING_PREFIX + "*"))


def test_a_killed_reports_staging_folder_is_removed_by_the_next(tiny, tmp_path, monkeypatch):
    out = tmp_path / "rep"
    left = out / f"{STAGING_PREFIX}dead" / "shots"
    left.mkdir(parents=True)
    (left / "S9.png").write_text("half")
    monkeypatch.setattr(report, "_write_report_files", _fake_writer("new"))
    write_report(_Fake(tiny), out)
    assert not list(out.glob(STAGING_PREFIX + "*"))
    assert _marker(out)["files"] == ["index.html", "k.json", "shots/S1.png"]


def test_a_second_report_into_the_same_folder_at_once_is_refused(tiny, tmp_path, monkeypatch,
                                                                 capsys):
    from labkit.errors import InputError

    out = tmp_path / "rep"
    out.mkdir()
    monkeypatch.setattr(report, "_write_report_files", _fake_writer("new"))
    fd = os.open(out, os.O_RDONLY)  # another process writing its report holds this lock
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        other = os.fork()
        if other == 0:  # (a lock held by another process: flock is per open file)
            try:
                write_report(_Fake(tiny), out)
                os._exit(0)
            except InputError as exc:
                os._exit(3 if "another labkit report is being written" in str(exc) else 4)
            except BaseException:
                os._exit(5)
        _, status = os.waitpid(other, 0)
        assert os.waitstatus_to_exitcode(status) == 3
        assert not (out / "index.html").exists()
    finally:
        os.close(fd)
    write_report(_Fake(tiny), out)  # released: written
    assert (out / "index.html").read_text() == "new"
