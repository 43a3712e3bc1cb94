"""A short default fluvial run writes the same bits as at the commit recorded in
``tests/reference/pipeline_fingerprint.json`` (dfc1e16, before issue 11 moved the modules): every run.h5 dataset
and every summary.json number that does not measure wall time. The same fingerprint came out with NumPy's,
OpenBLAS's and Numba's AVX2 code paths forced on an AVX-512 host (as in test_reproducibility.py), so it holds
across x86-64 machines. A change that is meant to change numbers regenerates the file (tests/reference/README.md).
"""
import json
from pathlib import Path

import pytest

from tests.reference.pipeline_fingerprint import compare, fingerprint, make_run

REFERENCE = Path(__file__).parent / "reference" / "pipeline_fingerprint.json"


@pytest.mark.slow
def test_default_fluvial_run_is_bit_identical_to_the_reference_commit(tmp_path):
    make_run(tmp_path / "run")
    diffs = compare(json.loads(REFERENCE.read_text()), fingerprint(tmp_path / "run"))
    assert not diffs, f"{len(diffs)} differences, first: " + "; ".join(diffs[:5])
