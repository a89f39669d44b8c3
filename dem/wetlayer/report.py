"""The DEM side's page of a campaign folder (``dem campaign``, ``dem campaign-report``): a depth
study's (:func:`dem.wetlayer.depth_report.write_depth_report`, which writes each depth's page
too) or one campaign's (:func:`dem.wetlayer.campaign_report.write_campaign_report`)."""

from __future__ import annotations

from pathlib import Path

from .campaign_report import write_campaign_report
from .depth_report import write_depth_report

__all__ = ["write_report"]


def write_report(campaign_dir, report_dir, labkit_report=None) -> Path:
    """The page (``index.html`` and figures in ``report_dir``) of the campaign folder written by
    :func:`dem.wetlayer.campaign.run_campaign`; ``labkit_report``: the folder of ``labkit
    report`` on it, for its k (a depth study's pages read labkit's reading of each depth where the
    study holds it, as :func:`~dem.wetlayer.depth_report.write_depth_report` says)."""
    campaign = Path(campaign_dir)
    if (campaign / "depth_study.json").exists():
        return write_depth_report(campaign, report_dir)
    return write_campaign_report(campaign, report_dir, labkit_report)
