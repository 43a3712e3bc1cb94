"""The one place that sets the Numba decorator policy (cache on, fastmath off, numpy error model).

Every kernel module imports ``jit`` / ``jit_parallel`` from here, so ``NUMBA_DISABLE_JIT=1``
works everywhere and compiled kernels are cached on disk (a second run starts fast).
"""
import numba

jit = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
jit_parallel = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, parallel=True)

prange = numba.prange
