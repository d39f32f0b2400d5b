"""hydrocli: a reproducible experiment pipeline for electro-hydraulic force servo test benches."""

import os as _os

__all__ = ["__version__"]

__version__ = "0.1.0"

# The pipeline's linear algebra is on small matrices (4x4 ZOH exponentials, design solves):
# a multi-threaded BLAS only spins there, and on a loaded machine one 4x4 expm then takes
# milliseconds instead of ~10 us (measured: 5 ms vs 11 us at load 5 on 2 cores).  Set before
# numpy/scipy load their BLAS; a user's own setting wins; executor workers inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
