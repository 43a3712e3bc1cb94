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
