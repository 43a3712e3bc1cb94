"""Stability matrix of issue 3: s x Ga x Theta on tiny domains (10 d long, 3 layers, 4 time units).

Theta_guess (a rough threshold, step fit): 0.05 for s < 10 (fluvial), 0.01 otherwise (aeolian); the cells use
Theta = 0, 2 Theta_guess, 20 Theta_guess. Stiffness and dt are the scene's automatic ones (numerics.stiffness =
"auto"). ``python tests/test_extremes.py`` prints the table (s, Ga, Theta, k_n, max overlap, steps/s, outcome).

The model's range, written down (issue 10 item 13). Inside: s > 1, Ga > 0, Theta >= 0 (what ``load_scene``
accepts); every cell of this matrix (s = 1.05 ... 1e5, Ga = 0.5 ... 500, Theta = 0 ... 20 Theta_guess) lies
inside and MUST RUN the 4 time units: no exception, finite positions, velocities and Q*, maximum overlap < 5 %
d, every grain inside the box (z in [0, height], x in [0, length)). Measured on a 2-core machine with the code
of fbdd330 (plus work in progress): 59 of 60 cells ran (max overlap 0.025 d, at s = 1.05, Ga = 500, Theta = 1)
and s = 1e5, Ga = 500, Theta = 0.2 stopped with FluidSolverError (the column's non-convergence, issue 10 item
22); at 8c127d0 that cell and s = 1.05, Ga = 500, Theta = 1 run and pass these checks. Outside: the cells of
``OUTSIDE`` (s <= 1, Ga <= 0, Theta < 0) MUST BE REFUSED at load with a SceneError naming the key.
``REFUSED`` lists matrix cells that the model cannot run and that must stop with a named reason instead; it is
empty. A change that makes a cell fail moves it to ``REFUSED`` with its exception and reason and lowers
``MIN_MUST_RUN`` in the same commit, a deliberate act, not a silent pass.
"""
from __future__ import annotations

import math
import sys
import tempfile
import time

import numpy as np
import pytest

from demcouple import api
from demcouple.scene import SceneError, scene_from_dict
from demcouple.coupling.backends import FluidSolverError
from demcouple.simulation import SimulationError

S_VALUES = (1.05, 2.65, 100.0, 2000.0, 1e5)
GA_VALUES = (0.5, 5.0, 50.0, 500.0)
DURATION = 4.0  # [sqrt(d/g~)]
OVERLAP_LIMIT = 0.05  # [d] issue 3
CI_CORNERS = {(1.05, 0.5), (1.05, 500.0), (1e5, 0.5), (1e5, 500.0)}
# matrix cells outside the model's range: (s, Ga, Theta) -> (exception class name, words the message must hold)
REFUSED: dict[tuple[float, float, float], tuple[str, tuple[str, ...]]] = {}
MIN_MUST_RUN = 60  # cells of the matrix that must run (all of them)
# scenes outside the range: refused at load, the message naming the key (physics.<name>) and the range
OUTSIDE = {(1.0, 50.0, 0.1): "physics.s", (0.5, 50.0, 0.1): "physics.s", (2.65, 0.0, 0.1): "physics.Ga",
           (2.65, -5.0, 0.1): "physics.Ga", (2.65, 50.0, -0.1): "physics.Theta"}


def theta_guess(s: float) -> float:
    return 0.05 if s < 10 else 0.01


def cell_scene(s, Ga, theta, bed_cache):
    return scene_from_dict({
        "physics": {"s": s, "Ga": Ga, "Theta": theta},
        "domain": {"dims": "quasi2d", "length": 10.0, "bed_layers": 3.0, "height": 40.0},
        "run": {"duration": DURATION, "bed_cache": bed_cache, "snapshot_interval": 0.0, "vtk_interval": 0.0,
                "fluid_output_interval": 0.0, "checkpoint_interval": 0.0},
    })


def run_cell(s, Ga, theta, bed_cache, run_dir):
    """Returns a dict: outcome ('ok' | 'SimulationError: ...' | 'SceneError: ...'), max_overlap, steps_per_s."""
    row = {"s": s, "Ga": Ga, "Theta": theta, "k_n": float("nan"), "max_overlap": float("nan"),
           "steps_per_s": float("nan"), "outcome": "ok", "z_min": float("nan"), "z_max": float("nan")}
    try:
        scene = cell_scene(s, Ga, theta, bed_cache)
    except SceneError as exc:
        row["outcome"] = f"SceneError: {exc}"
        return row
    row["k_n"] = scene.stiffness
    sim = api.prepare(scene, run_dir)
    t0 = time.perf_counter()
    try:
        sim.run(DURATION)
    except SimulationError as exc:
        row["outcome"] = f"SimulationError: {exc}"
    except FluidSolverError as exc:  # the fluid column failed to converge: a named error, not a silent blow-up
        row["outcome"] = f"FluidSolverError: {exc}"
    wall = time.perf_counter() - t0
    row["steps_per_s"] = sim.step / wall if wall > 0 else float("nan")
    overlaps = np.asarray(sim.series["max_overlap"])
    row["max_overlap"] = float(max(overlaps.max() if overlaps.size else 0.0, sim.dem.max_overlap()))
    st = sim.state
    row["finite"] = bool(np.all(np.isfinite(st.position)) and np.all(np.isfinite(st.velocity)))
    row["z_min"] = float(np.min(st.position[:, 2] - st.radius))
    row["z_max"] = float(np.max(st.position[:, 2] + st.radius))
    row["x_ok"] = bool(np.all((st.position[:, 0] >= 0) & (st.position[:, 0] < st.box.length)))
    row["height"] = st.box.height
    row["Q_star"] = float(np.mean(sim.series["Q_star"])) if sim.series["Q_star"] else float("nan")
    return row


