"""dem export (issue 25, item 6): a run's checkpoints in extended XYZ, LAMMPS dump and VTU,
read back by independent readers (ase for extended XYZ and the LAMMPS dump, meshio for VTU)
and compared particle by particle with the checkpoint."""

import json

import numpy as np
import pytest

from dem.cli import main
from tests.test_dem_scene_cli import TINY

ase_io = pytest.importorskip("ase.io", reason="ase (the test extra) reads extended XYZ back")
meshio = pytest.importorskip("meshio", reason="meshio (the test extra) reads VTU back")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    scene = d / "tiny.toml"
    scene.write_text(TINY)
    assert main(["run", str(scene), "--out", str(d / "run"), "--quiet"]) == 0
    return d / "run"


def _checkpoint(path):
    with np.load(path) as z:
        order = np.argsort(z["ids"])
        return {k: z[k][order] for k in ("x", "v", "w", "r", "ids", "kind")}


def test_every_format_reads_back_particle_by_particle(run_dir, tmp_path, capsys):
    pour, impact = _checkpoint(run_dir / "stage_00_pour.npz"), \
        _checkpoint(run_dir / "stage_01_impact.npz")
    n = len(impact["r"])
    # the displacement from the stage's start: the pour's end, matched by id; the projectile,
    # added in the impact stage, starts where it is at the end (its id is not in the pour)
    start = impact["x"].copy()
    common = np.isin(impact["ids"], pour["ids"])
    start[common] = pour["x"][np.searchsorted(pour["ids"], impact["ids"][common])]
    assert (~common).sum() == 1
    disp = impact["x"] - start
    for fmt in ("extxyz", "lammps-dump", "vtu"):
        assert main(["export", str(run_dir), "--format", fmt, "--out", str(tmp_path / fmt)]) == 0
    assert "2 file(s)" in capsys.readouterr().out

    # extended XYZ, by ase
    at = ase_io.read(tmp_path / "extxyz" / "stage_01_impact.xyz", format="extxyz")
    assert len(at) == n
    np.testing.assert_array_equal(at.positions, impact["x"])  # 17 digits: exact
    np.testing.assert_array_equal(at.arrays["radius"], impact["r"])
    np.testing.assert_array_equal(at.arrays["velo"], impact["v"])
    np.testing.assert_array_equal(at.arrays["spin"], impact["w"])
    np.testing.assert_array_equal(at.arrays["id"], impact["ids"])
    np.testing.assert_array_equal(at.arrays["kind"], impact["kind"])
    np.testing.assert_array_equal(at.arrays["disp"], disp)
    assert at.info["Time"] == pytest.approx(
        json.loads(str(np.load(run_dir / "stage_01_impact.npz")["meta"]))["t_s"])

    # the LAMMPS dump, by ase's reader of LAMMPS text dumps (ids and positions), and its
    # other columns as a text table
    dump = tmp_path / "lammps-dump" / "stage_01_impact.dump"
    at2 = ase_io.read(dump, format="lammps-dump-text")
    assert len(at2) == n
    np.testing.assert_allclose(at2.positions, impact["x"], rtol=0, atol=1e-15)
    lines = dump.read_text().splitlines()
    head = lines.index(next(ln for ln in lines if ln.startswith("ITEM: ATOMS")))
    cols = lines[head].split()[2:]
    tab = np.array([[float(c) for c in ln.split()] for ln in lines[head + 1:]])
    col = {c: tab[:, i] for i, c in enumerate(cols)}
    np.testing.assert_array_equal(col["id"], impact["ids"])
    np.testing.assert_array_equal(col["type"], impact["kind"] + 1)
    np.testing.assert_array_equal(col["radius"], impact["r"])
    np.testing.assert_array_equal(np.c_[col["omegax"], col["omegay"], col["omegaz"]],
                                  impact["w"])

    # VTU, by meshio
    mesh = meshio.read(tmp_path / "vtu" / "stage_01_impact.vtu")
    np.testing.assert_array_equal(mesh.points, impact["x"])
    for name, ref in (("radius", impact["r"]), ("velocity", impact["v"]),
                      ("spin", impact["w"]), ("id", impact["ids"]), ("kind", impact["kind"]),
                      ("displacement", disp)):
        np.testing.assert_array_equal(np.asarray(mesh.point_data[name]).reshape(ref.shape), ref)
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == n


def test_one_stage_and_bad_input(run_dir, tmp_path, capsys):
    assert main(["export", str(run_dir), "--format", "vtu", "--stage", "1",
                 "--out", str(tmp_path / "one")]) == 0
    assert [p.name for p in (tmp_path / "one").iterdir()] == ["stage_01_impact.vtu"]
    assert main(["export", str(run_dir), "--format", "vtu", "--stage", "7",
                 "--out", str(tmp_path / "x")]) == 2
    assert "this run has stages [0, 1]" in capsys.readouterr().err
    assert main(["export", str(tmp_path), "--format", "vtu", "--out", str(tmp_path / "y")]) == 2
    assert "no stage checkpoint" in capsys.readouterr().err
