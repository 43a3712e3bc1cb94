"""The bed surface z_r and the transported load M above it, from box profiles (paper, supplement "Bed surface
elevation"). Shared by the simulation's summary (profiles summed during the run, diagnostics/box_profiles.py) and by
``postprocess`` (profiles from snapshots or from run.h5), so both use one rule.

``bed_surface_from_rows`` is the whole rule on the rows of ``/profiles_onthefly`` (select the rows of a window,
average, merge the rarefied boxes, ``reference_height``, ``load_above``, blocked error): summary.json's z_r and
M* and ``demcouple analyze``'s are this function on the same rows, so they agree by construction.

Pure NumPy on small arrays (one value per box); no kernels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from demcouple.diagnostics.steady_averages import JACKKNIFE_BLOCKS, jackknife_error, mean_with_error

ZR_WINDOW = 0.25  # [d] half-width of the local line fit that gives d<v_x>/dz for z_r
PHI_DENSE = 0.1  # boxes with phi below this are rarefied and get merged (postprocess.profiles.BinningRule's default)
MIN_COUNT = 100  # grain samples per merged rarefied box (BinningRule.min_count's default)
# [sqrt(d/g~)] grain samples of profile rows count as independent this often when rarefied boxes are merged
# (the snapshot interval MIN_COUNT was chosen for)
DECORRELATION_TIME = 0.5
MIN_ROWS = 4  # profile rows a window needs before z_r is computed from it
# [grain samples] the sample-adaptive rule's fit window holds at least this many independent grain samples
# (``reference_height``'s ``min_samples``): at sigma_vx ~ 2 (saltation) the slope of a 1 d window then has a noise
# of a few % of d<v_x>/dz; measured on 1181 d aeolian runs (docs/results/paper/README.md, "z_r convergence")
ZR_MIN_SAMPLES = 1e4
# the /profiles_onthefly fields the rule reads (besides "t", "t_start", "n_samples", "edges")
ROW_FIELDS = ("count", "phi", "rho_phi_vx", "rho_phi_vz", "rho_phi_vzvz", "P_con_zz")


def sample_window(z, samples, k: int, window: float, min_samples: float) -> tuple[int, int] | None:
    """The boxes lo..hi (inclusive) of the sample-adaptive fit window around box ``k`` (``z`` ascending): the boxes
    whose centres lie within +-``window`` of z[k] (the fixed rule's window), grown by one box each side at a time
    until they hold at least ``min_samples`` independent grain samples (sum of ``samples``). None where it would
    need a box beyond either end of the profile (a window clipped there would be lopsided)."""
    lo = int(np.searchsorted(z, z[k] - window - 1e-9, side="left"))
    hi = int(np.searchsorted(z, z[k] + window + 1e-9, side="right")) - 1
    while np.sum(samples[lo:hi + 1]) < min_samples:
        if lo == 0 or hi == z.size - 1:
            return None
        lo, hi = lo - 1, hi + 1
    return lo, hi


def reference_height(z, dz, phi, vx, p_zz, occupied, window: float = ZR_WINDOW, samples=None,
                     min_samples: float = 0.0) -> float:
    """z_r: the height of the maximum of P_zz d<v_x>/dz [d].

    z, dz (n_b,) box centres and heights [d]; phi (n_b,) volume fraction; vx (n_b,) mass-weighted <v_x>;
    p_zz (n_b,) particle pressure P_zz (kinetic + contact); occupied (n_b,) bool, boxes that held grains.

    Stated rule: d<v_x>/dz at each occupied box centre is the slope of a mass-weighted (phi dz) least-squares
    line through the <v_x> of the boxes whose centres lie within +-``window`` of it (centred differences of the
    neighbouring occupied boxes where the window holds fewer than 3 boxes or no mass, or for ``window`` <= 0: the raw
    estimate, whose box-scale noise makes the argmax jump between layers by ~0.5 d at 300 snapshots); z_r is the
    vertex of the parabola through the largest product and its two neighbours when these are the adjacent
    boxes (clipped to them), else the centre of the box with the largest product.

    Sample-adaptive rule (``min_samples`` > 0 with ``samples`` (n_b,), the independent grain samples of each box):
    the fit window of each box is ``sample_window`` (at least +-``window``, grown until it holds ``min_samples``),
    so it widens where the flow is dilute and shrinks to +-``window`` as the statistics grow: the slope's noise
    is bounded by the sample count instead of by a fixed height. Boxes whose window would reach beyond the
    profile take no part in the maximum.
    """
    ok = np.asarray(occupied, bool)
    z, vx, pzz, dz = np.asarray(z, float)[ok], np.asarray(vx, float)[ok], np.asarray(p_zz, float)[ok], \
        np.asarray(dz, float)[ok]
    w = np.asarray(phi, float)[ok] * dz
    if z.size < 3:
        return float("nan")
    grad = np.gradient(vx, z)
    adaptive = min_samples > 0 and samples is not None
    counts = np.asarray(samples, float)[ok] if adaptive else None
    if window > 0 or adaptive:
        for k in range(z.size):
            if adaptive:
                span = sample_window(z, counts, k, window, min_samples)
                if span is None:
                    grad[k] = np.nan
                    continue
                sel = np.zeros(z.size, bool)
                sel[span[0]:span[1] + 1] = True
            else:
                sel = np.abs(z - z[k]) <= window + 1e-9
            if sel.sum() < 3 or not np.sum(w[sel]) > 0:
                continue  # too few (or massless) boxes in the window: keep the centred difference
            ww, zz, vv = w[sel], z[sel], vx[sel]
            zm = np.sum(ww * zz) / np.sum(ww)
            vm = np.sum(ww * vv) / np.sum(ww)
            den = np.sum(ww * (zz - zm) ** 2)
            grad[k] = np.sum(ww * (zz - zm) * (vv - vm)) / den if den > 0 else np.nan
    prod = pzz * grad
    if not np.any(np.isfinite(prod)):
        return float("nan")
    k = int(np.nanargmax(prod))
    adjacent = 0 < k < z.size - 1 and z[k + 1] - z[k - 1] <= (dz[k - 1] + 2 * dz[k] + dz[k + 1]) / 2 + 1e-9
    if adjacent and np.all(np.isfinite(prod[k - 1:k + 2])):
        (x0, x1, x2), (y0, y1, y2) = z[k - 1:k + 2], prod[k - 1:k + 2]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
        if a < 0:
            return float(np.clip(-b / (2 * a), x0, x2))
    return float(z[k])


def load_above(edges, phi, z_r: float) -> np.ndarray:
    """M* = ∫_{z_r}^top φ dz per profile row [ρp d = M*]: phi (n_rows, n_b) or (n_b,) centre-based volume
    fractions on boxes ``edges`` (n_b + 1,); the box holding z_r counts with the fraction of it above z_r
    (grains centred in it are spread evenly at box resolution, 0.05 d near the bed)."""
    edges = np.asarray(edges, float)
    dz = np.diff(edges)
    above = np.clip((edges[1:] - z_r) / dz, 0.0, 1.0)
    return np.asarray(phi, float) @ (above * dz)


def merge_rarefied(edges, phi, grain_samples, phi_dense: float = PHI_DENSE, min_count: float = MIN_COUNT,
                   max_height: float = math.inf):
    """Merged box edges for profiles on ``edges`` (n_b + 1,): boxes with phi >= phi_dense stay; consecutive
    rarefied boxes are merged bottom to top until a box holds ``min_count`` grain samples (``grain_samples``
    (n_b,), centres summed over independent samples) or reaches ``max_height`` [d]; a short remainder at the top
    joins the box below (when the two together are at most ``max_height`` high, else it stays a box).
    Returns (merged_edges, group (n_b,) int: the merged box of each box). The one rarefied-box merge: of z_r
    here and of ``postprocess.profiles.make_edges`` ("merge", which calls it on its fine boxes)."""
    edges = np.asarray(edges, float)
    phi = np.asarray(phi, float)
    grain_samples = np.asarray(grain_samples, float)
    starts = [0]
    acc = 0.0
    for k in range(phi.size):
        if phi[k] >= phi_dense:
            if starts[-1] != k:
                starts.append(k)
            starts.append(k + 1)
            acc = 0.0
            continue
        acc += grain_samples[k]
        if acc >= min_count or edges[k + 1] - edges[starts[-1]] >= max_height - 1e-12:
            starts.append(k + 1)
            acc = 0.0
    if starts[-1] == phi.size and len(starts) > 1:
        starts.pop()
    elif (len(starts) > 1 and acc < min_count and phi[starts[-1]:].max(initial=0.0) < phi_dense
          and edges[-1] - edges[starts[-2]] <= max_height):
        starts.pop()  # short rarefied remainder: joins the box below
    starts = sorted(set(starts))
    group = np.searchsorted(np.asarray(starts), np.arange(phi.size), side="right") - 1
    merged = np.append(edges[np.asarray(starts)], edges[-1])
    return merged, group


def merged_means(group, dz, values):
    """dz-weighted means of ``values`` (n_b,) over the merged boxes ``group`` (from ``merge_rarefied``)."""
    n = int(group.max()) + 1
    return np.bincount(group, weights=np.asarray(values, float) * dz, minlength=n) / \
        np.bincount(group, weights=dz, minlength=n)


@dataclass(frozen=True)
class BedSurface:
    """z_r [d] and M* = ∫_{z_r}^top φ dz of a window of profile rows (``bed_surface_from_rows``); ``load`` (n_rows,)
    is M* of each row (the series behind ``M_star_err``), ``rows`` their indices, ``t_from``/``t_to`` the window
    they cover."""

    z_r: float
    M_star: float
    M_star_err: float
    load: np.ndarray
    rows: np.ndarray
    t_from: float
    t_to: float


def rows_in_window(rows: dict, t_from: float = -math.inf, t_to: float = math.inf) -> np.ndarray:
    """Indices of the profile rows whose interval lies inside [t_from, t_to] (a row partly before t_from is left
    out) and that hold samples; times compared with a relative tolerance of 1e-6."""
    t, t0 = np.asarray(rows["t"], float), np.asarray(rows["t_start"], float)
    tol = 1e-6 * max(1.0, float(np.max(np.abs(t)))) if t.size else 0.0
    return np.nonzero((t0 >= t_from - tol) & (t <= t_to + tol) & (np.asarray(rows["n_samples"]) > 0))[0]


def _merged_boxes(edges, mean: dict, span: float, decorrelation_time: float):
    """``merge_rarefied`` of the window means: (merged edges, group, independent grain samples of each box)."""
    samples = np.asarray(mean["count"], float) * max(float(span), decorrelation_time) / decorrelation_time
    merged, group = merge_rarefied(edges, mean["phi"], samples)
    return merged, group, samples


def surface_samples(edges, mean: dict, span: float, decorrelation_time: float = DECORRELATION_TIME) -> np.ndarray:
    """The independent grain samples of each merged box of ``surface_boxes`` (same arguments): the
    ``samples`` of ``reference_height``'s sample-adaptive rule."""
    _, group, samples = _merged_boxes(np.asarray(edges, float), mean, span, decorrelation_time)
    return np.bincount(group, weights=samples, minlength=int(group.max()) + 1)


def surface_boxes(edges, mean: dict, span: float, decorrelation_time: float = DECORRELATION_TIME):
    """The z_r inputs on merged boxes from window means of the row fields ``ROW_FIELDS`` on ``edges``:
    rarefied boxes merged (``merge_rarefied``, grain samples counted as independent every ``decorrelation_time``
    over the window length ``span``), densities dz-weighted over the merged boxes, <v> = ρp φ<v>/φ and
    P_zz = P_con_zz + ρp φ<v_z v_z> − ρp φ<v_z>² (contact + kinetic, fluctuations) formed from the merged moments.
    Returns (z, dz, phi, vx, p_zz, occupied) for ``reference_height``."""
    edges = np.asarray(edges, float)
    merged, group, _ = _merged_boxes(edges, mean, span, decorrelation_time)
    dz = np.diff(edges)
    m = {k: merged_means(group, dz, mean[k]) for k in ROW_FIELDS}
    phi = m["phi"]  # rho_p phi (rho_p = 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = np.where(phi > 0, m["rho_phi_vx"] / phi, 0.0)
        vz = np.where(phi > 0, m["rho_phi_vz"] / phi, 0.0)
    p_zz = m["P_con_zz"] + m["rho_phi_vzvz"] - phi * vz * vz
    return 0.5 * (merged[1:] + merged[:-1]), np.diff(merged), phi, vx, p_zz, m["count"] > 0


def bed_surface_from_rows(rows: dict, t_from: float = -math.inf, t_to: float = math.inf,
                          window: float = ZR_WINDOW, decorrelation_time: float = DECORRELATION_TIME,
                          min_rows: int = MIN_ROWS, min_samples: float = 0.0) -> BedSurface | None:
    """z_r and M* of the profile rows ``rows`` (the dict of ``RunFileWriter.profile_rows`` or
    ``RunData.onthefly_rows``: "t", "t_start", "n_samples", "edges" and ``ROW_FIELDS``) inside [t_from, t_to].

    The window mean of each field weights the rows by their sample counts; z_r = ``reference_height`` of
    ``surface_boxes``; M* = the same weighted mean of each row's ``load_above``, its standard error from
    ``steady_averages.mean_with_error`` of the rows (the estimator of summary.json and postprocess). None when the window holds
    fewer than ``min_rows`` rows or z_r is not finite (no shear in the window). ``min_samples`` > 0: the
    sample-adaptive rule of ``reference_height`` (fit windows of at least +-``window`` holding that many samples)."""
    sel = rows_in_window(rows, t_from, t_to)
    if sel.size < min_rows:
        return None
    t, t0 = np.asarray(rows["t"], float)[sel], np.asarray(rows["t_start"], float)[sel]
    z_r = _reference_height_of(rows, sel, float(t[-1] - t0[0]), window, decorrelation_time, min_samples)
    if not math.isfinite(z_r):
        return None
    m_star, err, load = window_load(rows, z_r, t_from, t_to)
    return BedSurface(z_r=z_r, M_star=m_star, M_star_err=err, load=load, rows=sel,
                      t_from=float(t0[0]), t_to=float(t[-1]))


def _reference_height_of(rows: dict, sel: np.ndarray, span: float, window: float, decorrelation_time: float,
                         min_samples: float = 0.0) -> float:
    """z_r of the rows ``sel`` (their sample-weighted mean profile over a window of length ``span``)."""
    w = np.asarray(rows["n_samples"], float)[sel]
    mean = {k: w @ np.asarray(rows[k], float)[sel] / w.sum() for k in ROW_FIELDS}
    samples = surface_samples(rows["edges"], mean, span, decorrelation_time) if min_samples > 0 else None
    return reference_height(*surface_boxes(rows["edges"], mean, span, decorrelation_time), window, samples,
                            min_samples)


def z_r_jackknife(rows: dict, t_from: float = -math.inf, t_to: float = math.inf, window: float = ZR_WINDOW,
                  n_blocks: int = JACKKNIFE_BLOCKS, decorrelation_time: float = DECORRELATION_TIME,
                  min_rows: int = MIN_ROWS, min_samples: float = 0.0) -> tuple[float, float]:
    """Statistical errors (σ_z_r [d], σ_M*) of ``bed_surface_from_rows`` over the same window: the delete-one-block
    jackknife (``steady_averages.jackknife_error``, ``n_blocks`` contiguous blocks of rows) of z_r and of M* taken at
    each delete's own z_r. The block error of M* (``BedSurface.M_star_err``) holds z_r fixed; σ_M* here also
    carries the scatter of the argmax z_r, which where the load changes steeply with height (high Θ, dilute
    saltation) is the larger part. A delete's window counts as (n − n_b)/n of the window's length for the
    rarefied-box merge. ``min_samples`` > 0: the same for the sample-adaptive rule (``bed_surface_from_rows``).
    (NaN, NaN) where the window has too few rows or a delete finds no z_r."""
    sel = rows_in_window(rows, t_from, t_to)
    if sel.size < max(min_rows, 2):
        return math.nan, math.nan
    t, t0 = np.asarray(rows["t"], float)[sel], np.asarray(rows["t_start"], float)[sel]
    span = float(t[-1] - t0[0])
    phi = np.asarray(rows["phi"], float)

    def estimate(keep: np.ndarray):
        kept = sel[keep]
        z_r = _reference_height_of(rows, kept, span * kept.size / sel.size, window, decorrelation_time,
                                   min_samples)
        if not math.isfinite(z_r):
            return (math.nan, math.nan)
        w = np.asarray(rows["n_samples"], float)[kept]
        return (z_r, float(w @ load_above(rows["edges"], phi[kept], z_r) / w.sum()))

    err = jackknife_error(estimate, sel.size, n_blocks)
    return (float(err[0]), float(err[1])) if err.ndim else (math.nan, math.nan)


def window_load(rows: dict, z_r: float, t_from: float = -math.inf, t_to: float = math.inf
                ) -> tuple[float, float, np.ndarray]:
    """M* above a given height ``z_r`` over the profile rows inside [t_from, t_to]: (the rows' mean weighted by
    their sample counts, its standard error from ``steady_averages.mean_with_error`` of the rows, each row's
    ``load_above``); (NaN, NaN, empty) without rows. ``bed_surface_from_rows`` applies it at the window's own
    z_r; at a z_r held fixed it tells a load that changes from a z_r that moves (``postprocess.run_numbers``)."""
    sel = rows_in_window(rows, t_from, t_to)
    if sel.size == 0:
        return math.nan, math.nan, np.zeros(0)
    w = np.asarray(rows["n_samples"], float)[sel]
    load = load_above(rows["edges"], np.asarray(rows["phi"], float)[sel], z_r)
    return float(w @ load / w.sum()), float(mean_with_error(load).std_error), load
