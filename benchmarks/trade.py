"""The speed-accuracy trade (issue 13 item 3): one knob at a time against a reference, run as a sweep.

For one fluvial condition (s 2.65, Ga 50, Theta 0.2: examples/fluvial.toml) and one aeolian (s 2000, Ga 5,
Theta 0.1: examples/aeolian.toml at Theta 0.1) this builds one sweep per regime (``demcouple/sweep/``,
docs/sweeps.md) of

- the **reference**: the most accurate settings (dt = t_c/50, the fluid solved every step, a fluid grid of
  0.025 d, profiles sampled every step), a longer domain and a long averaging window (3x the duration);
- the **baseline**: the regime's example scene with every default (the ``balanced`` settings);
- **one knob at a time** away from the baseline (KNOBS below): contact stiffness (factors 1/4 ... 4 of the
  model_notes value k0 = 5000 pi/6, with the dt it allows; the automatic rule is the baseline), dt as a fraction
  of the contact time (1/10 ... 1/50), coupling interval (1 ... 500 steps), fluid grid spacing, domain length
  (50 d ... 1181 d), averaging window (run.duration), on-the-fly profile cadence (run.profile_every), quasi-2D
  vs 3D, the OpenFOAM fluid with its own coupling interval (when OpenFOAM is installed), the presets
  (numerics.preset, when the scene has the key) and the switches of "model only what a scene requires";

every point with ``--seeds`` seeds (a single run cannot separate a bias from noise: over seeds M* scatters 3.3x
its per-run error, tests/reference/README.md). The sweep is resumable (start the same command again), runs on a
local cluster (``--workers``) or any Dask cluster (``--scheduler``); each regime's sweep file is written to
OUT/<regime>/trade.toml, so ``demcouple sweep OUT/<regime>/trade.toml --out OUT/<regime>`` runs the same points.
The analysis (benchmarks/trade_analysis.py) then writes trade.csv, trade.md, pareto_<regime>.png and, from the
preset points, presets.json (docs/results/trade/README.md).

    .venv/bin/python benchmarks/trade.py --out runs/trade                     # the full measurement (see README)
    .venv/bin/python benchmarks/trade.py --pilot --out runs/trade_pilot       # the same pipeline, tiny (minutes)
    .venv/bin/python benchmarks/trade.py --out runs/trade --dry-run           # the points and their particle-steps
    .venv/bin/python benchmarks/trade.py --out runs/trade --analyze-only      # the tables of what finished so far

The full measurement writes its tables to docs/results/trade/ (``--results``); the pilot writes to OUT/results
and never to docs/ (its numbers describe tiny scenes, not the presets). The full measurement spans sessions and
machines: it runs each regime's sweep with ``--archive docs/results/trade/archive/<regime>`` (``--archive``;
docs/sweeps.md 'Campaigns across machines'), where every finished point leaves its summary.json and
scene.resolved.toml (and a checkpoint a series still needs); commit that folder, and the same command on a fresh
clone restores those points instead of running them. The pilot archives nothing unless given ``--archive``.
"""
from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # trade_analysis beside this file

REGIMES = {  # regime -> (example scene, keys set on it)
    "fluvial": ("fluvial.toml", {"physics.Theta": 0.2}),
    "aeolian": ("aeolian.toml", {"physics.Theta": 0.1}),
}
MANIFEST = "trade_points.json"  # OUT/<regime>/: which point is which knob setting and seed
SWEEP_FILE = "trade.toml"
RESULTS = ROOT / "docs" / "results" / "trade"
ARCHIVE = RESULTS / "archive"  # the full profile's sweep archive, ARCHIVE/<regime>/<point>/ (committed)


@dataclass(frozen=True)
class Profile:
    """The sizes of one measurement: ``full`` (the issue's) or ``pilot`` (tiny scenes, minutes on 2 cores)."""

    name: str
    base: dict[str, dict[str, Any]]       # regime -> keys set on the example for the baseline
    reference: dict[str, dict[str, Any]]  # regime -> keys of the reference point (besides the seed)
    knobs: dict[str, list]                # knob -> its values (the baseline's value left out)
    seeds: int


