"""coupling/openfoam/case.py: EDITED_ENTRIES is the one table of what demcouple edits in a case."""
import numpy as np
import pytest

from openfoam_support import OPENFOAM_MARKS, NU, RHO_F, TAU

from demcouple.coupling.openfoam import EDITED_ENTRIES, SOURCE_FREQUENCY, OpenFOAMCase


def test_an_entry_outside_the_table_is_refused(tmp_path):
    case = OpenFOAMCase(tmp_path, env={}, timeout_s=1.0)
    with pytest.raises(ValueError, match="not in EDITED_ENTRIES"):
        case.edit("system/fvSolution", {"relaxationFactors/fields/k": 0.5})


def test_an_application_runs_in_a_session_of_its_own(tmp_path):
    """A signal to the run's process group (Ctrl-C, ``kill -- -PGID`` of a sweep) must not reach the solver: the
    run stops at a checkpoint after the solve instead of failing with the solver killed (exit status -15)."""
    import os
    import sys

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    app = bin_dir / "fakeFoam"
    app.write_text(f"#!{sys.executable}\nimport os\nprint(os.getpgid(0), os.getsid(0))\n")
    app.chmod(0o755)
    case = OpenFOAMCase(tmp_path, env={"PATH": str(bin_dir)}, timeout_s=10.0)
    pgid, sid = map(int, case.run("fakeFoam").read_text().split())
    assert pgid != os.getpgid(0) and sid != os.getsid(0)


def test_the_table_names_the_source_frequency():
    assert ("system/fvOptions", "explicitSource/acousticDampingSourceCoeffs/frequency") in \
        {(f, k) for f, k, _ in EDITED_ENTRIES}


def test_new_case_carries_the_source_frequency(tmp_path):
    from demcouple.coupling.openfoam import OpenFOAMFluid

    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, np.linspace(0.0, 10.0, 11), tmp_path)
    opts = of._parsed("system/fvOptions")
    assert float(opts["explicitSource"]["acousticDampingSourceCoeffs"]["frequency"]) == SOURCE_FREQUENCY


for _mark in OPENFOAM_MARKS:
    test_new_case_carries_the_source_frequency = _mark(test_new_case_carries_the_source_frequency)
