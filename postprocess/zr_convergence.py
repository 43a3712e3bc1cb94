"""Does z_r converge with statistics? (issue 14 item 2.) z_r and M* of one run's on-the-fly profile rows against
the averaging time and the number of samples, for each z_r estimator.

z_r is the height of the maximum of P_zz d<v_x>/dz (supplement, "Bed surface elevation";
``diagnostics.bed_surface.reference_height``). In dilute saltation few grains cross each 0.05 d box, so a raw
argmax jumps between grain layers; the estimators differ in the half-width W of the local line fit that gives
d<v_x>/dz (``run_numbers.ZR_ESTIMATORS``; W = 0: raw centred differences). A converging estimator's z_r settles
as the window grows: ``convergence_table`` evaluates each estimator on

* growing windows [t_from, t_from + T] (T = the window times ``fractions``), all rows: z_r against averaging time;
* the whole window with every k-th row only (k = ``strides``): z_r against the number of profile samples at a
  fixed time span (fewer samples of the same flow).

``spread`` of the last row per estimator (the full window) is the systematic error the fits carry.

Beside the fixed windows, the sample-adaptive rule (``adaptive``: ``reference_height``'s ``min_samples``, named
``zr_n<N>``): a fit window of at least ±``ZR_WINDOW`` grown until it holds N independent grain samples, so that it
is wide where the flow is dilute and shrinks as the statistics grow. On 1181 d of aeolian saltation a fixed
±0.25 d window put z_r at 11.6 d on half of a 50-row window and at 9.7 d on all of it; the adaptive rule stays
within 9.3–9.9 d from 20 % of the window on; with few samples (100–400 d slabs) its wide windows in the dilute
layer beside narrow ones below pull z_r down (docs/results/paper/README.md, "z_r on the paper's slab").
"""
from __future__ import annotations

import math

import numpy as np

from demcouple.diagnostics.bed_surface import ZR_WINDOW, bed_surface_from_rows, rows_in_window
from postprocess.run_numbers import ZR_ADAPTIVE, ZR_ESTIMATORS, adaptive_name, estimator_name

FRACTIONS = (0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
STRIDES = (32, 16, 8, 4, 2, 1)
COLUMNS = ("kind", "estimator", "window_d", "t_span", "stride", "n_rows", "n_samples", "z_r", "M_star", "M_star_err")


def _thinned(rows: dict, stride: int) -> dict:
    n = len(rows["t"])
    keep = np.arange(0, n, stride)
    out = {}
    for k, v in rows.items():
        a = np.asarray(v) if not isinstance(v, (int, float, str)) else v
        out[k] = a[keep] if isinstance(a, np.ndarray) and a.ndim >= 1 and a.shape[0] == n else v
    return out


def _entry(kind, w, rows, t_from, t_to, stride, min_samples: float = 0.0) -> dict:
    surface = bed_surface_from_rows(rows, t_from, t_to, window=w, min_samples=min_samples)
    sel = rows_in_window(rows, t_from, t_to)  # the rows bed_surface_from_rows averages
    name = adaptive_name(min_samples) if min_samples > 0 else estimator_name(w)
    return {"kind": kind, "estimator": name, "window_d": w, "t_span": t_to - t_from, "stride": stride,
            "n_rows": int(sel.size),
            "n_samples": int(np.asarray(rows["n_samples"])[sel].sum()),
            "z_r": surface.z_r if surface else math.nan, "M_star": surface.M_star if surface else math.nan,
            "M_star_err": surface.M_star_err if surface else math.nan}


def convergence_table(rows: dict, t_from: float, t_end: float, estimators=ZR_ESTIMATORS,
                      fractions=FRACTIONS, strides=STRIDES, adaptive=ZR_ADAPTIVE) -> list[dict]:
    """The rows of the convergence table (``COLUMNS``) of profile ``rows`` over the window [t_from, t_end]: each
    fixed window W of ``estimators``, then the sample-adaptive rule for each N of ``adaptive`` (window_d = its
    least half-width, ``ZR_WINDOW``)."""
    out = []
    for w, n in [(w, 0.0) for w in estimators] + [(ZR_WINDOW, n) for n in adaptive]:
        for f in fractions:
            out.append(_entry("time", w, rows, t_from, t_from + f * (t_end - t_from), 1, n))
        for k in strides:
            out.append(_entry("samples", w, _thinned(rows, k), t_from, t_end, k, n))
    return out


def spread(table: list[dict]) -> dict:
    """Over the estimators, on the full window with all rows: z_r and M* of each, and their min and max."""
    full = [r for r in table if r["kind"] == "samples" and r["stride"] == 1]
    z = [r["z_r"] for r in full if math.isfinite(r["z_r"])]
    m = [r["M_star"] for r in full if math.isfinite(r["M_star"])]
    return {"estimators": [r["estimator"] for r in full], "z_r": [r["z_r"] for r in full],
            "M_star": [r["M_star"] for r in full],
            "z_r_min": min(z, default=math.nan), "z_r_max": max(z, default=math.nan),
            "M_star_min": min(m, default=math.nan), "M_star_max": max(m, default=math.nan)}


def plot(table: list[dict], path, title: str = "") -> None:
    """z_r against averaging time (left) and against profile samples (right), one line per estimator. The axis
    spans the full-window values ± 2 d; a short window's stray maximum far above (in dilute saltation a 5 % window
    can put it in the air) is drawn at the edge as a triangle with its value, so it does not hide the convergence."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import tidy_log_labels

    finite = [r for r in table if math.isfinite(r["z_r"])]
    full = [r["z_r"] for r in finite if r["kind"] == "samples" and r["stride"] == 1] or [r["z_r"] for r in finite]
    lo, hi = (min(full) - 2.0, max(full) + 2.0) if full else (0.0, 1.0)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for k, name in enumerate(dict.fromkeys(r["estimator"] for r in table)):
        color = f"C{k}"
        for ax, kind, x in ((axes[0], "time", "t_span"), (axes[1], "samples", "n_samples")):
            rr = [r for r in table if r["estimator"] == name and r["kind"] == kind]
            xs, zs = [r[x] for r in rr], [r["z_r"] for r in rr]
            ax.plot(xs, [min(max(z, lo), hi) for z in zs], "o-", ms=3, color=color, label=name)
            for xv, z in zip(xs, zs):
                if math.isfinite(z) and not lo <= z <= hi:
                    edge = hi if z > hi else lo
                    ax.plot([xv], [edge], "^" if z > hi else "v", ms=7, color=color)
                    ax.annotate(f"{z:.0f} d", (xv, edge), textcoords="offset points", xytext=(4, -10 if z > hi
                                                                                             else 4), fontsize=6,
                                color=color)
    axes[0].set_ylim(lo, hi)
    axes[0].set_xlabel("averaging time [sqrt(d/g~)]")
    axes[1].set_xlabel("profile samples (rows thinned, full window)")
    if any(r["n_samples"] > 0 for r in table if r["kind"] == "samples"):  # a window without rows has none
        axes[1].set_xscale("log")
    if not finite:
        for ax in axes:
            ax.text(0.5, 0.5, "z_r not determined\n(too few profile rows in the window)", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8)
    axes[0].set_ylabel("z_r [d]")
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    tidy_log_labels(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
