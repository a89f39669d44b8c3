"""A run's snapshots in the formats the field's viewers open (OVITO, ParaView).

``dem export RUN_DIR [--stage N] --format extxyz|lammps-dump|vtu --out DIR`` writes one file
per stage checkpoint (``stage_KK_kind.npz``, what ``dem run`` leaves) and per snapshot of
the snapshots probe, each particle with its position, radius, velocity, spin, kind and id,
and its displacement from the stage's start (the previous stage's checkpoint, matched by
particle id; zero for the first stage). OVITO reads all three; ParaView reads VTU (and
extended XYZ through its readers). Lengths in m, velocities in m/s, spins in rad/s, times in s.

The writers are written here, plain text, not through ase or meshio: the tests read the files
back with those libraries, so a writer's mistake cannot hide behind the same library reading
what it wrote.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .files import atomic_write_text

__all__ = ["FORMATS", "export_run", "frames"]

#: Formats and their file suffixes.
FORMATS = {"extxyz": ".xyz", "lammps-dump": ".dump", "vtu": ".vtu"}

_STAGE = re.compile(r"stage_(\d+)_([a-z_]+)\.npz$")


def _stages(run_dir: Path) -> list[tuple[int, str, Path]]:
    out = []
    for p in sorted(run_dir.glob("stage_*.npz")):
        m = _STAGE.search(p.name)
        if m:
            out.append((int(m.group(1)), m.group(2), p))
    if not out:
        raise FileNotFoundError(f"{run_dir}: no stage checkpoint (stage_KK_kind.npz) to export; "
                                "expected a folder written by 'dem run'")
    return sorted(out)


def frames(run_dir, stage: int | None = None):
    """The frames of a run folder: dicts with ``name``, ``t_s``, ``step``, and per particle
    ``x``, ``r``, ``v``, ``w``, ``kind``, ``id``, ``disp`` (arrays, SI). ``stage``: only that
    stage's frames (its snapshots, then its checkpoint)."""
    run_dir = Path(run_dir)
    stages = _stages(run_dir)
    known = [k for k, _, _ in stages]
    if stage is not None and stage not in known:
        raise ValueError(f"--stage {stage}: this run has stages {known}")
    start = None  # positions at the start of the stage, by id
    out = []
    for k, kind, path in stages:
        with np.load(path, allow_pickle=False) as z:
            a = {n: z[n] for n in ("x", "v", "w", "r", "ids", "kind", "active") if n in z.files}
            meta = json.loads(str(z["meta"]))
            snaps = (z["probe_snapshots_t_s"], z["probe_snapshots_x_m"]) \
                if "probe_snapshots_x_m" in z.files else None
        act = a["active"].astype(bool) if "active" in a else np.ones(len(a["r"]), bool)
        ids = a["ids"][act]
        order = np.argsort(ids)
        ids = ids[order]
        sel = np.flatnonzero(act)[order]
        x, v, w, r, kd = (a["x"][sel], a["v"][sel], a["w"][sel], a["r"][sel], a["kind"][sel])
        if start is None:
            x0 = x.copy()
        else:
            x0 = x.copy()
            pos = np.searchsorted(start[0], ids)
            ok = (pos < len(start[0])) & (start[0][np.minimum(pos, len(start[0]) - 1)] == ids)
            x0[ok] = start[1][pos[ok]]  # a particle added in this stage starts where it is
        if stage is None or stage == k:
            if snaps is not None and snaps[1].shape[1] == len(a["r"]) and \
                    not meta.get("engine", {}).get("reorder", False):
                for i, (ts, xs) in enumerate(zip(*snaps, strict=True)):
                    xs = xs[sel]
                    out.append({"name": f"stage_{k:02d}_{kind}_snap_{i:04d}", "t_s": float(ts),
                                "step": None, "x": xs, "r": r, "v": None, "w": None,
                                "kind": kd, "id": ids, "disp": xs - x0})
            out.append({"name": f"stage_{k:02d}_{kind}", "t_s": float(meta["t_s"]),
                        "step": int(meta["step"]), "x": x, "r": r, "v": v, "w": w, "kind": kd,
                        "id": ids, "disp": x - x0})
        start = (ids, x)
    return out


def _nan3(a, n):
    return np.full((n, 3), np.nan) if a is None else a


