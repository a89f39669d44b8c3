"""Readers: campaign folders, lab CSV exports, ObsPy formats. No plotting, no physics."""

from .campaign import Campaign, Setup, load_campaign, load_runs, load_theta_m, read_setup
from .labcsv import read_lab_csv, write_lab_csv
from .waveform import read_waveform

__all__ = ["Campaign", "Setup", "load_campaign", "load_runs", "load_theta_m", "read_setup",
           "read_lab_csv", "write_lab_csv", "read_waveform"]
