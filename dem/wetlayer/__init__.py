"""The wet, inclined layer, built on the engine: the lab's experiment simulated.

:mod:`~dem.wetlayer.wet` maps a water content to liquid bridges and the lab's Bond number,
:mod:`~dem.wetlayer.layer` builds a layer, tilts it and shoots at it, :mod:`~dem.wetlayer.sensor`
is the accelerometer that records a shot, :mod:`~dem.wetlayer.campaign` runs tilt tests and
impacts as Dask tasks and writes a campaign folder in the lab's format (``dem campaign``), and
:mod:`~dem.wetlayer.campaign_report` and :mod:`~dem.wetlayer.depth_report` draw the DEM side's
pages (``dem campaign-report``). It imports the engine (:mod:`dem`), never the paper's bed.
"""
