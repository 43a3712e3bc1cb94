"""./Allrun keeps the user's data: a previous runs/<scene>/ is moved aside (and the new path printed), never
deleted, and demcouple is not asked to --force. Allrun runs from a copy in a temporary folder with a stub
virtual environment (its ``demcouple`` records its arguments), so no simulation runs and the checkout's runs/ is
never touched."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STUB_DEMCOUPLE = """#!/bin/sh
# records its arguments; refuses a folder that holds a run, as demcouple run does without --force
out=""
prev=""
for a in "$@"; do [ "$prev" = "--out" ] && out="$a"; prev="$a"; done
echo "$@" >> "${0%/*}/../calls"
if [ -e "$out/summary.json" ]; then
    case " $* " in *" --force "*) ;; *) echo "demcouple: error: $out already holds a run" >&2; exit 2 ;; esac
fi
mkdir -p "$out" && echo new > "$out/summary.json"
"""


def make_checkout(tmp_path: Path) -> Path:
    work = tmp_path / "checkout"
    (work / ".venv" / "bin").mkdir(parents=True)
    shutil.copy(ROOT / "Allrun", work / "Allrun")
    for name, text in (("python", "#!/bin/sh\nexit 0\n"), ("demcouple", STUB_DEMCOUPLE)):
        path = work / ".venv" / "bin" / name
        path.write_text(text)
        path.chmod(0o755)
    return work


def allrun(work: Path, *args):
    env = {k: v for k, v in os.environ.items() if k != "DEMCOUPLE_VENV"}
    return subprocess.run(["sh", str(work / "Allrun"), *args], cwd=work, env=env, capture_output=True, text=True,
                          timeout=60)


def test_allrun_moves_a_previous_run_aside(tmp_path):
    work = make_checkout(tmp_path)
    first = allrun(work)
    assert first.returncode == 0, first.stderr
    (work / "runs" / "fluvial" / "notes.txt").write_text("mine")
    second = allrun(work)
    assert second.returncode == 0, second.stderr
    match = re.search(r"kept as (runs/fluvial\.\d{8}T\d{6}Z)", second.stdout)
    assert match, second.stdout
    kept = work / match.group(1)
    assert (kept / "notes.txt").read_text() == "mine" and (kept / "summary.json").read_text() == "new\n"
    assert (work / "runs" / "fluvial" / "summary.json").is_file()
    assert not (work / "runs" / "fluvial" / "notes.txt").exists()
    third = allrun(work)  # within the same second: a second name, nothing overwritten
    assert third.returncode == 0, third.stderr
    assert len(list((work / "runs").iterdir())) == 3
    calls = (work / ".venv" / "calls").read_text().splitlines()
    assert len(calls) == 3 and all("--force" not in call.split() for call in calls), calls
    assert all(call.startswith("run examples/fluvial.toml --out runs/fluvial") for call in calls), calls


def test_allrun_header_matches_the_default_scene():
    import tomllib

    theta = tomllib.loads((ROOT / "examples" / "fluvial.toml").read_text())["physics"]["Theta"]
    header = (ROOT / "Allrun").read_text().splitlines()[1]
    assert f"Theta = {theta:g})" in header, header
