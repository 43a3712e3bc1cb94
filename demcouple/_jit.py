"""The one place that sets the Numba decorator policy (cache on, fastmath off, numpy error model).

Every kernel module imports ``jit`` / ``jit_parallel`` from here, so ``NUMBA_DISABLE_JIT=1`` works everywhere
and compiled kernels are cached on disk (a second run starts fast).

``jit_parallel`` kernels are written race-free with ``prange`` (each iteration writes only its own slot), but
they are compiled serially unless the environment variable ``DEMCOUPLE_THREADS`` is set to a number > 1
before demcouple's kernels are imported (the CLI sets it from ``numerics.threads``). Measured here: a prange
launch costs ~0.6 ms on a loaded 2-core machine, which is more than a whole serial step of a 1000-grain bed,
so threads pay off only for large beds on idle cores.
"""
import os

import numba

_THREADS = int(os.environ.get("DEMCOUPLE_THREADS", "1") or "1")
PARALLEL = _THREADS > 1

jit = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
# per-grain bodies that take arrays, inlined into the calling loop at Numba level: a real call passes each
# array struct and counts its references per call (measured: the sphere-slice deposit 1.34x faster inlined,
# with its cell volumes computed once per call; benchmarks/coupling_kernels.py)
jit_inline = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
# the on-disk cache index does not record the parallel flag, so parallel builds are not cached
jit_parallel = numba.njit(cache=not PARALLEL, fastmath=False, error_model="numpy", nogil=True, parallel=PARALLEL)

prange = numba.prange