FULL = Profile(
    name="full",
    base={"fluvial": {}, "aeolian": {}},  # the examples as they are: 100 d slabs, 200 and 100 time units
    reference={"fluvial": {"numerics.dt_fraction": 0.02, "fluid.coupling_interval": 1, "fluid.grid_dz": 0.025,
                           "run.profile_every": 1, "domain.length": 400.0, "run.duration": 600.0},
               # aeolian: the same slab, a little less fine in dt and coupling, 2x the duration: one seed is then
               # ~1.5 h on one core, not ~4 h, so it finishes within a session (its dt is 13x the fluvial's);
               # the fluvial trade found t_c/40 = t_c/50 and coupling 5 = 1 within their error bars
               "aeolian": {"numerics.dt_fraction": 0.025, "fluid.coupling_interval": 5, "fluid.grid_dz": 0.025,
                           "run.profile_every": 5, "domain.length": 400.0, "run.duration": 200.0}},
    knobs={"stiffness": [0.25, 0.5, 1.0, 2.0, 4.0],          # x the automatic rule's value (the baseline): fluvial
                                                             # k0; aeolian 173 k0, there 1.0 runs k0 itself
           "dt_fraction": [0.1, 1 / 15, 1 / 30, 0.025, 0.02],  # x t_c; 0.05 is the baseline
           "coupling_interval": [1, 5, 100, 500],              # DEM steps; 20 is the baseline
           "grid_dz": [0.025, 0.1, 0.2],                       # d; 0.05 is the baseline
           "length": [50.0, 200.0, 400.0, 1181.0],             # d; 100 d is the baseline
           "window": [0.25, 0.5, 2.0],                         # x run.duration of the baseline
           "profile_every": [0, 1, 20, 100],                   # DEM steps; the example's (fluvial 5, aeolian 45) is the baseline, 0 = off
           "dims": [{"domain.dims": "3d", "domain.width": 4.0}],
           "openfoam": [500, 100, 20],                         # its coupling interval [DEM steps], listed
                                                               # cheapest first (0.26 s a solve, 1D column): the
                                                               # sweep prefers earlier-listed points
           "preset": ["fast", "balanced", "accurate"],
           "switch": ["added_mass", "outputs_off"]},
    seeds=4,
)

PILOT = Profile(
    name="pilot",
    base={"fluvial": {"domain.length": 10.0, "domain.bed_layers": 3.0, "run.duration": 4.0,
                      "run.profile_interval": 0.25},  # enough profile rows for z_r in a short run
          "aeolian": {"domain.length": 10.0, "domain.bed_layers": 3.0, "run.duration": 2.0,
                      "run.profile_interval": 0.25}},
    reference={"fluvial": {"numerics.dt_fraction": 0.025, "fluid.coupling_interval": 5, "fluid.grid_dz": 0.025,
                           "run.profile_every": 1, "domain.length": 20.0, "run.duration": 6.0},
               "aeolian": {"numerics.dt_fraction": 0.025, "fluid.coupling_interval": 5, "fluid.grid_dz": 0.025,
                           "run.profile_every": 1, "domain.length": 20.0, "run.duration": 3.0}},
    knobs={"stiffness": [0.5, 2.0],
           "dt_fraction": [0.1, 0.025],
           "coupling_interval": [5, 100],
           "grid_dz": [0.1],
           "length": [20.0],
           "window": [0.5],
           "profile_every": [1, 20],
           "dims": [{"domain.dims": "3d", "domain.width": 2.4}],
           "openfoam": [200],
           "preset": ["fast", "balanced", "accurate"],
           "switch": ["added_mass"]},
    seeds=2,
)
PROFILES = {"full": FULL, "pilot": PILOT}


