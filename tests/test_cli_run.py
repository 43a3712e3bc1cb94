"""`demcouple run` as a subprocess: bad scenes are one-line errors (exit 2), the run folder's contents, and
refusing to overwrite a run folder without --force."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import pytest

import demcouple
from demcouple.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "fluvial.toml"


def cli(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "demcouple", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def assert_one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("demcouple: error: ")
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture(scope="module")
def options(tmp_path_factory):
    cache = tmp_path_factory.mktemp("beds")
    return ["--quiet", "--set", "domain.length=15", "--set", f"run.bed_cache={cache}", "--set", "run.duration=0.3"]


@pytest.mark.parametrize("override, words", [
    ("physics.s=1", ["physics.s"]),
    ("physics.s=0.5", ["physics.s"]),
    ("domain.length=-3", ["domain.length"]),
    ("physics.not_a_key=1", ["physics.not_a_key"]),
    ("nosuchsection.key=1", ["nosuchsection"]),
    ("numerics.dt=0.5", ["numerics.dt", "stability limit"]),
])
def test_bad_override_is_a_one_line_error(override, words, tmp_path):
    out = tmp_path / "run"
    r = cli("run", SCENE, "--out", out, "--quiet", "--set", override)
    assert_one_line_error(r, *words)
    assert not (out / "run.h5").exists()


SMALL = """
[physics]
s = 2.65
Ga = 50.0
Theta = 0.3

[domain]
dims = "quasi2d"
length = 15.0
bed_layers = 8.5
height = 60.0

