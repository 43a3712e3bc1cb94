"""The sweep file: points of a grid, zipped axes and a list, stable folder names, and bad files as one-line errors
(exit 2) naming the key, before anything runs."""
from __future__ import annotations

import csv

import pytest
from sweep_helpers import FLUVIAL, cli

from demcouple.sweep import SweepError, load_sweep, point_name, sweep_from_dict
from demcouple.sweep.table import read_table, write_table


def test_grid_zip_and_points_make_the_product_then_the_list():
    sweep = sweep_from_dict({
        "base": str(FLUVIAL),
        "set": {"run": {"duration": 2.0}},
        "grid": {"physics": {"Theta": [0.1, 0.2]}, "run.seed": [1, 2]},
        "zip": [{"physics.s": [2.65, 2000.0], "physics.Ga": [50.0, 5.0]}],
        "points": [{"physics.Theta": 0.05, "run.seed": 7}],
    })
    assert sweep.keys == ("physics.Theta", "run.seed", "physics.s", "physics.Ga")
    assert len(sweep.points) == 2 * 2 * 2 + 1
    first, last = sweep.points[0], sweep.points[-1]
    assert first.values == {"physics.Theta": 0.1, "run.seed": 1, "physics.s": 2.65, "physics.Ga": 50.0}
    assert first.name == "Theta=0.1_seed=1_s=2.65_Ga=50.0"
    assert (first.scene.physics.Theta, first.scene.run.seed, first.scene.physics.Ga) == (0.1, 1, 50.0)
    assert first.scene.run.duration == 2.0
    assert sweep.points[1].name == "Theta=0.1_seed=1_s=2000.0_Ga=5.0"  # the zip axis varies fastest, together
    assert last.values == {"physics.Theta": 0.05, "run.seed": 7} and last.name == "Theta=0.05_seed=7"
    assert (last.scene.physics.s, last.scene.physics.Ga) == (2.65, 50.0)  # the base scene's
    assert len({p.name for p in sweep.points}) == len(sweep.points)


def test_names_are_stable_and_safe():
    assert point_name({"physics.Theta": 0.2, "run.seed": 3}) == "Theta=0.2_seed=3"
    # two keys with the same last component keep their whole dotted name
    assert point_name({"physics.friction": 0.5, "x.friction": 1}) == "physics.friction=0.5_x.friction=1"
    assert point_name({"fluid.backend": "open foam/x"}) == "backend=open-foam-x"
    long = point_name({"a.k": "x" * 500})
    assert len(long) <= 200 and long != point_name({"a.k": "x" * 499})