def matrix_cells():
    """(s, Ga, Theta) of every cell, in table order."""
    return [(s, Ga, factor * theta_guess(s)) for s in S_VALUES for Ga in GA_VALUES for factor in (0.0, 2.0, 20.0)]


def _params():
    out = []
    for s in S_VALUES:
        for Ga in GA_VALUES:
            for factor in (0.0, 2.0, 20.0):
                theta = factor * theta_guess(s)
                marks = [pytest.mark.extremes]  # the whole matrix: -m extremes
                if (s, Ga) in CI_CORNERS and factor != 2.0:
                    marks.append(pytest.mark.ci_corner)  # also in the default run (tests/conftest.py)
                out.append(pytest.param(s, Ga, theta, marks=marks, id=f"s{s:g}-Ga{Ga:g}-Th{theta:g}"))
    return out


@pytest.mark.parametrize("s, Ga, theta", _params())
def test_stability_cell(s, Ga, theta, bed_cache, tmp_path):
    """A cell inside the model's range runs cleanly; a cell of ``REFUSED`` stops with its named reason."""
    row = run_cell(s, Ga, theta, bed_cache, tmp_path)
    if (s, Ga, theta) in REFUSED:
        kind, words = REFUSED[(s, Ga, theta)]
        assert row["outcome"].startswith(kind + ": ") and all(w in row["outcome"] for w in words), row
        return
    assert row["outcome"] == "ok", row
    assert row["finite"] and math.isfinite(row["Q_star"]), row
    assert row["max_overlap"] < OVERLAP_LIMIT, row
    assert row["z_min"] >= -1e-9 and row["z_max"] <= row["height"] + 1e-9 and row["x_ok"], row


def test_the_range_is_written_down():
    """Every refused cell is a cell of the matrix, and at least ``MIN_MUST_RUN`` cells must run."""
    cells = matrix_cells()
    assert len(cells) == len(set(cells)) == len(S_VALUES) * len(GA_VALUES) * 3
    assert set(REFUSED) <= set(cells)
    assert len(cells) - len(REFUSED) >= MIN_MUST_RUN


@pytest.mark.parametrize("s, Ga, theta", sorted(OUTSIDE), ids=lambda v: f"{v:g}")
def test_outside_the_range_is_refused_at_load(s, Ga, theta, tmp_path):
    """Outside the range a scene never runs: SceneError at load, naming the key (and nothing is written)."""
    row = run_cell(s, Ga, theta, str(tmp_path / "beds"), tmp_path / "run")
    assert row["outcome"].startswith("SceneError: ") and OUTSIDE[(s, Ga, theta)] in row["outcome"], row
    assert not (tmp_path / "run").exists() and not (tmp_path / "beds").exists()


def main():
    """Print the whole matrix as a table (the same cells as ``pytest -m extremes``)."""
    cache = tempfile.mkdtemp(prefix="beds")
    print(f"{'s':>8} {'Ga':>6} {'Theta':>6} {'k_n':>10} {'max_ovl':>8} {'steps/s':>8}  outcome")
    for s in S_VALUES:
        for Ga in GA_VALUES:
            for factor in (0.0, 2.0, 20.0):
                theta = factor * theta_guess(s)
                with tempfile.TemporaryDirectory() as d:
                    r = run_cell(s, Ga, theta, cache, d)
                out = r["outcome"]
                if out == "ok" and not (r["max_overlap"] < OVERLAP_LIMIT and r["finite"]):
                    out = "FAIL (silent)"
                if ((s, Ga, theta) in REFUSED) == (out == "ok"):
                    out = "NOT AS WRITTEN DOWN (" + ("refused" if (s, Ga, theta) in REFUSED else "must run") + \
                        "): " + out
                print(f"{s:8g} {Ga:6g} {theta:6g} {r['k_n']:10.4g} {r['max_overlap']:8.4f} "
                      f"{r['steps_per_s']:8.0f}  {out[:110]}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