[run]
duration = 0.01
"""


def test_bad_scene_file_is_a_one_line_error(tmp_path):
    assert "Theta = 0.3" in SMALL and "length = 15.0" in SMALL
    cases = (("unknown.toml", SMALL.replace("Theta = 0.3", "Theta = 0.3\nfoo = 1"), "physics.foo"),
             ("typo.toml", SMALL.replace("Theta = 0.3", "Thetta = 0.3"), "physics.Thetta"),
             ("length.toml", SMALL.replace("length = 15.0", "length = -15.0"), "domain.length"),
             ("s.toml", SMALL.replace("s = 2.65", "s = 1.0"), "physics.s"))
    for name, scene_text, word in cases:
        path = tmp_path / name
        path.write_text(scene_text)
        out = tmp_path / name.replace(".toml", "")
        assert_one_line_error(cli("run", path, "--out", out, "--quiet", "--set", f"run.bed_cache={tmp_path}"), word)
    assert_one_line_error(cli("run", tmp_path / "missing.toml", "--out", tmp_path / "m"), "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[physics\ns = ")
    assert_one_line_error(cli("run", broken, "--out", tmp_path / "b", "--quiet"), "broken.toml", "invalid TOML")


@pytest.fixture(scope="module")
def finished(tmp_path_factory, options):
    out = tmp_path_factory.mktemp("cli") / "run"
    r = cli("run", SCENE, "--out", out, *options)
    assert r.returncode == 0, r.stderr
    return out, r


def test_run_folder_contents(finished):
    out, r = finished
    assert "Q* =" in r.stdout
    for name in ("run.h5", "summary.json", "checkpoint.npz", "scene.resolved.toml", "run.log"):
        assert (out / name).is_file(), name
    # the resolved scene reloads to the scene that ran
    resolved = load_scene(out / "scene.resolved.toml")
    assert resolved.domain.length == 15 and resolved.run.duration == 0.3
    assert "resolved" in tomllib.loads((out / "scene.resolved.toml").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["code_version"] == demcouple.__version__
    assert summary["stop_reason"] == "duration" and summary["t_end"] >= 0.3
    with h5py.File(out / "run.h5", "r") as f:
        assert f.attrs["code_version"] == demcouple.__version__
        assert "[physics]" in f.attrs["scene_toml"]
    log = (out / "run.log").read_text()
    assert "scene: s = 2.65, Ga = 50, Theta = " in log and "quasi2d domain 15 x" in log
    assert "active forces: contacts" in log and "drag" in log
    assert "dt = " in log and "stability limit" in log
    assert "auto:" in log  # why this dt


def test_existing_run_folder_needs_force(finished, options, tmp_path):
    src, _ = finished
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")  # unrelated files do not make a run folder
    (out / "summary.json").write_text((src / "summary.json").read_text())
    before = (out / "summary.json").read_text()
    r = cli("run", SCENE, "--out", out, *options)
    assert_one_line_error(r, "already holds a run", "--force")
    assert (out / "summary.json").read_text() == before
    r = cli("run", SCENE, "--out", out, *options, "--force")
    assert r.returncode == 0, r.stderr
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "run.h5").is_file() and (out / "checkpoint.npz").is_file()
    assert json.loads((out / "summary.json").read_text())["steps"] > 0


def test_run_folder_that_cannot_be_written_is_a_one_line_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("mine")
    assert_one_line_error(cli("run", SCENE, "--out", blocker / "run", "--quiet"), "--out", "cannot write")
    assert blocker.read_text() == "mine"


def test_resume_of_a_folder_that_is_no_run(tmp_path):
    assert_one_line_error(cli("run", "--resume", tmp_path), "scene.resolved.toml")
    assert_one_line_error(cli("run", SCENE, "--resume", tmp_path), "--resume")


# ---------------------------------------------------------------- exit status 1 and signals during settling
# (0: test_run_folder_contents; 2: the one-line error tests above; 130/143 during a run:
# tests/io/test_checkpoint.py::test_signal_checkpoints_and_resumes_bit_identical)
def cli_with_failure(target, *args, exc="RuntimeError('injected failure\\nsecond line')", timeout=240):
    """``demcouple`` with ``target`` ("module:Class.method" or "module:function") replaced by one that raises
    ``exc`` (an expression; ``simulation`` is demcouple.simulation)."""
    module, name = target.split(":")
    owner, _, attr = name.rpartition(".")
    code = (f"import sys, importlib\nm = importlib.import_module({module!r})\nowner = getattr(m, {owner!r}) "
            f"if {owner!r} else m\nsimulation = importlib.import_module('demcouple.simulation')\n"
            f"def boom(*a, **k):\n    raise {exc}\n"
            f"setattr(owner, {attr!r}, boom)\nfrom demcouple.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def one_error_line(r) -> str:
    """The one error line, last on stderr (warnings, e.g. of summary.json's null values, may come before it)."""
    assert "Traceback" not in r.stderr, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert lines and sum(line.startswith("demcouple: error:") for line in lines) <= 1, r.stderr
    return lines[-1]


@pytest.mark.parametrize("target, what", [
    ("demcouple.bed:prepare_bed", "preparing the bed"),
    ("demcouple.simulation:Simulation.__init__", "building the simulation"),
    ("demcouple.simulation:Simulation.run", "the run"),
])
def test_failure_inside_the_run_is_exit_1_with_one_line(target, what, options, tmp_path):
    out = tmp_path / "run"
    r = cli_with_failure(target, "run", SCENE, "--out", out, *options)
    assert r.returncode == 1, (r.returncode, r.stderr)
    line = one_error_line(r)
    assert line.startswith(f"demcouple: error: {what} failed (RuntimeError: injected failure second line)"), line
    assert line.endswith(f"full traceback in {out / 'run.log'}"), line
    log = (out / "run.log").read_text()
    assert "Traceback (most recent call last)" in log and "RuntimeError: injected failure" in log


def test_run_leaving_the_model_is_exit_3_with_its_reason(options, tmp_path):
    r = cli_with_failure("demcouple.simulation:Simulation.run", "run", SCENE, "--out", tmp_path / "run", *options,
                         exc="simulation.SimulationError('t = 0.1: overlap 0.3 d above the bound 0.1 d')")
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert one_error_line(r) == "t = 0.1: overlap 0.3 d above the bound 0.1 d"


def test_failure_before_the_run_folder_exists_names_a_traceback_file(tmp_path):
    r = cli_with_failure("demcouple.scene:load_scene", "run", SCENE, "--out", tmp_path / "run", "--quiet")
    assert r.returncode == 1, (r.returncode, r.stderr)
    line = one_error_line(r)
    assert line.startswith("demcouple: error: 'demcouple run' failed (RuntimeError: injected failure"), line
    where = Path(line.rsplit("full traceback in ", 1)[1])
    try:
        assert "Traceback (most recent call last)" in where.read_text()
    finally:
        where.unlink()


def _wait_for_line(proc, path, text, timeout=600):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"demcouple ended (status {proc.returncode}) before '{text}': {proc.stderr.read()}")
        if path.exists() and text in path.read_text():
            return
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"timed out waiting for '{text}' in {path}")


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_signal_while_settling_says_so_and_caches_nothing(sig, status, tmp_path):
    """A fresh cache and a 60 d bed (~10 s of settling): the signal arrives while the bed settles."""
    out, cache = tmp_path / "run", tmp_path / "beds"
    proc = subprocess.Popen([sys.executable, "-m", "demcouple", "run", str(SCENE), "--out", str(out), "--quiet",
                             "--set", "domain.length=60", "--set", f"run.bed_cache={cache}"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_line(proc, out / "run.log", "preparing the bed")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=600)  # on a fresh clone the kernels compile first (minutes)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"bed settling interrupted by {sig.name}" in lines[0] and "--force" in lines[0], lines[0]
    assert not cache.exists() or list(cache.iterdir()) == []  # no bed, no half-written temporary file
    assert not (out / "checkpoint.npz").exists() and not (out / "run.h5").exists()
    assert "settled bed" not in (out / "run.log").read_text()
