"""``numerics.preset``: the numerics presets "fast" | "balanced" | "accurate" (issue 13 item 4), in ONE table.

A preset fills in the knobs the speed-accuracy trade varies (``benchmarks/trade.py``) wherever the scene (or a
``--set``) does not give them: an explicit key always wins. ``"balanced"`` is exactly the defaults of the scene
sections (it sets nothing), so a scene without the key, or with ``preset = "balanced"``, runs bit-identically
to one before presets existed. The preset is applied when a scene is loaded (``scene_from_dict``, ``load_scene``,
``--set``, sweep points); ``Scene.replace(numerics={"preset": ...})`` changes only the key, not the knobs.

Why these settings (physics arguments; the measured errors replace them when the trade has run):

* ``accurate``: dt = t_c/50 (``dt_fraction`` 0.02, the trade's reference), a fluid solve every 5 DEM steps (the
  fluid sees the grains 4x as often as by default, 0.1 t_c between solves), the fine grid at 0.025 d (half the
  default: ~40 cells across a grain) and on-the-fly profiles sampled every step.
* ``fast``: dt = t_c/10 (``dt_fraction`` 0.1: the scene refuses dt above the stability limit of the stiffest
  contact, ~0.4 t_c at the defaults, docs/scene_reference.md, so 4x margin), a fluid solve every 100 DEM steps
  (the built-in column has run coupled at 500 steps, docs/openfoam.md) and the on-the-fly profiles sampled every
  100 DEM steps (``run.profile_every`` 100). Measured, not argued: the fluvial trade (docs/results/trade/, seed 1)
  ran profiles off in 62 s, every 100 steps in 59 s, every 5 steps (balanced) in 75 s, so sparse sampling saves
  all that "off" saves; but off leaves z_r undetermined and the summary's M* falls back to the provisional
  time-series rule, 0.26 against 0.167 (+56 %), while every 100 steps gives z_r 8.222 d and M* 0.166.

The expected errors of Q* and M* and the cost per time unit of each preset and regime are read from
``docs/results/trade/presets.json``, written by the trade measurement (``benchmarks/trade_analysis.py``:
``{preset: {regime: {"Q_star_rel_err", "M_star_rel_err", "cost_per_time_unit_s", "source", ...}}}``); until that
file exists they are "not measured yet" (:data:`NOT_MEASURED`), never a guess.
"""
from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

DEFAULT_PRESET = "balanced"
# preset -> {(section, key): value}; "balanced" = the section defaults (nothing set)
PRESETS: dict[str, dict[tuple[str, str], Any]] = {
    "fast": {("numerics", "dt_fraction"): 0.1, ("fluid", "coupling_interval"): 100,
             ("run", "profile_every"): 100},
    "balanced": {},
    "accurate": {("numerics", "dt_fraction"): 0.02, ("fluid", "coupling_interval"): 5,
                 ("fluid", "grid_dz"): 0.025, ("run", "profile_every"): 1},
}
# the knobs any preset sets, in the order check prints them
KNOBS: tuple[tuple[str, str], ...] = (("numerics", "dt_fraction"), ("fluid", "coupling_interval"),
                                      ("fluid", "grid_dz"), ("run", "profile_every"))
REGIME_S_SPLIT = 10.0  # s < 10: fluvial, s >= 10: aeolian (the trade's two conditions: s 2.65 and s 2000)
PRESETS_JSON = Path(__file__).resolve().parents[2] / "docs" / "results" / "trade" / "presets.json"
NOT_MEASURED = "not measured yet (docs/results/trade/, issue 13 item 3)"

