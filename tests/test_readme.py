"""The README's tour runs as printed (issue 25, item 8): its labkit commands, in a fresh
folder, with the installed command; what they write lies under runs/, which git ignores.
(The dem commands of the tour run minutes; the DEM tests run their own.)"""

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tour_commands():
    text = (ROOT / "README.md").read_text()
    tour = text.split("## A short tour", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return [ln.strip() for ln in tour.splitlines() if ln.strip() and not ln.startswith("#")]


def test_the_tour_writes_only_under_runs():
    cmds = _tour_commands()
    assert len(cmds) >= 8
    for c in cmds:
        for out in re.findall(r"--out (\S+)", c):
            assert out.startswith("runs/"), c
    ignored = (ROOT / ".gitignore").read_text().splitlines()
    assert "runs/" in ignored


@pytest.mark.slow
def test_the_tours_labkit_commands_run_as_printed(tmp_path):
    exe = shutil.which("labkit") or str(ROOT / ".venv" / "bin" / "labkit")
    labkit = [c for c in _tour_commands() if c.startswith("labkit ")
              and "--attenuation runs/quick" not in c and "runs/wet_quick" not in c]
    assert [c.split()[1] for c in labkit] == ["synth", "pick", "ingest", "report", "k",
                                               "criteria", "criteria"]
    for c in labkit:
        args = shlex.split(c)
        r = subprocess.run([exe, *args[1:]], cwd=tmp_path, capture_output=True, text=True,
                           timeout=600, check=False)
        assert r.returncode == 0, f"{c}: {r.stderr[-2000:]}"
    assert (tmp_path / "runs" / "synth_report" / "index.html").exists()
    assert (tmp_path / "runs" / "synth_report" / "criteria.json").exists()
