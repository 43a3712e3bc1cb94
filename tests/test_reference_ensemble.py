"""What the program computes, pinned by a stored seed ensemble (issue 10 item 12).

``tests/reference/fluvial_small.json`` holds summary.json's Q* and M* of one small fluvial scene (quasi-2D slab
20 d long, s = 2.65, Ga = 50, Theta = 0.2, 80 time units; ``make_reference.SCENE``) run with 16 seeds by
``tests/reference/make_reference.py``, with the commit and command that produced it (tests/reference/README.md:
regenerating it is a deliberate act, committed together with the change that moves the numbers).

The test runs ONE new realisation (seed ``TEST_SEED``, not one of the ensemble's) and requires each of Q* and
M* to lie within ``K_SIGMA`` = 4 of the ensemble's prediction interval: |x - mean| <= 4 std sqrt(1 + 1/n), std
the sample standard deviation over the n seeds (the spread of one realisation; the sqrt(1 + 1/n) adds the
uncertainty of the stored mean). Why 4: (x - mean) / (std sqrt(1 + 1/n)) of a new realisation is Student-t
distributed with n - 1 degrees of freedom, so with n = 16 a correct program fails this test with probability
0.1 % (3 would be 0.9 %), while the changes this project has seen (Q* from 0.17 to 0.02-0.05 and back) are
far outside. (8 seeds were too few: their spread of Q*, 0.012, put seed 1001's 0.191 at 4.9 sigma; with 16
it is 3.2 sigma: the seed distribution of this small slab has wide tails.) The tolerance is the stored spread times that constant, never a number chosen here.
"""
from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "reference" / "fluvial_small.json"
TEST_SEED = 1001  # a realisation outside the ensemble (its seeds are small integers)
K_SIGMA = 4.0


def _generator():
    spec = importlib.util.spec_from_file_location("make_reference", ROOT / "tests" / "reference" / "make_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reference():
    return json.loads(REFERENCE.read_text())


@pytest.fixture(scope="module")
def new_run(reference, tmp_path_factory):
    gen = _generator()
    out = tmp_path_factory.mktemp("reference") / "run"
    beds = tmp_path_factory.getbasetemp().parent / "beds"  # shared by sessions of this user
    cmd = [sys.executable, *gen.run_command(reference["overrides"], TEST_SEED, out, beds)]
    subprocess.run(cmd, check=True, cwd=ROOT)
    return json.loads((out / "summary.json").read_text())


def test_reference_is_complete_and_consistent(reference):
    """The stored file says what produced it, and its statistics are those of its own runs."""
    gen = _generator()
    assert reference["overrides"] == gen.SCENE and reference["base_scene"] == gen.BASE_SCENE
    assert len(reference["commit"]) == 40 and "make_reference.py" in reference["command"]
    runs = reference["runs"]
    assert reference["n_seeds"] == len(runs) == len(set(r["seed"] for r in runs)) >= 6
    assert TEST_SEED not in reference["seeds"]
    for key in ("Q_star", "M_star"):
        recomputed = gen.ensemble_statistics([r[key] for r in runs], [r[key + "_err"] for r in runs])
        for name, value in recomputed.items():
            assert reference[key][name] == pytest.approx(value, rel=1e-12), (key, name)
        assert reference[key]["std"] > 0.0


@pytest.mark.slow
def test_new_realisation_lies_inside_the_ensemble_spread(reference, new_run):
    n = reference["n_seeds"]
    for key in ("Q_star", "M_star"):
        st = reference[key]
        tol = K_SIGMA * st["std"] * math.sqrt(1.0 + 1.0 / n)
        value = new_run[key]
        msg = (f"{key} = {value:.4f} (seed {TEST_SEED}) against the ensemble {st['mean']:.4f} +- {st['std']:.4f} "
               f"(n = {n}, commit {reference['commit'][:10]}): {abs(value - st['mean']) / (tol / K_SIGMA):.1f} "
               f"sigma, allowed {K_SIGMA:g}; if the change is meant, regenerate (tests/reference/README.md)")
        print(msg)
        assert abs(value - st["mean"]) <= tol, msg
    # the averaging window follows the documented rule (docs/scene_reference.md, "Steady state")
    if new_run["steady"]:
        assert new_run["steady_from"] == new_run["t_steady"] <= 0.75 * new_run["t_end"] + 1e-9
    else:
        assert new_run["t_steady"] is None
        assert new_run["steady_from"] == pytest.approx(0.5 * new_run["t_end"], rel=1e-3)
    assert isinstance(new_run["steady_final_check"], bool)
