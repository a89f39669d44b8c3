"""dem: a compact numba discrete-element engine for granular impacts.

A scene (TOML, :mod:`dem.scene`) declares its effects: contact law, friction, cohesion, walls,
gravity and probes; :mod:`dem.engine` runs exactly those, with kernels chosen in Python before
they are called (:mod:`dem.kernels`: private ``@njit`` functions on plain arrays).
"""

__version__ = "0.1.0"
