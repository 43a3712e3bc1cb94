"""A short default fluvial run writes the same bits as the stored fingerprints: every run.h5 dataset and every
summary.json number that does not measure wall time (tests/reference/pipeline_fingerprint.py).

- ``pipeline_fingerprint.json`` was made at dfc1e16 (before issue 11 moved the modules), when every run
  deposited slice by slice: the run with ``fluid.deposit = "slices"`` must still give it, bit for bit. The same
  fingerprint came out with NumPy's, OpenBLAS's and Numba's AVX2 code paths forced on an AVX-512 host (as in
  test_reproducibility.py), so it holds across x86-64 machines.
- ``pipeline_fingerprint_prefix.json``: the default run (the prefix deposit, issue 12), made at the commit it
  records.

A change that is meant to change numbers regenerates the file it changes (tests/reference/README.md).
"""
import json
from pathlib import Path

import pytest

from tests.reference.pipeline_fingerprint import compare, fingerprint, make_run

REFERENCE = Path(__file__).parent / "reference"


@pytest.mark.slow
@pytest.mark.parametrize("stored, extra", [("pipeline_fingerprint.json", ["fluid.deposit=slices"]),
                                           ("pipeline_fingerprint_prefix.json", [])],
                         ids=["slices-dfc1e16", "default"])
def test_default_fluvial_run_is_bit_identical_to_the_reference_commit(tmp_path, stored, extra):
    reference = json.loads((REFERENCE / stored).read_text())
    make_run(tmp_path / "run", extra)
    diffs = compare(reference, fingerprint(tmp_path / "run"))
    assert not diffs, f"{len(diffs)} differences, first: " + "; ".join(diffs[:5])


def test_only_the_listed_added_summary_keys_may_be_absent_from_a_reference():
    from tests.reference.pipeline_fingerprint import ADDED_SUMMARY_KEYS

    stored = {"h5": {"x": "1"}, "summary": {"M_star": 0.1}}
    now = {"h5": {"x": "1"}, "summary": {"M_star": 0.1, **{k: None for k in ADDED_SUMMARY_KEYS}}}
    assert compare(stored, now) == []
    assert compare(stored, {**now, "summary": {**now["summary"], "new_number": 1.0}}) == \
        ["summary:new_number: <absent> != 1.0"]
    assert compare({**stored, "summary": {**stored["summary"], "z_r_err": 0.1}}, now) == \
        ["summary:z_r_err: 0.1 != None"]  # once stored, it is compared like any other number
