"""Installing works in the README's order and in either order (issue 36, item 1).

numba's cache of compiled kernels never lands in an installed copy of the packages, where
``pip uninstall`` would leave it behind as an empty namespace package that hides a later
editable install. The slow test runs the README's two Quick start commands, parsed from the
README, in a fresh clone, in its order and then the other way round."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import labkit
from labkit.numba_cache import is_source_tree, user_cache_dir

ROOT = Path(__file__).resolve().parents[1]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(extra)
    return env


@pytest.mark.parametrize("package", ["labkit", "dem"])
def test_an_installed_copy_caches_numba_kernels_outside_itself(tmp_path, package):
    # an installed copy is the packages' files in a folder without the project's pyproject.toml
    site = tmp_path / "site-packages"
    for p in ("labkit", "dem", "raw_data_schema"):
        shutil.copytree(ROOT / p, site / p, ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "xdg-cache"
    code = ("import os, numpy as np\n"
            f"import {package}\n"
            f"assert {package}.__file__.startswith({str(site)!r}), {package}.__file__\n"
            "print(os.environ['NUMBA_CACHE_DIR'])\n"
            "from labkit.model.criteria import _newmark\n"
            "print(_newmark(np.array([1.0, 2.0, 0.0]), 1e-3, 0.5, 1.0))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       check=False, cwd=tmp_path,
                       env=_env(PYTHONPATH=str(site), XDG_CACHE_HOME=str(cache)))
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.splitlines()[0] == str(cache / "labkit" / "numba")
    assert not list(site.rglob("*.nbi")) and not list(site.rglob("__pycache__/*.nb*"))
    assert list(cache.rglob("criteria._newmark-*.nbi"))  # numba did cache, there


def test_a_source_tree_keeps_numbas_default(tmp_path):
    assert is_source_tree(str(ROOT / "labkit" / "__init__.py"))
    assert not is_source_tree(str(tmp_path / "labkit" / "__init__.py"))
    r = subprocess.run([sys.executable, "-c", "import os, labkit, dem; "
                        "print(labkit.__file__, os.environ.get('NUMBA_CACHE_DIR'))"],
                       capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path,
                       env=_env())
    assert r.returncode == 0, r.stderr[-2000:]
    where, cache_dir = r.stdout.split()
    if Path(where).resolve().is_relative_to(ROOT):  # the editable install of this clone
        assert cache_dir == "None"
    # a NUMBA_CACHE_DIR the user set is kept
    r = subprocess.run([sys.executable, "-c", "import os, labkit; print(os.environ['NUMBA_CACHE_DIR'])"],
                       capture_output=True, text=True, timeout=120, check=False,
                       env={**_env(), "NUMBA_CACHE_DIR": str(tmp_path / "mine")})
    assert r.stdout.strip() == str(tmp_path / "mine")


def test_user_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert user_cache_dir() == tmp_path / "labkit" / "numba"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert user_cache_dir() == Path.home() / ".cache" / "labkit" / "numba"


def quick_start_commands() -> list[str]:
    """The README's Quick start commands, as printed: the main job, the tests, the slow tests."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_the_quick_start_has_the_two_commands_and_the_slow_tier():
    demo, tests, slow = quick_start_commands()
    assert demo.startswith("python3 -m venv .venv && ") and demo.endswith("labkit demo")
    assert tests.startswith("python3 -m venv .venv && ") and " -m pytest " in tests
    assert "\n" not in demo + tests + slow
    # both install the clone editable: an installed copy would be uninstalled by the other's
    # editable install (numba's cache aside, tested above, that is a second copy to keep)
    assert "/pip install -q -e " in demo and "/pip install -q -e " in tests
    assert slow.endswith("-m slow") and tests.split(" && ")[-1] in slow
    # CI runs them as typed here
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert tests in ci and slow in ci


def _sh(cmd: str, cwd: Path, env: dict, timeout: int = 1800) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                    reason="git is not installed, or this is not a git clone")
@pytest.mark.parametrize("order", [("demo", "tests"), ("tests", "demo")])
def test_the_quick_start_commands_work_in_a_fresh_clone_in_either_order(tmp_path, order):
    """The README's two commands, parsed from it, typed one after the other in a fresh clone
    of this repository's committed HEAD (network for pip). The test command's pytest is
    narrowed through PYTEST_ADDOPTS, which the command reads as typed, to the tests of the
    installed command: the full default tier runs in CI already."""
    demo, tests, _ = quick_start_commands()
    clone = tmp_path / "clone"
    r = subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], capture_output=True,
                       text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH", "VIRTUAL_ENV", "PYTEST_ADDOPTS")}
    base_py = getattr(sys, "_base_executable", sys.executable)
    env["PATH"] = os.pathsep.join([str(Path(base_py).parent)] + [
        p for p in env.get("PATH", "").split(os.pathsep)
        if not Path(p).resolve().is_relative_to(ROOT)])
    env["PYTEST_ADDOPTS"] = "-k 'test_installed_command or test_a_source_tree_keeps'"
    for step in order:
        r = _sh(demo if step == "demo" else tests, clone, env)
        assert r.returncode == 0, f"{step}: {r.stdout[-1500:]}\n{r.stderr[-3000:]}"
        if step == "demo":
            assert "labkit demo:" in r.stdout and "synthetic shots" in r.stdout
            assert (clone / "reports" / "demo" / "index.html").is_file()
        else:
            assert re.search(r"\b2 passed\b", r.stdout), r.stdout[-1500:]
        # after each, the clone's command and package are the clone's, editable
        v = _sh(".venv/bin/labkit --version && .venv/bin/python -c "
                "'import labkit, dem; print(labkit.__file__); print(dem.__file__)'", clone, env)
        assert v.returncode == 0, v.stderr[-2000:]
        assert v.stdout.split() == ["labkit", labkit.__version__,
                                    str(clone / "labkit" / "__init__.py"),
                                    str(clone / "dem" / "__init__.py")], v.stdout
    site = list((clone / ".venv" / "lib").glob("python3*/site-packages"))
    assert site and not (site[0] / "labkit").exists() and not (site[0] / "dem").exists()
