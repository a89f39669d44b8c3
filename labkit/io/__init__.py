"""Readers: campaign folders, lab CSV exports, ObsPy formats. No plotting, no physics.

The names below are imported on first use (PEP 562), so that reading one waveform does not
import pandas and the table schemas (a command that only picks a peak starts in the time of
``obspy.read`` itself; benchmarks/startup.py measures it).
"""

from importlib import import_module

__all__ = ["Campaign", "Setup", "load_campaign", "load_runs", "load_theta_m", "read_setup",
           "read_lab_csv", "write_lab_csv", "read_waveform"]

_WHERE = {"Campaign": "campaign", "Setup": "campaign", "load_campaign": "campaign",
          "load_runs": "campaign", "load_theta_m": "campaign", "read_setup": "campaign",
          "read_lab_csv": "labcsv", "write_lab_csv": "labcsv", "read_waveform": "waveform"}


def __getattr__(name):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
