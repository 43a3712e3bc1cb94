"""Regenerate real_run_ensemble.json: the seed ensemble of tests/postprocess/test_real_run.py's scene.

A deliberate act: run it after a change that is meant to move this scene's physics, look at the numbers and
commit the JSON with that change. The runs use the code of one commit, exported with ``git archive`` (never a
working tree holding other people's edits); the analysis uses the checked-out postprocess.

    .venv/bin/python tests/postprocess/data/make_real_run_ensemble.py --rev HEAD --seeds 1 2 3 4 5 6
    .venv/bin/python tests/postprocess/data/make_real_run_ensemble.py --rev <commit> --runs DIR/seed*   # analyse only

Per seed: one run of ``test_real_run.run_command`` with ``run.seed`` (25 d slab, s = 2.65, Ga = 50, Theta = 0.2,
120 time units; about 3 min each on an idle core) and ``test_real_run.realisation_metrics`` over its window.
Stored: the per-seed numbers, their mean and sample standard deviation (ddof = 1), the commit, the command,
the CPU and the library versions. Runs of one commit on different CPUs are different realisations (ARCHITECTURE.md,
"Reproducibility across machines"), so the ensemble is a distribution, not a number to match.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import shlex
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(ROOT))
OUT = HERE / "real_run_ensemble.json"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                flags = Path("/proc/cpuinfo").read_text()
                return name + (" (AVX-512)" if " avx512f" in flags else " (no AVX-512)")
    except OSError:
        pass
    return platform.processor() or platform.machine()


def export(rev: str, dest: Path) -> str:
    commit = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout.strip()
    tar_path = dest / "src.tar"
    with open(tar_path, "wb") as fh:
        subprocess.run(["git", "archive", "--format=tar", commit], cwd=ROOT, check=True, stdout=fh)
    with tarfile.open(tar_path) as tar:
        tar.extractall(dest / "src")
    return commit


def main(argv=None) -> int:
    from test_real_run import DURATION, T_START, realisation_metrics, run_command

    from postprocess.reader import read_run
    from postprocess.transport import analyze_run

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rev", default="HEAD", help="commit whose code runs the scene (recorded)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    p.add_argument("--runs", nargs="+", type=Path, help="analyse these existing run folders of --rev instead")
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--check", nargs="+", type=Path, default=[],
                   help="run folders of a later commit (--check-rev) recorded beside the ensemble, not in it")
    p.add_argument("--check-rev", default="HEAD")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.runs:
            commit = subprocess.run(["git", "rev-parse", "--verify", f"{args.rev}^{{commit}}"], cwd=ROOT,
                                    check=True, capture_output=True, text=True).stdout.strip()
            runs = list(args.runs)
        else:
            commit = export(args.rev, tmp)
            runs = []
            for seed in args.seeds:
                out = tmp / f"seed{seed}"
                env = {"PYTHONPATH": str(tmp / "src"), "NUMBA_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
                subprocess.run([sys.executable, "-m", "demcouple", *run_command(out, tmp / "beds", seed)],
                               cwd=tmp / "src", env=env, check=True)
                runs.append(out)
        def metrics(path):
            run = read_run(path)
            start = int(np.searchsorted(run.snapshot_t, T_START))
            _, res = analyze_run(run, start=start)
            seed = tomllib.loads((path / "scene.resolved.toml").read_text())["run"]["seed"]
            out = {"seed": seed, **realisation_metrics(run, start, res)}
            print(path.name, json.dumps(out))
            return out

        seeds = [metrics(path) for path in runs]
        later = [metrics(path) for path in args.check]
    names = [k for k in seeds[0] if k != "seed"]
    stats = {k: {"mean": float(np.mean([s[k] for s in seeds])),
                 "std": float(np.std([s[k] for s in seeds], ddof=1)) if len(seeds) > 1 else math.nan}
             for k in names}
    doc = {"description": "seed ensemble of tests/postprocess/test_real_run.py's scene, analysed from "
                          f"t = {T_START:g} to {DURATION:g}",
           "command": "demcouple " + shlex.join(run_command(Path("RUN"), Path("BEDS"), 0)).replace(
               "run.seed=0", "run.seed=SEED"),
           "commit": commit, "cpu": cpu_name(), "numpy": np.__version__,
           "numba": __import__("numba").__version__, "date": _dt.date.today().isoformat(),
           "regenerate": "tests/postprocess/data/make_real_run_ensemble.py", "statistics": stats, "seeds": seeds}
    if later:
        check_commit = subprocess.run(["git", "rev-parse", "--verify", f"{args.check_rev}^{{commit}}"], cwd=ROOT,
                                      check=True, capture_output=True, text=True).stdout.strip()
        doc["later_realisations"] = {"commit": check_commit, "note": "runs of a later commit, not in the "
                                     "statistics: a check that the ensemble still describes the code",
                                     "seeds": later}
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