def test_cli_overrides_apply_to_every_point(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(f'base = "{FLUVIAL}"\n[grid]\nphysics.Theta = [0.1, 0.2]\n')
    sweep = load_sweep(path, ["run.duration=3", "domain.length=20"])
    assert [p.scene.run.duration for p in sweep.points] == [3.0, 3.0]
    assert [p.scene.domain.length for p in sweep.points] == [20.0, 20.0]


def test_inline_base_table(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[base.physics]\ns = 2.65\nGa = 50.0\nTheta = 0.1\n[base.domain]\nlength = 20.0\n'
                    '[[points]]\nphysics.Theta = 0.3\n')
    (point,) = load_sweep(path).points
    assert point.scene.physics.Theta == 0.3 and point.scene.domain.length == 20.0


GOOD = f'base = "{FLUVIAL}"\n'


@pytest.mark.parametrize("text, args, words", [
    (GOOD + "[grid]\nphysics.Thetta = [0.1]\n", [], ["physics.Thetta"]),
    (GOOD + "[grid]\nphysics.Theta = 0.1\n", [], ["grid.physics.Theta", "list"]),
    (GOOD + "[grid]\nphysics.Theta = []\n", [], ["grid.physics.Theta"]),
    (GOOD + "[grid]\nphysics.Theta = [0.1, -1.0]\n", [], ["physics.Theta", "Theta=-1.0"]),
    (GOOD + "[[zip]]\nphysics.s = [2.65, 2000.0]\nphysics.Ga = [50.0]\n", [], ["zip[0]", "physics.Ga"]),
    (GOOD + "[grid]\nphysics.Theta = [0.1]\n[[zip]]\nphysics.Theta = [0.2]\n", [], ["zip[0].physics.Theta"]),
    (GOOD + "[set]\nphysics.Theta = 0.1\n[grid]\nphysics.Theta = [0.2]\n", [], ["grid.physics.Theta", "[set]"]),
    (GOOD + "[set]\nnosuch.key = 1\n[grid]\nphysics.Theta = [0.2]\n", [], ["set.nosuch"]),
    (GOOD + "[gird]\nphysics.Theta = [0.1]\n", [], ["gird", "grid"]),
    (GOOD, [], ["no points"]),
    ('base = "no_such_scene.toml"\n[grid]\nphysics.Theta = [0.1]\n', [], ["base", "no_such_scene.toml"]),
    ("[grid]\nphysics.Theta = [0.1]\n", [], ["base is missing"]),
    (GOOD + "[grid]\nphysics.Theta = [0.1, 0.1]\n", [], ["Theta=0.1", "same point"]),
    (GOOD + "[grid]\nphysics.Theta = [0.1]\n", ["--set", "physics.Theta=0.3"], ["--set physics.Theta=0.3"]),
    (GOOD + "[grid]\nphysics.Theta = [0.1]\n", ["--set", "physics.nokey=1"], ["physics.nokey"]),
    (GOOD + "[grid\n", [], ["invalid TOML"]),
])
def test_bad_sweep_file_is_a_one_line_error(tmp_path, text, args, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    r = cli("sweep", path, "--out", out, *args, timeout=120)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("demcouple: error: "), r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists()  # nothing was run or created


def test_bad_options_are_one_line_errors(tmp_path, write_sweep):
    path = write_sweep(grid={"physics.Theta": [0.1]})
    for args, word in ((["--workers", "0"], "--workers"),
                       (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
                       (["--restore-only"], "--archive")):
        r = cli("sweep", path, "--out", tmp_path / "o", *args, timeout=120)
        assert r.returncode == 2 and word in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_table_is_rewritten_whole_without_duplicates(tmp_path):
    path = tmp_path / "sweep.csv"
    row = {"point": "Theta=0.1", "physics.Theta": 0.1, "status": "done", "wall_s": 1.5, "Q_star": 0.25,
           "steady": False, "t_steady": None}
    write_table(path, [row], ["physics.Theta"])
    write_table(path, [row, {**row, "point": "Theta=0.2", "physics.Theta": 0.2, "z_r": 4.0}], ["physics.Theta"])
    rows = list(csv.DictReader(open(path)))
    assert [r["point"] for r in rows] == ["Theta=0.1", "Theta=0.2"]
    assert rows[0]["Q_star"] == "0.25" and rows[0]["steady"] == "false" and rows[0]["t_steady"] == ""
    assert rows[0]["z_r"] == "" and rows[1]["z_r"] == "4.0"
    assert list(rows[0])[:6] == ["point", "physics.Theta", "status", "reason", "wall_s", "stop_reason"]
    assert set(read_table(path)) == {"Theta=0.1", "Theta=0.2"}
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.csv"]  # no temporary file left


def test_sweep_file_errors_raise_sweep_error(tmp_path):
    with pytest.raises(SweepError, match="physics.Thetta"):
        sweep_from_dict({"base": str(FLUVIAL), "grid": {"physics.Thetta": [0.1]}})


def test_the_example_and_the_docs_sweep_files_load(tmp_path):
    import re

    example = load_sweep(FLUVIAL.parent / "sweep_fluvial.toml")
    assert [p.name for p in example.points] == ["Theta=0.1", "Theta=0.2", "Theta=0.3"]
    assert all(p.scene.run.duration == 100.0 and p.scene.domain.length == 100.0 for p in example.points)
    docs = (FLUVIAL.parents[1] / "docs" / "sweeps.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", docs, re.S)
    assert len(blocks) == 2
    for i, block in enumerate(blocks):
        path = tmp_path / f"doc{i}.toml"
        path.write_text(block.replace('base = "fluvial.toml"', f'base = "{FLUVIAL}"'))
        sweep = load_sweep(path)
        assert len(sweep.points) == (3 if i == 0 else 4 * 2 * 2 + 1)
    assert sweep.points[-1].scene.physics.slope_deg == 2.0


def test_local_workers_share_the_cores_among_their_kernel_threads(monkeypatch):
    """Each local worker's Numba pool gets cores // workers threads (numerics.threads = "auto" in two 10^4-grain
    points at once must not run 2 x cores threads); a NUMBA_NUM_THREADS the user set is kept."""
    from demcouple.sweep.engine import worker_environment

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    assert worker_environment(2, cores=2) == {"NUMBA_NUM_THREADS": "1"}
    assert worker_environment(2, cores=16) == {"NUMBA_NUM_THREADS": "8"}
    assert worker_environment(4, cores=2) == {"NUMBA_NUM_THREADS": "1"}
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")
    assert worker_environment(2, cores=16) == {"NUMBA_NUM_THREADS": "3"}
