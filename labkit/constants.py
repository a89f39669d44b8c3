"""Physical constants and unit factors, in one place.

Everything inside labkit is SI; these factors are used only at the edges (readers, CLI).

The values are the exact ones of the SI (standard gravity by the 3rd CGPM, 1901; the
prefixes), written out rather than taken from ``scipy.constants``, whose import costs a
command's start-up a third of a second (tests/test_startup.py checks they equal scipy's).
"""

_MILLI = 1e-3
_MICRO = 1e-6

#: Standard acceleration of gravity [m/s2] (the default for ``gravity_mps2``).
STANDARD_GRAVITY_MPS2: float = 9.80665

#: Length factors to metres.
MM_TO_M: float = _MILLI
#: Mass factors to kilograms.
G_TO_KG: float = _MILLI

#: Time-unit names accepted in waveform headers -> factor to seconds.
TIME_UNITS_TO_S: dict[str, float] = {
    "s": 1.0,
    "sec": 1.0,
    "ms": _MILLI,
    "us": _MICRO,
    "µs": _MICRO,
    "μs": _MICRO,
}

#: Acceleration-unit names -> factor to m/s2 (voltages need a sensitivity, see
#: :data:`VOLTAGE_UNITS_TO_V`).
ACCEL_UNITS_TO_MPS2: dict[str, float] = {
    "m/s^2": 1.0,
    "m/s2": 1.0,
    "m/s**2": 1.0,
    "mps2": 1.0,
    "m s-2": 1.0,
    "mm/s^2": _MILLI,
    "mm/s2": _MILLI,
    "g": STANDARD_GRAVITY_MPS2,
}

#: Voltage-unit names -> factor to volts.
VOLTAGE_UNITS_TO_V: dict[str, float] = {"v": 1.0, "mv": _MILLI}