# Cost of one coupled particle-step [s] on one core, per regime (``regime``), from stored measurements:
# fluvial: the fluvial example at 1181 d (10038 grains, Theta 0.2, dt 1.1246e-3, balanced numerics), 9.39 CPU s
# per time unit on a loaded 2-core machine (benchmarks/README.md, benchmarks/paper_point_cost.py) -> 9.39 *
# 1.1246e-3 / 10038. aeolian: the aeolian trade's baseline (the example at Theta 0.1, 100 d, 850 grains, dt
# 8.555e-5, balanced numerics; docs/results/trade/archive/aeolian/seed={1,2}/summary.json), 213.8 and 223.2 wall s
# per 100 time units -> 218.5 / (100 / 8.555e-5 * 850): 4.8x cheaper per particle-step than fluvial, as its
# grains move less per step (13x smaller dt) and the neighbour lists are rebuilt less often.
STORED_COST = {
    "fluvial": {
        "cpu_s_per_particle_step": 9.39 * 1.1246022721996777e-3 / 10038,
        "source": "benchmarks/paper_point_cost.py --examples fluvial --length 1181 --spin-up 10 --measure 3 "
                  "(2026-12-17, benchmarks/README.md: 9.39 CPU s per time unit, 10038 grains, dt 1.125e-3, "
                  "balanced numerics, one core of a loaded 2-core machine)",
    },
    "aeolian": {
        "cpu_s_per_particle_step": 0.5 * (213.80715577299998 + 223.17521103900003) / 100.00102378184144
                                   * 8.555139343129561e-05 / 850,
        "source": "the aeolian trade baseline, benchmarks/trade.py --regimes aeolian (2026-12-24, "
                  "docs/results/trade/archive/aeolian/seed=1,2/summary.json: 218.5 wall s per 100 time units, 850 "
                  "grains, dt 8.555e-5, balanced numerics, one core of a loaded 2-core machine)",
    },
}


def regime(s: float) -> str:
    """"fluvial" (s < 10) or "aeolian" (s >= 10): which row of the measured trade describes a scene."""
    return "fluvial" if s < REGIME_S_SPLIT else "aeolian"


def preset_values(name: str) -> dict[str, Any]:
    """The knobs a preset sets, as ``{"section.key": value}`` (empty for "balanced")."""
    return {f"{sec}.{key}": v for (sec, key), v in PRESETS[name].items()}


def apply_preset(d: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a raw scene dict with the knobs of its ``numerics.preset`` filled in where the dict does not
    give them (an explicit key wins). An unknown preset name is left for ``Numerics`` to refuse."""
    numerics = d.get("numerics")
    name = numerics.get("preset", DEFAULT_PRESET) if isinstance(numerics, Mapping) else DEFAULT_PRESET
    if not isinstance(name, str) or name not in PRESETS or not PRESETS[name]:
        return dict(d)
    out = copy.deepcopy(dict(d))
    for (section, key), value in PRESETS[name].items():
        table = out.get(section)
        table = dict(table) if isinstance(table, Mapping) else {}
        table.setdefault(key, value)
        out[section] = table
    return out


def knob_report(scene) -> list[dict[str, Any]]:
    """For each knob of :data:`KNOBS`: the scene's value, the preset's value (None: not set by the preset) and
    whether an explicit key overrode the preset (the value differs from the preset's)."""
    wanted = PRESETS[scene.numerics.preset]
    rows = []
    for section, key in KNOBS:
        value = getattr(getattr(scene, section), key)
        preset = wanted.get((section, key))
        rows.append({"key": f"{section}.{key}", "value": value, "preset_value": preset,
                     "overridden": preset is not None and value != preset})
    return rows


def measured_presets(path: Path | None = None) -> dict[str, Any] | None:
    """The trade's ``presets.json`` (None when it does not exist or cannot be read)."""
    path = PRESETS_JSON if path is None else Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _fmt_err(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{100 * float(x):.2g} %"


def expected_error(name: str, s: float, path: Path | None = None) -> str:
    """One line: the measured error of Q* and M* and the cost of preset ``name`` in the regime of density
    ratio ``s``, with its source; or :data:`NOT_MEASURED`. Never an invented number."""
    table = measured_presets(path)
    reg = regime(s)
    row = (table or {}).get(name, {}).get(reg) if isinstance(table, Mapping) else None
    if not isinstance(row, Mapping):
        return f"{reg}: {NOT_MEASURED}"
    cost = row.get("cost_per_time_unit_s")
    cost_text = "n/a" if cost is None else f"{float(cost):.3g} s per time unit"
    def err(name):
        sigma = row.get(f"{name}_rel_err_sigma")
        return _fmt_err(row.get(f"{name}_rel_err")) + ("" if sigma is None else f" +- {_fmt_err(sigma)}")

    seeds = f", {row['n_seeds']} seeds" if row.get("n_seeds") is not None else ""
    return (f"{reg}: Q* {err('Q_star')}, M* {err('M_star')} (relative to the reference{seeds}), cost {cost_text}; "
            f"source: {row.get('source', '?')}")


def particle_steps(scene) -> float:
    """N_grains x duration / dt: the particle-steps of a run of ``scene`` (mobile and fixed grains)."""
    return scene.domain.n_particles_resolved * scene.run.duration / scene.dt