def switch_overrides(name: str, scene) -> dict[str, Any] | None:
    """The keys of a switch of "model only what a scene requires", set the other way than the baseline scene
    decides (what the switch saves or costs); None where it does not apply. One entry per switch."""
    if name == "added_mass":  # baseline: on where 1/(2s) matters (s < 100), so flip it
        if scene.fluid.backend == "none":
            return None
        return {"physics.added_mass": not scene.added_mass_enabled}
    if name == "outputs_off":  # snapshots, VTK and fluid profiles off (the numbers in summary.json stay)
        return {"run.snapshot_interval": 0.0, "run.vtk_interval": 0.0, "run.fluid_output_interval": 0.0}
    raise ValueError(f"unknown switch {name!r}")


def _set(table: dict, dotted: str, value: Any) -> None:
    *head, last = dotted.split(".")
    for part in head:
        table = table.setdefault(part, {})
    table[last] = value


def base_table(regime: str, profile: Profile, out: Path) -> dict:
    """The regime's base scene as a nested table: the example, its regime keys, the profile's keys, and the bed
    cache in OUT/beds (so the sweep settles its beds there)."""
    example, keys = REGIMES[regime]
    table = tomllib.loads((ROOT / "examples" / example).read_text())
    for key, value in {**keys, **profile.base[regime], "run.bed_cache": str(out / "beds")}.items():
        _set(table, key, value)
    return table


def _is_scene_key(key: str) -> bool:
    from demcouple.scene import SceneError, apply_overrides

    try:
        apply_overrides({}, [f"{key}=0"])
    except SceneError:
        return False
    return True


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    raise TypeError(f"{value!r}: not a TOML scalar")


def knob_settings(regime: str, profile: Profile, base_scene, knobs: list[str] | None = None,
                  say=print) -> list[tuple[str, str, dict]]:
    """(knob, setting label, keys) of every knob setting of ``profile`` for this regime, in KNOBS order;
    settings that do not apply here are left out with a line to ``say``."""
    from demcouple.constants import DEFAULT_STIFFNESS

    out: list[tuple[str, str, dict]] = []
    base_duration = base_scene.run.duration
    k_auto = base_scene.stiffness  # the automatic rule's value: k0, or above it where impacts would overlap
    for knob, values in profile.knobs.items():
        if knobs and knob not in knobs:
            continue
        for v in values:
            if knob == "stiffness" and k_auto > DEFAULT_STIFFNESS:
                # overlap-limited (aeolian): the default is the automatic value, so the factors apply to it (the
                # model_notes k0 itself, its 1/4 ... 4, overlap > 0.2 d within 50 time units here: one setting)
                if v != 1.0:
                    out.append((knob, f"{v:g} auto ({v * k_auto / DEFAULT_STIFFNESS:.3g} k0)",
                                {"numerics.stiffness": float(v * k_auto)}))
                else:
                    out.append((knob, "1 k0", {"numerics.stiffness": float(DEFAULT_STIFFNESS)}))
            elif knob == "stiffness":
                out.append((knob, f"{v:g} k0", {"numerics.stiffness": float(v * DEFAULT_STIFFNESS)}))
            elif knob == "dt_fraction":
                out.append((knob, f"t_c/{1 / v:.3g}", {"numerics.dt_fraction": float(v)}))
            elif knob == "coupling_interval":
                out.append((knob, f"{v} steps", {"fluid.coupling_interval": int(v)}))
            elif knob == "grid_dz":
                out.append((knob, f"{v:g} d", {"fluid.grid_dz": float(v)}))
            elif knob == "length":
                out.append((knob, f"{v:g} d", {"domain.length": float(v)}))
            elif knob == "window":
                out.append((knob, f"{v:g} x duration", {"run.duration": float(v * base_duration)}))
            elif knob == "profile_every":
                out.append((knob, "off" if v == 0 else f"every {v} steps", {"run.profile_every": int(v)}))
            elif knob == "dims":
                out.append((knob, f"{v['domain.dims']}, width {v['domain.width']:g} d", dict(v)))
            elif knob == "openfoam":
                if not (shutil.which("simpleFoam") and shutil.which("blockMesh")):
                    say(f"trade: {regime}: OpenFOAM is not installed (simpleFoam, blockMesh): knob openfoam left out")
                    break
                out.append((knob, f"coupling {v} steps", {"fluid.backend": "openfoam",
                                                          "fluid.coupling_interval": int(v)}))
            elif knob == "preset":
                if not _is_scene_key("numerics.preset"):
                    say(f"trade: {regime}: the scene has no key numerics.preset yet (issue 13 item 4): "
                        "knob preset left out")
                    break
                out.append((knob, str(v), {"numerics.preset": str(v)}))
            elif knob == "switch":
                keys = switch_overrides(v, base_scene)
                if keys is None or not all(_is_scene_key(k) for k in keys):
                    say(f"trade: {regime}: switch {v} does not apply: left out")
                    continue
                label = ", ".join(f"{k.rsplit('.', 1)[-1]}={_toml(x)}" for k, x in keys.items())
                out.append((knob, f"{v} ({label})", keys))
            else:
                raise ValueError(f"unknown knob {knob!r}")
    return out


