"""Walkthrough of the Python API: scene -> run -> open_run -> analyze -> a figure.

    python examples/walkthrough.py [OUT_DIR] [KEY=VALUE ...]   # e.g. runs/walk run.duration=5 domain.length=15

Writes OUT_DIR/run (the run folder), OUT_DIR/analysis (what `demcouple analyze` writes) and OUT_DIR/walkthrough.png.
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import demcouple  # noqa: E402
import postprocess  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/walkthrough")
scene = demcouple.load_scene(Path(__file__).with_name("fluvial.toml"), ["run.duration=20", *sys.argv[2:]])
summary = demcouple.run(scene, out / "run", force=True, progress=False)  # what summary.json holds
with demcouple.open_run(out / "run") as run:
    t, q, z, u = run.timeseries["t"], run.timeseries["Q_star"], run.fluid["z"], run.fluid["u"][-1]
written = postprocess.analyze([out / "run"], out / "analysis", figures=False)
result = written["runs"]["run"]["result"]  # transport.json's numbers
fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.5))
a.plot(t, q), a.set(xlabel="t [sqrt(d/g~)]", ylabel="Q*", title=f"summary Q* = {summary['Q_star']:.3g}")
b.plot(u, z), b.set(xlabel="u [sqrt(g~ d)]", ylabel="z [d]", title=f"analysis z_r = {result.z_r:.2f} d")
fig.tight_layout(), fig.savefig(out / "walkthrough.png", dpi=100)
print(f"Q* = {summary['Q_star']:.4g}, M* = {result.M_star:.4g}; figure {out / 'walkthrough.png'}")
