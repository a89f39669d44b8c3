"""The paper's DEM, built on the engine: the dry, flat bed hit by a sphere.

:mod:`~dem.bed.prepare` settles a bed, :mod:`~dem.bed.ensemble` runs its impacts as Dask tasks,
:mod:`~dem.bed.fit` fits the attenuation law (alpha0, gamma1, beta0, gamma2) to the probes, and
:mod:`~dem.bed.report` draws the paper's figures; :mod:`~dem.bed.reproduce` runs them end to end
(``dem reproduce``, ``dem fit``). It imports the engine (:mod:`dem`), never the wet layer.
"""
