"""The bed surface z_r and the transported load M above it, from box profiles (paper, supplement "Bed surface
elevation"). Shared by the simulation's summary (profiles summed during the run, profile_sums.py) and by
``postprocess`` (profiles from snapshots or from run.h5), so both use one rule.

Pure NumPy on small arrays (one value per box); no kernels.
"""
from __future__ import annotations

import numpy as np

ZR_WINDOW = 0.25  # [d] half-width of the local line fit that gives d<v_x>/dz for z_r
PHI_DENSE = 0.1  # boxes with phi below this are rarefied and get merged (as postprocess.profiles.BinningRule)
MIN_COUNT = 100  # grain samples per merged rarefied box (as BinningRule.min_count)


def reference_height(z, dz, phi, vx, p_zz, occupied, window: float = ZR_WINDOW) -> float:
    """z_r: the height of the maximum of P_zz d<v_x>/dz [d].

    z, dz (n_b,) box centres and heights [d]; phi (n_b,) volume fraction; vx (n_b,) mass-weighted <v_x>;
    p_zz (n_b,) particle pressure P_zz (kinetic + contact); occupied (n_b,) bool, boxes that held grains.

    Stated rule: d<v_x>/dz at each occupied box centre is the slope of a mass-weighted (phi dz) least-squares
    line through the <v_x> of the boxes whose centres lie within +-``window`` of it (centred differences of the
    neighbouring occupied boxes where the window holds fewer than 3 boxes or no mass, or for ``window`` <= 0: the raw
    estimate, whose box-scale noise makes the argmax jump between layers by ~0.5 d at 300 snapshots); z_r is the
    vertex of the parabola through the largest product and its two neighbours when these are the adjacent
    boxes (clipped to them), else the centre of the box with the largest product.
    """
    ok = np.asarray(occupied, bool)
    z, vx, pzz, dz = np.asarray(z, float)[ok], np.asarray(vx, float)[ok], np.asarray(p_zz, float)[ok], \
        np.asarray(dz, float)[ok]
    w = np.asarray(phi, float)[ok] * dz
    if z.size < 3:
        return float("nan")
    grad = np.gradient(vx, z)
    if window > 0:
        for k in range(z.size):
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


def merge_rarefied(edges, phi, grain_samples, phi_dense: float = PHI_DENSE, min_count: float = MIN_COUNT):
    """Merged box edges for profiles on ``edges`` (n_b + 1,): boxes with phi >= phi_dense stay; consecutive
    rarefied boxes are merged bottom to top until a box holds ``min_count`` grain samples (``grain_samples``
    (n_b,), centres summed over independent samples); a short remainder at the top joins the box below.
    Returns (merged_edges, group (n_b,) int: the merged box of each box). The rule of
    ``postprocess.profiles.make_edges`` ("merge"), for profiles that are already binned."""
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
        if acc >= min_count:
            starts.append(k + 1)
            acc = 0.0
    if starts[-1] == phi.size and len(starts) > 1:
        starts.pop()
    elif len(starts) > 1 and acc < min_count and phi[starts[-1]:].max(initial=0.0) < phi_dense:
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
