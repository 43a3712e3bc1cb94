"""Shared by the OpenFOAM tests: the skip rule and the clear-water scene they compare against."""
import shutil

import numpy as np
import pytest

OPENFOAM_MARKS = [pytest.mark.openfoam,
                  pytest.mark.skipif(shutil.which("blockMesh") is None,
                                     reason="OpenFOAM not installed (apt-get install openfoam)")]

S, GA, THETA = 2.65, 20.0, 0.1
RHO_F, NU, TAU = 1.0 / S, np.sqrt(S) / GA, THETA
U_STAR = np.sqrt(TAU / RHO_F)


def porous_bump_inputs(faces, nx, length):
    """A porous bed with a 1.5 d cos² bump at x = length/2, per column: φ(x, z) and the drag coefficient
    B = 10 · 18 ν ρf φ / (1 − φ)^3.1 (f = B ū_prev follows each column's u_prev)."""
    z = 0.5 * (faces[1:] + faces[:-1])
    x = (np.arange(nx) + 0.5) * length / nx
    zb = 5.0 + 1.5 * np.cos(np.pi * (x - length / 2) / length) ** 2
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z[None, :] - zb[:, None]) / 0.5))
    B = 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    return phi, B
