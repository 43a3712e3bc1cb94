"""Stability matrix of issue 3: s x Ga x Theta on tiny domains (10 d long, 3 layers, 4 time units).

Each cell must either run with finite state, maximum overlap < 5 % d and every grain inside the box
(z in [0, height], x in [0, length)), or stop with a clear SimulationError/SceneError (or FluidSolverError, the column's named non-convergence). Theta_guess (a rough
threshold, step fit): 0.05 for s < 10 (fluvial), 0.01 otherwise (aeolian); the cells use Theta = 0,
2 Theta_guess, 20 Theta_guess. Stiffness and dt are the scene's automatic ones (numerics.stiffness = "auto").
``python tests/test_extremes.py`` prints the table (s, Ga, Theta, k_n, max overlap, steps/s, outcome).
"""
from __future__ import annotations

import sys
import tempfile
import time

import numpy as np
import pytest

from demcouple.bed import prepare_bed
from demcouple.config import SceneError, scene_from_dict
from demcouple.coupling.backends import FluidSolverError
from demcouple.simulation import Simulation, SimulationError, make_state

S_VALUES = (1.05, 2.65, 100.0, 2000.0, 1e5)
GA_VALUES = (0.5, 5.0, 50.0, 500.0)
DURATION = 4.0  # [sqrt(d/g~)]
OVERLAP_LIMIT = 0.05  # [d] issue 3
CI_CORNERS = {(1.05, 0.5), (1.05, 500.0), (1e5, 0.5), (1e5, 500.0)}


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
    bed, _, _ = prepare_bed(scene)
    sim = Simulation(scene, make_state(scene, bed), run_dir)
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
    row = run_cell(s, Ga, theta, bed_cache, tmp_path)
    if row["outcome"] != "ok":
        # a clear error is an accepted outcome: it names the cause (overlap / NaN / escape) and the fix
        assert any(w in row["outcome"] for w in ("overlap", "non-finite", "fell", "stiffness", "must", "converge")), row
        return
    assert row["finite"], row
    assert row["max_overlap"] < OVERLAP_LIMIT, row
    assert row["z_min"] >= -1e-9 and row["z_max"] <= row["height"] + 1e-9 and row["x_ok"], row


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
                print(f"{s:8g} {Ga:6g} {theta:6g} {r['k_n']:10.4g} {r['max_overlap']:8.4f} "
                      f"{r['steps_per_s']:8.0f}  {out[:110]}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
