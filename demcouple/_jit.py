"""The one place that sets the Numba decorator policy (cache on, fastmath off, numpy error model) and the
thread count the ``prange`` kernels run with.

Every kernel module imports ``jit`` / ``jit_parallel`` from here, so ``NUMBA_DISABLE_JIT=1`` works everywhere
and compiled kernels are cached on disk (a second run starts fast).

``jit_parallel`` kernels are written race-free with ``prange`` (each iteration writes only its own slot, or an
integer ``+=`` reduction), so their serial and parallel compilations give the same bits. The decorator returns a
:class:`ParallelKernel` holding both: ``kernel.serial`` and ``kernel.parallel`` (compiled on first use, each
cached on disk under its own name), and ``kernel(...)`` calls the one this thread's :func:`use_threads` chose
(serial until a run asks for more; ``api`` sets it per run from ``numerics.threads``). Jitted code cannot call a
``ParallelKernel``: it calls ``kernel.serial`` (no kernel does today; all are called from Python owners).
Measured on the shared 2-core machine (benchmarks/dem_throughput.py --threads-scaling): 2 threads first win at
3.4e3-1.1e4 grains when the load leaves a core free, and lose at every size when it does not (each launch waits
for a time slice), so ``numerics.threads = "auto"`` is serial below ``constants.THREADS_AUTO_MIN_GRAINS`` and
under load.
"""
import functools
import os
import threading
import types

import numba

_OPTIONS = {"fastmath": False, "error_model": "numpy", "nogil": True}

jit = numba.njit(cache=True, **_OPTIONS)
# per-grain bodies that take arrays, inlined into the calling loop at Numba level: a real call passes each
# array struct and counts its references per call (measured: the sphere-slice deposit 1.34x faster inlined,
# with its cell volumes computed once per call; benchmarks/coupling_kernels.py)
jit_inline = numba.njit(cache=True, inline="always", **_OPTIONS)

prange = numba.prange


class _ThreadChoice(threading.local):
    """The thread count of the run going on in this thread (numba's own count is thread-local as well)."""

    threads = 1


_CHOICE = _ThreadChoice()


def use_threads(n: int) -> int:
    """Run this thread's ``jit_parallel`` kernels with ``n`` threads (1 = the serial compilation); ``n`` is
    clamped to numba's pool (NUMBA_NUM_THREADS). Returns the count in use. Only n > 1 starts numba's pool."""
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    if n > 1:
        # libgomp reads this when numba's pool starts (the first set_num_threads). Its default spins idle threads
        # after every launch; on the shared 2-core machine (load 3-7) that made 2 threads 0.1-0.4x of 1 at 1e4
        # grains, passive 1.0x (benchmarks/dem_throughput.py --threads-scaling, same load, back to back)
        os.environ.setdefault("OMP_WAIT_POLICY", "passive")
        numba.set_num_threads(n)
    _CHOICE.threads = n
    return n


def threads_in_use() -> int:
    """The thread count this thread's ``jit_parallel`` kernels run with (1 = serial)."""
    return _CHOICE.threads


def _renamed(py_func, suffix: str):
    """A copy of ``py_func`` under another qualified name: Numba's on-disk cache is keyed by the function's
    name and its index does not record the ``parallel`` flag, so the parallel build needs a name of its own."""
    copy = types.FunctionType(py_func.__code__, py_func.__globals__, py_func.__name__ + suffix,
                              py_func.__defaults__, py_func.__closure__)
    copy.__qualname__ = py_func.__qualname__ + suffix
    copy.__module__ = py_func.__module__
    copy.__doc__ = py_func.__doc__
    return copy


class ParallelKernel:
    """A ``prange`` kernel compiled serially (``serial``) and with threads (``parallel``, on first use).

    Calling it runs the compilation :func:`use_threads` chose for the calling thread."""

    def __init__(self, py_func):
        functools.update_wrapper(self, py_func)
        self.py_func = py_func
        self.serial = numba.njit(cache=True, parallel=False, **_OPTIONS)(py_func)
        self._parallel = None
        self._lock = threading.Lock()

    @property
    def parallel(self):
        """The parallel compilation (a Numba dispatcher), made on first access."""
        if self._parallel is None:
            with self._lock:
                if self._parallel is None:
                    self._parallel = numba.njit(cache=True, parallel=True, **_OPTIONS)(
                        _renamed(self.py_func, "__parallel"))
        return self._parallel

    def __call__(self, *args):
        if _CHOICE.threads > 1:
            return self.parallel(*args)
        return self.serial(*args)

    def __repr__(self) -> str:
        return f"<ParallelKernel {self.__module__}.{self.__qualname__}>"


def jit_parallel(py_func):
    """Decorator of ``prange`` kernels: a :class:`ParallelKernel` (serial and parallel compilations)."""
    return ParallelKernel(py_func)
