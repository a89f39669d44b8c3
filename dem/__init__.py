"""dem: a compact numba discrete-element engine for granular impacts.

A scene (TOML, :mod:`dem.scene`) declares its effects: contact law, friction, cohesion, walls,
gravity and probes; :mod:`dem.engine` runs exactly those, with kernels chosen in Python before
they are called (:mod:`dem.kernels`: private ``@njit`` functions on plain arrays).

The package is that engine (scene, state, simulation, stages, checkpoint, kernels, contact,
geometry, threads; :mod:`dem.cluster` for Dask, :mod:`dem.export` for OVITO and ParaView,
:mod:`dem.lammps` to run a scene in LAMMPS for comparison) with two experiments built on it, each
a package that imports the engine and never the other: :mod:`dem.bed`, the paper's dry, flat bed
(bed, impact ensembles, attenuation fits, its report), and :mod:`dem.wetlayer`, the lab's wet,
inclined layer (liquid bridges, tilt tests, shots and their sensor, simulated campaigns, their
reports).
"""

__version__ = "0.1.0"

# numba's cache out of an installed copy (labkit.numba_cache: the two packages install together)
from labkit.numba_cache import keep_out_of_installed_package as _keep_numba_cache_out

_keep_numba_cache_out(__file__)
