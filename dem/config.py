"""numba flags of every kernel, in one place."""

#: Keyword arguments of ``numba.njit`` for serial kernels.
NJIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
#: ... and for kernels with ``prange`` loops (both cores for one run).
NJIT_PARALLEL = {**NJIT, "parallel": True}
