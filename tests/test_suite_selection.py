"""The README's test commands select what they say (pytest --collect-only with a reporting plugin).

README: ``./Alltest`` runs the suite with the stability matrix's 8 corner cells (marker ``ci_corner``);
``./Alltest -m extremes`` the full matrix (60 cells); ``./Alltest -m "not slow"`` the quick part: no ``slow``
test, and of the matrix only the corners, as by default. ``./Alltest ARGS`` is ``python -m pytest -q ARGS``
from the repository root (Alltest's last line), which is what these tests run.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MATRIX = "tests/test_extremes.py"
N_CELLS, N_CORNERS = 60, 8  # 5 s x 4 Ga x 3 Theta; the 4 (s, Ga) corners at Theta = 0 and 20 Theta_guess

REPORTER = textwrap.dedent(
    """
    import json, os
    import pytest

    _seen = {}

    @pytest.hookimpl(tryfirst=True)
    def pytest_collection_modifyitems(items):
        _seen.update({it.nodeid: sorted({m.name for m in it.iter_markers()}) for it in items})

    def pytest_collection_finish(session):
        with open(os.environ["SELECTION_REPORT"], "w") as f:
            json.dump({"collected": _seen, "selected": [it.nodeid for it in session.items]}, f)
    """
)


def collect(tmp_path, *args):
    """(all collected node ids -> marker names, selected node ids) of ``pytest -q --collect-only ARGS``."""
    (tmp_path / "selection_report.py").write_text(REPORTER)
    report = tmp_path / "report.json"
    env = dict(os.environ, PYTHONPATH=str(tmp_path), SELECTION_REPORT=str(report))
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "--collect-only", "-p", "selection_report",
                          "-p", "no:cacheprovider", *args], cwd=REPO, env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    rep = json.loads(report.read_text())
    return rep["collected"], rep["selected"]


def cells(ids):
    return [i for i in ids if i.startswith(MATRIX + "::test_stability_cell[")]


@pytest.fixture(scope="module")
def default_selection(tmp_path_factory):
    """What ``./Alltest tests/test_extremes.py`` collects and selects."""
    return collect(tmp_path_factory.mktemp("default"), MATRIX)


def test_every_matrix_cell_is_marked_extremes_and_the_corners_ci_corner(default_selection):
    collected, _ = default_selection
    all_cells = cells(collected)
    assert len(all_cells) == N_CELLS
    assert all("extremes" in collected[c] for c in all_cells)
    assert sum("ci_corner" in collected[c] for c in all_cells) == N_CORNERS


@pytest.mark.parametrize("args, expect", [
    ((), "corners"),                      # ./Alltest (and CI)
    (("-m", "not slow"), "corners"),      # ./Alltest -m "not slow": a command-line -m must not bring the matrix
    (("-m", "extremes"), "all"),          # ./Alltest -m extremes: the full matrix, corners included
])
def test_matrix_selection(tmp_path, default_selection, args, expect):
    collected, selected = collect(tmp_path, *args, MATRIX) if args else default_selection
    corners = {c for c in cells(collected) if "ci_corner" in collected[c]}
    assert len(corners) == N_CORNERS
    want = {"corners": corners, "all": set(cells(collected))}[expect]
    assert set(cells(selected)) == want


def test_a_cell_named_on_the_command_line_runs(tmp_path, default_selection):
    collected, _ = default_selection
    inner = next(c for c in cells(collected) if "ci_corner" not in collected[c])
    _, selected = collect(tmp_path, inner)
    assert selected == [inner]


@pytest.mark.slow  # collects the whole suite (~45 s on a loaded 2-core machine)
def test_not_slow_is_the_quick_part_of_the_whole_suite(tmp_path):
    collected, selected = collect(tmp_path, "-m", "not slow")
    want = {i for i, marks in collected.items()
            if "slow" not in marks and ("extremes" not in marks or "ci_corner" in marks)}
    assert set(selected) == want
    assert len(cells(selected)) == N_CORNERS
