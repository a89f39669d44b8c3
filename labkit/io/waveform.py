"""One entry point for every waveform: lab CSV exports and any format ObsPy reads."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from obspy import Stream, read
from obspy.core.util import AttribDict

from ..errors import InputError
from ..provenance import record

__all__ = ["read_waveform", "LAB_CSV_SUFFIXES"]

#: File suffixes read by the lab CSV reader; everything else goes to ``obspy.read``.
LAB_CSV_SUFFIXES = {".csv", ".txt", ".tsv", ".dat"}


def _members(raw: bytes) -> list[bytes]:
    """The files inside a gzip, bzip2, xz, zip or tar file (ObsPy opens these itself only when
    given a name): [] for anything else."""
    import bz2
    import gzip
    import lzma
    import tarfile
    import zipfile

    try:
        if raw[:2] == b"\x1f\x8b":
            return [gzip.decompress(raw)]
        if raw[:3] == b"BZh":
            return [bz2.decompress(raw)]
        if raw[:6] == b"\xfd7zXZ\x00":
            return [lzma.decompress(raw)]
        if raw[:4] == b"PK\x03\x04":
            with zipfile.ZipFile(io.BytesIO(raw)) as z:
                return [z.read(n) for n in z.namelist() if not n.endswith("/")]
        with tarfile.open(fileobj=io.BytesIO(raw), mode="r:*") as tar:
            return [tar.extractfile(m).read() for m in tar if m.isfile()]
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, tarfile.TarError, lzma.LZMAError):
        return []


def _read_bytes(raw: bytes) -> Stream:
    """``obspy.read`` of a file's bytes, a compressed file's or an archive's members
    included (as ObsPy reads them from a name)."""
    try:
        return read(io.BytesIO(raw))
    except TypeError:  # unknown format: perhaps compressed
        members = [m for m in _members(raw) if m]
        if not members:
            raise
        st = Stream()
        for m in members:
            st += read(io.BytesIO(m))
        return st


def read_waveform(path, *, accel_unit: str | None = None, time_unit: str | None = None,
                  sensitivity_mV_per_mps2: float | None = None,
                  channel: str | None = None) -> Stream:
    """Read a waveform file into a Stream of Traces whose samples are in m/s2.

    Parameters
    ----------
    path : str or Path
        A lab CSV export (suffix in :data:`LAB_CSV_SUFFIXES`) or any file ``obspy.read``
        knows (miniSEED, SAC, GSE2, ...).
    accel_unit, time_unit, sensitivity_mV_per_mps2
        Defaults for lab CSVs whose header does not give units (see
        :func:`labkit.io.labcsv.read_lab_csv`). ObsPy formats are taken to hold m/s2 after
        ``stats.calib`` is applied.
    channel : str, optional
        The acceleration channel to read where a file holds several: a lab CSV's column name
        (with or without its unit), an ObsPy trace's channel code (``stats.channel``).

    Returns
    -------
    obspy.Stream
        Each trace has ``stats.labkit.time_origin_s`` (time of sample 0 on the file's own
        axis [s]: the CSV's time column; 0 for ObsPy formats) and a provenance entry in
        ``stats.processing``.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "file not found")
    if not path.is_file():
        raise InputError(path, "not a regular file")
    if path.suffix.lower() in LAB_CSV_SUFFIXES:
        from .labcsv import read_lab_csv  # pandas, only for lab CSVs

        return Stream([read_lab_csv(path, accel_unit=accel_unit, time_unit=time_unit,
                                    sensitivity_mV_per_mps2=sensitivity_mV_per_mps2,
                                    channel=channel)])
    if path.stat().st_size == 0:
        raise InputError(path, "empty file; expected a waveform")
    try:
        # ObsPy is given the file's bytes, never its name: a name is a glob pattern to it, and
        # 'camp [t]/x.mseed' or 'X[1].mseed' would read other files (outside the campaign)
        with open(path, "rb") as fh:
            st = _read_bytes(fh.read())
    except TypeError:  # ObsPy: "Unknown format for file <its temporary copy>"
        raise InputError(path, "not a lab CSV and not a format ObsPy reads (ObsPy: unknown "
                         "format)") from None
    except Exception as exc:  # noqa: BLE001 - a corrupt file may raise anything inside ObsPy
        raise InputError(path, f"ObsPy could not read it: {type(exc).__name__}: {exc}") from None
    if len(st) == 0:
        raise InputError(path, "ObsPy read no trace from it")
    if channel is not None and len(st) > 1:
        codes = [tr.stats.channel for tr in st]
        chosen = Stream([tr for tr in st if tr.stats.channel.lower() == channel.lower()])
        if len(chosen) == 0:
            raise InputError(path, f"no trace of channel {channel!r} (accelerometer.channel); "
                             f"its traces' channels are {codes}")
        st = chosen
    fmt = getattr(st[0].stats, "_format", "OBSPY")
    for tr in st:
        calib = float(getattr(tr.stats, "calib", 1.0) or 1.0)
        tr.data = np.asarray(tr.data, dtype=np.float64) * calib
        tr.stats.calib = 1.0
        tr.stats.labkit = AttribDict({"source": str(path), "format": fmt,
                                      "time_origin_s": 0.0, "first_data_line": None})
        record(tr,
            f"labkit.io.waveform.read_waveform(path={path.name!r}, format={fmt!r}, "
            f"calib_applied={calib:.9g})")
    return st