def _same_run(a, b) -> bool:
    """Two scenes that run the same steps (equal tables, or an explicit stiffness equal to the automatic one)."""
    da, db = a.to_dict(), b.to_dict()
    for d, s in ((da, a), (db, b)):
        d.pop("resolved", None)
        d["numerics"]["stiffness"] = s.stiffness
    return da == db


def build(regime: str, profile: Profile, out: Path, knobs: list[str] | None = None, seeds: int | None = None,
          say=print, source: str = "", reference: bool = True) -> tuple[Path, dict]:
    """Write OUT/<regime>/trade.toml (the sweep file) and OUT/<regime>/trade_points.json (the manifest: each
    point's knob, setting and seed; settings that run the baseline's scene are aliases of it; ``source``: the
    commit and command of this invocation, which runs the points not finished before; ``reference`` False leaves
    the reference point out)."""
    from demcouple import load_scene
    from demcouple.scene import SceneError

    folder = out / regime
    folder.mkdir(parents=True, exist_ok=True)
    base = base_table(regime, profile, out)
    base_scene = load_scene(base)
    n_seeds = seeds or profile.seeds
    settings = [("reference", "reference", dict(profile.reference[regime]))] if reference else []
    settings += [("baseline", "defaults", {})]
    settings += knob_settings(regime, profile, base_scene, knobs, say)
    points: list[dict] = []
    aliases: list[dict] = []
    for knob, label, keys in settings:
        try:
            scene = load_scene(base, [f"{k}={_toml(v)}" for k, v in keys.items()])
        except SceneError as exc:
            say(f"trade: {regime}: {knob} = {label} left out: {exc}")
            continue
        if knob not in ("reference", "baseline") and _same_run(scene, base_scene):
            aliases.append({"knob": knob, "setting": label, "of": "baseline"})
            continue
        for seed in range(1, n_seeds + 1):
            points.append({"knob": knob, "setting": label, "seed": seed, "keys": {**keys, "run.seed": seed}})
    lines = [f"# The speed-accuracy trade, {regime} ({profile.name}): written by benchmarks/trade.py, do not edit.",
             f"# Run: demcouple sweep {folder / SWEEP_FILE} --out {folder}", ""]

    def table(prefix: str, t: dict) -> None:
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict)}
        lines.append(f"[{prefix}]")
        lines.extend(f"{k} = {_toml(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}", v)

    for section, content in base.items():
        table(f"base.{section}", content)
    for p in points:
        lines.append("[[points]]")
        lines.extend(f"{k} = {_toml(v)}" for k, v in p["keys"].items())
        lines.append("")
    path = folder / SWEEP_FILE
    path.write_text("\n".join(lines))
    from demcouple.sweep import load_sweep

    sweep = load_sweep(path)  # the names the sweep engine gives the points
    for p, sp in zip(points, sweep.points):
        p["name"] = sp.name
        scene = sp.scene
        p["particle_steps"] = scene.domain.n_particles_resolved * scene.run.duration / scene.dt
    manifest = {"regime": regime, "profile": profile.name, "seeds": n_seeds, "points": points, "aliases": aliases,
                "reference": "reference" if reference else None, "baseline": "baseline", "source": source}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return path, manifest


