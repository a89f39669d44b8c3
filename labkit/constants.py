"""Physical constants and unit factors, in one place.

Everything inside labkit is SI; these factors are used only at the edges (readers, CLI).
"""

from scipy import constants as _c

#: Standard acceleration of gravity [m/s2] (the default for ``gravity_mps2``).
STANDARD_GRAVITY_MPS2: float = _c.g

#: Length factors to metres.
MM_TO_M: float = _c.milli
#: Mass factors to kilograms.
G_TO_KG: float = _c.gram

#: Time-unit names accepted in waveform headers -> factor to seconds.
TIME_UNITS_TO_S: dict[str, float] = {
    "s": 1.0,
    "sec": 1.0,
    "ms": _c.milli,
    "us": _c.micro,
    "µs": _c.micro,
    "μs": _c.micro,
}

#: Acceleration-unit names -> factor to m/s2 (voltages need a sensitivity, see
#: :data:`VOLTAGE_UNITS_TO_V`).
ACCEL_UNITS_TO_MPS2: dict[str, float] = {
    "m/s^2": 1.0,
    "m/s2": 1.0,
    "m/s**2": 1.0,
    "mps2": 1.0,
    "m s-2": 1.0,
    "mm/s^2": _c.milli,
    "mm/s2": _c.milli,
    "g": _c.g,
}

#: Voltage-unit names -> factor to volts.
VOLTAGE_UNITS_TO_V: dict[str, float] = {"v": 1.0, "mv": _c.milli}