def write_extxyz(frame: dict) -> str:
    """Extended XYZ (the ase/OVITO convention): species X, then the columns named in
    Properties; Time in the comment line."""
    n = len(frame["r"])
    v, w = _nan3(frame["v"], n), _nan3(frame["w"], n)
    props = ("species:S:1:pos:R:3:radius:R:1:velo:R:3:spin:R:3:kind:I:1:id:I:1:disp:R:3")
    lines = [str(n), f'Properties={props} Time={frame["t_s"]:.17g} pbc="F F F"']
    for i in range(n):
        cols = ["X", *(f"{c:.17g}" for c in frame["x"][i]), f"{frame['r'][i]:.17g}",
                *(f"{c:.17g}" for c in v[i]), *(f"{c:.17g}" for c in w[i]),
                str(int(frame["kind"][i])), str(int(frame["id"][i])),
                *(f"{c:.17g}" for c in frame["disp"][i])]
        lines.append(" ".join(cols))
    return "\n".join(lines) + "\n"


def write_lammps_dump(frame: dict) -> str:
    """A LAMMPS text dump (``dump custom``): id, type (kind + 1: LAMMPS types start at 1),
    position, radius, velocity, angular velocity, displacement from the stage's start."""
    n = len(frame["r"])
    v, w = _nan3(frame["v"], n), _nan3(frame["w"], n)
    x, r = frame["x"], frame["r"]
    lo = (x - r[:, None]).min(0) if n else np.zeros(3)
    hi = (x + r[:, None]).max(0) if n else np.ones(3)
    head = [f"ITEM: TIMESTEP\n{frame['step'] if frame['step'] is not None else 0}",
            f"ITEM: TIME\n{frame['t_s']:.17g}", f"ITEM: NUMBER OF ATOMS\n{n}",
            "ITEM: BOX BOUNDS ff ff ff",
            *(f"{lo[d]:.17g} {hi[d]:.17g}" for d in range(3)),
            "ITEM: ATOMS id type x y z radius vx vy vz omegax omegay omegaz dx dy dz"]
    rows = [" ".join([str(int(frame["id"][i])), str(int(frame["kind"][i]) + 1),
                      *(f"{c:.17g}" for c in x[i]), f"{r[i]:.17g}",
                      *(f"{c:.17g}" for c in v[i]), *(f"{c:.17g}" for c in w[i]),
                      *(f"{c:.17g}" for c in frame["disp"][i])]) for i in range(n)]
    return "\n".join(head + rows) + "\n"


def _vtk_array(name: str, a: np.ndarray, ncomp: int, vtype: str) -> str:
    integer = "Int" in vtype
    vals = " ".join(str(int(c)) if integer else f"{float(c):.17g}"
                    for c in np.asarray(a).ravel())
    return (f'<DataArray type="{vtype}" Name="{name}" NumberOfComponents="{ncomp}" '
            f'format="ascii">{vals}</DataArray>')


def write_vtu(frame: dict) -> str:
    """VTK XML UnstructuredGrid, ASCII: one vertex cell per particle, the particle's data as
    point data (ParaView: Glyph by 'radius')."""
    n = len(frame["r"])
    v, w = _nan3(frame["v"], n), _nan3(frame["w"], n)
    pd_ = "".join([_vtk_array("radius", frame["r"], 1, "Float64"),
                   _vtk_array("velocity", v, 3, "Float64"),
                   _vtk_array("spin", w, 3, "Float64"),
                   _vtk_array("kind", frame["kind"], 1, "Int32"),
                   _vtk_array("id", frame["id"], 1, "Int64"),
                   _vtk_array("displacement", frame["disp"], 3, "Float64")])
    # one VTK_VERTEX (type 1) per particle
    cells = "".join([_vtk_array("connectivity", np.arange(n), 1, "Int64"),
                     _vtk_array("offsets", np.arange(1, n + 1), 1, "Int64"),
                     _vtk_array("types", np.ones(n, int), 1, "UInt8")])
    return ('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" '
            'byte_order="LittleEndian" header_type="UInt64">\n<UnstructuredGrid>\n'
            f'<FieldData>{_vtk_array("TIME", np.array([frame["t_s"]]), 1, "Float64")}'
            '</FieldData>\n'
            f'<Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
            f'<PointData>{pd_}</PointData>\n'
            f'<Points>{_vtk_array("Points", frame["x"], 3, "Float64")}</Points>\n'
            f'<Cells>{cells}</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n')


_WRITERS = {"extxyz": write_extxyz, "lammps-dump": write_lammps_dump, "vtu": write_vtu}


def export_run(run_dir, out_dir, fmt: str, stage: int | None = None) -> list[Path]:
    """Write every frame of a run folder (or of one stage) in ``fmt``; returns the paths."""
    if fmt not in FORMATS:
        raise ValueError(f"--format: expected one of {sorted(FORMATS)}, got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fr in frames(run_dir, stage):
        p = out / (fr["name"] + FORMATS[fmt])
        atomic_write_text(p, _WRITERS[fmt](fr))
        paths.append(p)
    return paths
