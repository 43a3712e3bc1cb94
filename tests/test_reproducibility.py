"""Runs do not depend on the SIMD code NumPy and Numba pick for the CPU (ARCHITECTURE.md, "Reproducibility
across machines"; issue 10 item 25).

Another CPU is emulated on this one: ``NPY_DISABLE_CPU_FEATURES`` switches off NumPy's AVX-512 dispatch (an AMD
EPYC without AVX-512 runs the AVX2 / baseline loops), ``OPENBLAS_CORETYPE=Haswell`` picks OpenBLAS's AVX2
kernels and ``NUMBA_CPU_NAME=haswell`` compiles the kernels for an AVX2 target. On a CPU without AVX-512 the
variables change nothing and the tests pass trivially; on an AVX-512 CPU they failed before the fix: NumPy's
``radius**3`` (SIMD ``power``) gave other last bits for 4.4 % of the values of mass, 1/mass and 1/inertia (4000
grains), and the settled bed of one seed moved by up to 6e-8 d.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# an AVX2 machine, as far as the libraries' CPU dispatch goes
OTHER_CPU = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL "
                                         "AVX512_SPR",
             "OPENBLAS_CORETYPE": "Haswell", "NUMBA_CPU_NAME": "haswell"}

MASSES = """
import sys
import numpy as np
from demcouple.state import Box, ParticleState
r = np.random.default_rng(3).uniform(0.4, 0.6, 4000)
st = ParticleState.from_arrays(np.zeros((r.size, 3)), r, np.zeros(r.size), Box(10.0, 1.0, 10.0),
                               added_mass_ratio=0.5 / 2.65)
np.save(sys.argv[1], np.stack([st.mass, st.inv_mass, st.inv_inertia]))
"""

BED = """
import sys
import numpy as np
from demcouple.bed import prepare_bed
from demcouple.scene import scene_from_dict
scene = scene_from_dict({"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2},
                         "domain": {"dims": "quasi2d", "length": 10.0, "bed_layers": 3.0, "height": 20.0},
                         "run": {"bed_cache": sys.argv[2], "seed": 7}})
bed = prepare_bed(scene)[0]
np.save(sys.argv[1], bed.position)
"""


def _run(code: str, out: Path, *args: str, env: dict | None = None) -> np.ndarray:
    full = {**os.environ, "NUMBA_NUM_THREADS": "1", **(env or {})}
    if env is not None and "NUMBA_CPU_NAME" in env:
        full["NUMBA_CACHE_DIR"] = str(out.parent / "numba_cache_other_cpu")  # keep the host's cache apart
    done = subprocess.run([sys.executable, "-c", code, str(out), *args], cwd=ROOT, env=full, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    return np.load(out)


def test_grain_masses_do_not_depend_on_numpy_simd(tmp_path):
    """mass, 1/mass and 1/inertia of 4000 polydisperse grains: the same bits with and without AVX-512."""
    here = _run(MASSES, tmp_path / "here.npy")
    other = _run(MASSES, tmp_path / "other.npy", env={k: OTHER_CPU[k] for k in ("NPY_DISABLE_CPU_FEATURES",
                                                                                 "OPENBLAS_CORETYPE")})
    assert here.tobytes() == other.tobytes(), f"{np.mean(here != other):.1%} of the values differ"


@pytest.mark.slow
def test_settled_bed_is_the_same_on_an_avx2_cpu(tmp_path):
    """A bed settled from one seed (about 60 grains, 10 d slab): bit-identical positions with the host's dispatch
    and with the emulated AVX2 CPU (NumPy, OpenBLAS and Numba all switched), each with its own bed cache."""
    here = _run(BED, tmp_path / "here.npy", str(tmp_path / "beds_here"))
    other = _run(BED, tmp_path / "other.npy", str(tmp_path / "beds_other"), env=OTHER_CPU)
    assert here.shape == other.shape
    assert here.tobytes() == other.tobytes(), f"max |dx| = {np.abs(here - other).max():.3g} d"
