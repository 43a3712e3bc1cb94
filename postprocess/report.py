"""One-page ``report.md`` of an analysis: fitted numbers beside the paper's, per-run table, figure links.

Owns ``write_report``. Text only; figures come from ``plots``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from . import laws
from .scaling import FitValue, ScalingFit

__all__ = ["write_report"]


def _fv(f: FitValue) -> str:
    if not math.isfinite(f.value):
        return "n/a"
    lo = "-inf" if not math.isfinite(f.ci_low) else f"{f.ci_low:.4g}"
    hi = "inf" if not math.isfinite(f.ci_high) else f"{f.ci_high:.4g}"
    return f"{f.value:.4g} [{lo}, {hi}]"


_SOURCE = {"timeseries": "every step", "profiles_onthefly": "on the fly", "snapshots": "snapshots"}


def _num(x: float, fmt: str = ".4g") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, fmt)


def write_report(fit: ScalingFit, results: Sequence, out_dir: Path, figures: Sequence[Path] = (),
                 left_out: Sequence = (), min_q_star: float = math.nan) -> Path:
    """Write ``out_dir/report.md``; returns its path. ``left_out``: (name, result) of runs analysed but not fitted
    (Q* < ``min_q_star``: no transport)."""
    out_dir = Path(out_dir)
    lvl = int(round(100 * fit.level))
    L = ["# demcouple analysis: scaling of the transport rate (Pähtz & Durán 2020)", "",
         f"{len(results)} runs. Fitted values with {lvl} % confidence intervals; machine-readable in `fit.json`.",
         "", f"| quantity | fitted ({lvl} % CI) | paper |", "|---|---|---|",
         f"| c_M (Eq. 1) | {_fv(fit.c_M)} | {laws.PAPER_C_M} |",
         f"| μ_b (M* = (Θ − Θ_t)/μ_b) | {_fv(fit.mu_b)} | {laws.PAPER_MU_B} |"]
    for g in fit.groups:
        tag = f"s = {g.s:g}, Ga = {g.Ga:g}"
        L += [f"| Θ_t ({tag}) | {_fv(g.Theta_t)} | (threshold model of Pähtz & Durán 2018) |",
              f"| vx*_t, extrapolated ({tag}) | {_fv(g.vx_t)} | 2√Θ_t/κ = "
              f"{_num(float(laws.paper_vx_t(g.Theta_t.value)) if g.Theta_t.value > 0 else math.nan)} |",
              f"| vx*_t, Eq. 1 fit ({tag}) | {_fv(g.vx_t_eq1)} | |",
              f"| c_M ({tag}) | {_fv(g.c_M)} | {laws.PAPER_C_M} |",
              f"| μ_b ({tag}) | {_fv(g.mu_b)} | {laws.PAPER_MU_B} |",
              f"| a_d = D^d*/M* ({tag}) | {_fv(g.a_d)} | roughly constant |",
              f"| a_c: D^c↓*(z_c) = a_c M* ({tag}) | {_fv(g.a_c)} | |",
              f"| b_c: D^c↑*(z_c) = b_c M*² ({tag}) | {_fv(g.b_c)} | |",
              f"| z_c − z_r ({tag}) | {_num(g.zc_offset)} d | |"]
        if math.isfinite(g.a_c.value) and math.isfinite(g.a_d.value):
            s = g.a_c.value + g.a_d.value
            L.append(f"| closure checks ({tag}) | 2(a_c + a_d) = {_num(2 * s)} vs vx*_t; "
                     f"b_c/(a_c + a_d) = {_num(g.b_c.value / s)} vs c_M | Eq. 3 |")
    fitted = [(g.s, g.Ga) for g in fit.groups]
    unfitted = sorted({(r.s, r.Ga) for r in results
                       if not any(math.isclose(r.s, a, rel_tol=1e-9) and math.isclose(r.Ga, b, rel_tol=1e-9)
                                  for a, b in fitted)})
    if unfitted:
        L += ["", "Not fitted (fewer than 3 runs of this (s, Ga)): " + ", ".join(
            f"s = {a:g}, Ga = {b:g} ({sum(1 for r in results if (r.s, r.Ga) == (a, b))} runs; per-run numbers below)"
            for a, b in unfitted) + "."]
    L += ["", "a_c is the bed-contact (linear in M*) and b_c the binary-collision (quadratic) coefficient, as in "
          "Eq. (3); the paper's defining sentence swaps the names.", "",
          "## Runs", "", "| s | Ga | Θ | M* | Q* | vx* | z_r | D^c* | D^d* | (½Q*cosα − D^c* − D^d*)/(½Q*cosα) "
          "| D from | max momentum residual zx, zz (from) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(results, key=lambda r: (r.s, r.Ga, r.Theta)):
        L.append(f"| {r.s:g} | {r.Ga:g} | {r.Theta:g} | {_num(r.M_star)} ± {_num(r.M_star_err, '.2g')} | "
                 f"{_num(r.Q_star)} ± {_num(r.Q_star_err, '.2g')} | {_num(r.vx_star)} | {_num(r.z_r)} | "
                 f"{_num(r.D_c_star)} | {_num(r.D_d_star)} | {_num(r.balance_residual, '.3f')} | "
                 f"{_SOURCE.get(getattr(r, 'energy_balance_source', ''), 'snapshots')} | "
                 f"{_num(getattr(r, 'momentum_residual_zx', math.nan), '.3f')}, "
                 f"{_num(getattr(r, 'momentum_residual_zz', math.nan), '.3f')} "
                 f"({_SOURCE.get(getattr(r, 'momentum_balance_source', ''), 'snapshots')}) |")
    if left_out:
        L += ["", f"Left out of the fits and figures (Q* < {min_q_star:g}, no transport; `--min-q-star`): "
              + ", ".join(f"{n} (s = {r.s:g}, Ga = {r.Ga:g}, Θ = {r.Theta:g}, Q* = {r.Q_star:.2g})"
                          for n, r in left_out) + "; their transport.json is written."]
    L += ["", "## Contact dissipation split at z_c (Fig. 2)", "",
          "| s | Ga | Θ | z_r | z_r (on-the-fly profiles) | z_c | h_c | D^c↑*(z_c) | D^c↓*(z_c) | D^c↑*/M*² | "
          "D^c↓*/M* | ∫ split / D^c* − 1 | split from |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(results, key=lambda r: (r.s, r.Ga, r.Theta)):
        m = r.M_star
        tot = getattr(r, "D_c_star_split", math.nan)
        rel = tot / r.D_c_star - 1 if r.D_c_star and tot is not None and math.isfinite(tot) else math.nan
        L.append(f"| {r.s:g} | {r.Ga:g} | {r.Theta:g} | {_num(r.z_r)} | {_num(getattr(r, 'z_r_onthefly', math.nan))} "
                 f"| {_num(r.z_c)} | {_num(r.h_c)} | {_num(r.D_c_up_star_zc)} | {_num(r.D_c_down_star_zc)} | "
                 f"{_num(r.D_c_up_star_zc / m ** 2 if m > 0 else math.nan)} | "
                 f"{_num(r.D_c_down_star_zc / m if m > 0 else math.nan)} | {_num(rel, '+.2%')} | "
                 f"{_SOURCE.get(getattr(r, 'dissipation_split_source', ''), 'snapshots')} |")
    L += ["", "D^c↑(z) = (1/Δ)⟨Σ_{z^i ≥ z} F^ci_(x v_z)⟩ (binary collisions above z_c, b_c M*²), D^c↓ = D^c − D^c↑ "
          "(bed contacts below z_c, a_c M*), h_c = ∫_{z_c} φ z dz / ∫_{z_c} φ dz − z_c; z_c = z_r + the group's "
          "collapse offset. *split from*: *on the fly* = the box sums of run.h5 `/profiles_onthefly` (every "
          "`every`-th DEM step), *snapshots* = the snapshot profiles (older run.h5 files). ∫ split / D^c* − 1: "
          "the split's total D^c↑*(0) against D^c* of the 'D from' source.", ""]
    L += ["D from / momentum residual from: *every step* / *on the fly* = sums over the DEM steps of the run "
          "(`/timeseries` D_c_star, D_d_star; `/profiles_onthefly`), *snapshots* = the sparse snapshots (older "
          "run.h5 files; collision terms sampled too sparsely to decide 5 % / 3 %).", "",
          "Notes: " + " ".join(fit.notes), ""]
    if figures:
        L += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    path = out_dir / "report.md"
    path.write_text("\n".join(L) + "\n")
    return path