def git_commit() -> str:
    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no", "--",
                                "demcouple"], capture_output=True, text=True).stdout.strip()
        return rev + ("+dirty(demcouple/)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="folder of the sweeps (OUT/<regime>/points/...)")
    ap.add_argument("--pilot", action="store_true", help="tiny scenes and short runs (minutes on 2 cores)")
    ap.add_argument("--regimes", nargs="+", choices=list(REGIMES), default=list(REGIMES))
    ap.add_argument("--knobs", nargs="+", choices=list(FULL.knobs), help="only these knobs (default: all)")
    ap.add_argument("--seeds", type=int, help="seeds per point (default: 4 full, 2 pilot)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:port)")
    ap.add_argument("--workers", type=int, help="local cluster: worker processes (default: one per core)")
    ap.add_argument("--results", type=Path, help="where the tables go (default: docs/results/trade/, pilot: "
                                                 "OUT/results)")
    ap.add_argument("--archive", type=Path, help="sweep archive, one folder per regime under it (default: "
                                                 "docs/results/trade/archive for the full profile, none for the pilot)")
    ap.add_argument("--dry-run", action="store_true", help="write the sweep files, list the points, run nothing")
    ap.add_argument("--rate", type=float, help="with --dry-run: wall seconds per particle-step to project the cost")
    ap.add_argument("--analyze-only", action="store_true", help="only the analysis of what finished")
    ap.add_argument("--restore-only", action="store_true",
                    help="restore the archived points, run none, then the tables (a fresh clone's tables in seconds "
                         "while some points are still to run)")
    ap.add_argument("--no-reference", action="store_true",
                    help="leave the reference out (a regime's most expensive point: aeolian ~1-1.5 core-hours per "
                         "seed); the tables then give differences from the baseline, marked as such, and no preset "
                         "errors")
    args = ap.parse_args(argv)
    if args.seeds is not None and args.seeds < 1:
        ap.error("--seeds must be >= 1")
    profile = PILOT if args.pilot else FULL
    out = args.out.resolve()
    results = args.results or (out / "results" if args.pilot else RESULTS)
    archive = args.archive or (None if args.pilot else ARCHIVE)
    if args.restore_only and archive is None:
        ap.error("--restore-only restores from an archive: give --archive (the pilot has none by default)")
    command = "python benchmarks/trade.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None
                                                                                  else sys.argv[1:]))
    source = f"{git_commit()}, {command}"
    status = 0
    for regime in args.regimes:
        if args.analyze_only:
            break
        path, manifest = build(regime, profile, out, args.knobs, args.seeds, source=source,
                               reference=not args.no_reference)
        total = sum(p["particle_steps"] for p in manifest["points"])
        print(f"trade: {regime}: {len(manifest['points'])} points ({path}), {total:.3g} particle-steps"
              + (f", ~{total * args.rate / 3600:.3g} core-hours at {args.rate:g} s per particle-step"
                 if args.rate else ""), flush=True)
        if args.dry_run:
            for p in manifest["points"]:
                print(f"  {p['knob']:>17} {p['setting']:<28} seed {p['seed']}  {p['particle_steps']:.3g}  {p['name']}")
            continue
        from demcouple.sweep import load_sweep, run_sweep

        result = run_sweep(load_sweep(path), out / regime, scheduler=args.scheduler, workers=args.workers,
                           analysis=False, archive=None if archive is None else archive / regime,
                           restore_only=args.restore_only)
        print(f"trade: {regime}: {result.n_finished} points finished, "
              f"{len(result.failed)} failed, {len(result.interrupted)} interrupted"
              + (f", {len(result.not_run)} not run (--restore-only)" if result.not_run else ""), flush=True)
        if result.failed:
            status = 3
    if args.dry_run:
        return status
    import trade_analysis

    written = trade_analysis.write_results(out, results, source=source)  # every regime under OUT
    for p in written:
        print(f"trade: wrote {p}")
    return status


if __name__ == "__main__":
    from demcouple.signals import main_stopping_points

    sys.exit(main_stopping_points(main, name="trade"))
