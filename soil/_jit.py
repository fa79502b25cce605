"""The numba compiler flavours used by every kernel of :mod:`soil` (one place only).

Switches, read once at import time (numba freezes globals at compile time):

``SHOVEL_SOIL_FASTMATH``
    ``1`` (default) compiles with the flag set ``{"reassoc", "contract", "arcp", "nsz"}``.
    It deliberately leaves out ``nnan`` and ``ninf`` so that the blow-up checks
    (``np.isfinite``) in the kernels are kept. ``0`` compiles with strict IEEE semantics.
``SHOVEL_SOIL_PARALLEL``
    ``1`` (default) lets the force kernels split their loops into chunks run by
    ``numba.prange`` when more than one chunk is requested; ``0`` turns ``prange`` into
    ``range`` (pure serial code, no threading layer at all).

All kernels are compiled with ``cache=True`` (files next to the sources or under
``NUMBA_CACHE_DIR``). Kernels take flat float64/int64 arrays and scalars only, so each
compiles exactly once.
"""

from __future__ import annotations

import os

import numba

FASTMATH: bool = os.environ.get("SHOVEL_SOIL_FASTMATH", "1") != "0"
PARALLEL: bool = os.environ.get("SHOVEL_SOIL_PARALLEL", "1") != "0"

FASTMATH_FLAGS = {"reassoc", "contract", "arcp", "nsz"} if FASTMATH else False

#: Serial kernel: cached, fastmath flag set (or none), no threading.
njit_serial = numba.njit(cache=True, fastmath=FASTMATH_FLAGS, error_model="numpy")

#: Small helper called from other kernels (LLVM inlines it; numba IR inlining is left
#: off because it multiplies compile time).
njit_inline = njit_serial

#: Per-particle / per-pair helper called from the loops of both the serial and the parallel
#: kernels: inlined at numba IR level, because a call with array arguments that LLVM does
#: not inline costs tens of nanoseconds (measured: the half kick 7 -> 54 us per substep).
njit_always_inline = numba.njit(
    cache=True, fastmath=FASTMATH_FLAGS, error_model="numpy", inline="always"
)

#: Kernel that may use ``prange`` over chunks (serial when ``PARALLEL`` is off).
njit_parallel = numba.njit(
    cache=True, fastmath=FASTMATH_FLAGS, error_model="numpy", parallel=PARALLEL
)

prange = numba.prange if PARALLEL else range


def set_threads(n: int | None) -> int:
    """Set the numba thread count (``None`` keeps it) and return the count in use."""
    if n is not None:
        n = int(n)
        if n < 1:
            raise ValueError(f"threads={n} must be >= 1")
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    return numba.get_num_threads()
